//! Rollout pictures: a strip of frames with the predicted gaze, its heatmap and the crop's
//! footprint (the paper's Figure 4), the history of foveal crops the encoder saw at one
//! replanning (Figure 5), the whole rollout as an MP4 with the same drawings, and a recorded
//! demonstration with its gaze (Figure 6).

use crate::rollout::{Annotation, EpisodeMedia};
use fovea_data::format::DatasetError;
use fovea_data::reader::Dataset;
use fovea_sim::{Camera, Image};
use std::path::Path;

/// `n` frames spread over episode `episode` of a dataset: the left camera with the left eye's
/// gaze as a green ring above, the right camera with the right eye's as a magenta ring below
/// (a row is left out when its camera or gaze is not recorded).
pub fn demonstration_strip(dataset: &Dataset, episode: u64, n: usize) -> Result<Image, DatasetError> {
    if !dataset.spec().cameras.contains(&Camera::ZedLeft) {
        return Err(DatasetError::BadFrame(
            "the dataset stores no zed_cam_left images, which the gaze refers to".into(),
        ));
    }
    let frames = dataset.read_frames(episode)?;
    if frames.is_empty() {
        return Err(DatasetError::BadFrame(format!("episode {episode} has no frames")));
    }
    let n = n.clamp(1, frames.len());
    let picks: Vec<usize> = (0..n).map(|k| k * (frames.len() - 1) / (n - 1).max(1)).collect();
    let mut rows: Vec<Vec<Image>> = vec![Vec::new(), Vec::new()];
    for &i in &picks {
        let f = &frames[i];
        let radius = (f.images[&Camera::ZedLeft].height as i32 / 24).max(3);
        for (row, cam, eye, color) in [
            (0, Camera::ZedLeft, fovea_data::features::LEFT_EYE, [40, 255, 60]),
            (1, Camera::ZedRight, fovea_data::features::RIGHT_EYE, [255, 40, 220]),
        ] {
            if let (Some(img), Some(g)) = (f.images.get(&cam), f.vectors.get(eye)) {
                let mut img = img.clone();
                img.draw_ring([g[0], g[1]], color, radius);
                rows[row].push(img);
            }
        }
    }
    let tiles: Vec<Image> = rows.into_iter().flatten().collect();
    Ok(Image::tile(&tiles, n, 3))
}

/// Nearest-neighbour enlargement by an integer factor (small crops become visible).
pub fn upscale(img: &Image, factor: u32) -> Image {
    let (w, h) = (img.width * factor, img.height * factor);
    let mut out = Image::black(w, h);
    for y in 0..h {
        for x in 0..w {
            let p = img.pixel(x / factor, y / factor);
            let i = ((y * w + x) * 3) as usize;
            out.rgb[i..i + 3].copy_from_slice(&p);
        }
    }
    out
}

/// `n` frames spread over the episode; each with the heatmap blended in, the predicted gaze
/// as a green ring and the fovea's footprint as a box (`fovea_px`: its size in the frame's
/// pixels; `None` for variants without gaze).
pub fn frame_strip(media: &EpisodeMedia, n: usize, fovea_px: Option<(i32, i32)>) -> Option<Image> {
    let len = media.frames.len();
    if len == 0 {
        return None;
    }
    let n = n.clamp(1, len);
    let picks: Vec<usize> = (0..n).map(|k| k * (len - 1) / (n - 1).max(1)).collect();
    let tiles: Vec<Image> = picks
        .iter()
        .map(|&i| {
            let (img, a) = &media.frames[i];
            annotated(img, a, fovea_px)
        })
        .collect();
    Some(Image::tile(&tiles, n, 3))
}

/// `frame` with the agent's heatmap blended in, its gaze as a green ring and the fovea's
/// footprint (`fovea_px`) as a white box.
pub fn annotated(frame: &Image, a: &Annotation, fovea_px: Option<(i32, i32)>) -> Image {
    let mut img = frame.clone();
    if let Some((r, c, heat)) = &a.heatmap {
        img.overlay_heatmap(heat, (*r, *c));
    }
    if let Some(g) = a.gaze {
        let radius = (img.height as i32 / 30).max(2);
        img.draw_ring(g, [40, 255, 60], radius);
        if let Some(size) = fovea_px {
            img.draw_box(g, size, [255, 255, 255]);
        }
    }
    img
}

/// The rollout as an MP4 at the policy rate (`rate`: frames per second as numerator and
/// denominator), every frame annotated as in [`frame_strip`]; AV1 through ffmpeg, as the
/// datasets' videos are.
pub fn episode_video(
    media: &EpisodeMedia,
    fovea_px: Option<(i32, i32)>,
    rate: (u32, u32),
    path: &Path,
) -> Result<(), fovea_data::format::DatasetError> {
    // SVT-AV1 encodes frames of at least 64×64: enlarge smaller renders (tests, tiny presets).
    let factor = media.frames.first().map_or(1, |(img, _)| {
        let short = img.width.min(img.height).max(1);
        64u32.div_ceil(short)
    });
    let frames: Vec<Image> = media
        .frames
        .iter()
        .map(|(img, a)| {
            let img = annotated(img, a, fovea_px);
            if factor > 1 {
                upscale(&img, factor)
            } else {
                img
            }
        })
        .collect();
    fovea_data::video::encode_at_rate(&frames.iter().collect::<Vec<_>>(), rate, path)
}

/// The crops of the history at the middle of the episode, oldest first, enlarged to at least
/// 96 pixels high.
pub fn crop_history_strip(media: &EpisodeMedia) -> Option<Image> {
    let with_crops: Vec<&Vec<Image>> =
        media.frames.iter().map(|(_, a)| &a.crops).filter(|c| !c.is_empty()).collect();
    let crops = with_crops.get(with_crops.len() / 2)?;
    let factor = (96 / crops[0].height.max(1)).max(1);
    let tiles: Vec<Image> = crops.iter().map(|c| upscale(c, factor)).collect();
    Some(Image::tile(&tiles, tiles.len(), 3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upscale_repeats_pixels() {
        let img = Image { width: 2, height: 1, rgb: vec![10, 20, 30, 40, 50, 60] };
        let u = upscale(&img, 2);
        assert_eq!((u.width, u.height), (4, 2));
        assert_eq!(u.pixel(1, 1), [10, 20, 30]);
        assert_eq!(u.pixel(2, 0), [40, 50, 60]);
    }
}
