//! RGB images: PNG encoding with atomic writes, and tiling into contact sheets.

use crate::SimError;
use std::path::Path;

/// An RGB image, uint8, row-major, rows top-down.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `height * width * 3` bytes, (row, column, channel).
    pub rgb: Vec<u8>,
}

impl Image {
    /// A black image.
    pub fn black(width: u32, height: u32) -> Self {
        Image { width, height, rgb: vec![0; (width * height * 3) as usize] }
    }

    /// Mean absolute difference of two lists of equally sized images, 0..=255 per channel
    /// (0 for empty lists).
    pub fn mean_abs_diff(a: &[Image], b: &[Image]) -> f64 {
        let (sum, n) = a.iter().zip(b).fold((0u64, 0usize), |(sum, n), (x, y)| {
            let d: u64 = x.rgb.iter().zip(&y.rgb).map(|(p, q)| p.abs_diff(*q) as u64).sum();
            (sum + d, n + x.rgb.len().min(y.rgb.len()))
        });
        sum as f64 / n.max(1) as f64
    }

    /// The pixel at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Encodes as PNG (fast compression: these are written often).
    pub fn encode_png(&self) -> Vec<u8> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            enc.set_compression(png::Compression::Fast);
            // Writing into a Vec cannot fail, and the size matches by construction.
            let mut writer = enc.write_header().expect("PNG header into memory");
            writer.write_image_data(&self.rgb).expect("PNG data into memory");
        }
        out
    }

    /// Writes a PNG atomically (temporary file, then rename).
    pub fn save_png(&self, path: &Path) -> Result<(), SimError> {
        write_atomic(path, &self.encode_png())
    }

    /// Draws a ring of `radius` pixels centred on the normalised point `g` ([−1, 1], x right,
    /// y down, −1 the image's left/top edge): how gaze is shown.
    pub fn draw_ring(&mut self, g: [f32; 2], color: [u8; 3], radius: i32) {
        let (cx, cy) = self.to_pixel(g);
        for dy in -radius - 1..=radius + 1 {
            for dx in -radius - 1..=radius + 1 {
                let d2 = dx * dx + dy * dy;
                if d2 >= (radius - 1) * (radius - 1) && d2 <= (radius + 1) * (radius + 1) {
                    self.put(cx + dx, cy + dy, color);
                }
            }
        }
    }

    /// Draws the outline of a `w × h`-pixel box centred on the normalised point `g` (the foveal
    /// crop's footprint).
    pub fn draw_box(&mut self, g: [f32; 2], (w, h): (i32, i32), color: [u8; 3]) {
        let (cx, cy) = self.to_pixel(g);
        let (x0, y0, x1, y1) = (cx - w / 2, cy - h / 2, cx - w / 2 + w - 1, cy - h / 2 + h - 1);
        for x in x0..=x1 {
            self.put(x, y0, color);
            self.put(x, y1, color);
        }
        for y in y0..=y1 {
            self.put(x0, y, color);
            self.put(x1, y, color);
        }
    }

    /// Blends a heatmap of probabilities (`rows × cols`, row-major, any scale) over the image,
    /// stretched to its size: transparent at its minimum, warm and opaque towards its maximum.
    pub fn overlay_heatmap(&mut self, heat: &[f32], (rows, cols): (usize, usize)) {
        assert_eq!(heat.len(), rows * cols, "heatmap of {rows}×{cols} needs {} values", rows * cols);
        // Stretched between its minimum and maximum: a flat (uninformative) map tints nothing.
        let max = heat.iter().copied().fold(f32::MIN, f32::max);
        let min = heat.iter().copied().fold(f32::MAX, f32::min);
        let range = (max - min).max(f32::MIN_POSITIVE);
        for y in 0..self.height {
            for x in 0..self.width {
                let r = (y as usize * rows) / self.height as usize;
                let c = (x as usize * cols) / self.width as usize;
                let v = ((heat[r * cols + c] - min) / range).clamp(0.0, 1.0);
                let color = [255.0, 255.0 * (1.0 - v).min(0.8) + 40.0 * v, 40.0];
                let alpha = 0.75 * v;
                let i = ((y * self.width + x) * 3) as usize;
                for (p, c) in self.rgb[i..i + 3].iter_mut().zip(color) {
                    *p = (*p as f32 * (1.0 - alpha) + c * alpha).round() as u8;
                }
            }
        }
    }

    /// Pixel under a normalised point (pixel-centre convention).
    fn to_pixel(&self, g: [f32; 2]) -> (i32, i32) {
        (((g[0] + 1.0) * 0.5 * self.width as f32) as i32, ((g[1] + 1.0) * 0.5 * self.height as f32) as i32)
    }

    /// Sets a pixel; outside the image nothing happens.
    fn put(&mut self, x: i32, y: i32, color: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 3) as usize;
            self.rgb[i..i + 3].copy_from_slice(&color);
        }
    }

    /// Tiles images of equal size into a grid with `columns` columns, separated by `gap_px`
    /// pixels of dark grey.
    pub fn tile(images: &[Image], columns: usize, gap_px: u32) -> Image {
        let Some(first) = images.first() else {
            return Image::black(1, 1);
        };
        let (w, h) = (first.width, first.height);
        let columns = columns.clamp(1, images.len());
        let rows = images.len().div_ceil(columns);
        let sheet_w = columns as u32 * w + (columns as u32 + 1) * gap_px;
        let sheet_h = rows as u32 * h + (rows as u32 + 1) * gap_px;
        let mut sheet =
            Image { width: sheet_w, height: sheet_h, rgb: vec![40; (sheet_w * sheet_h * 3) as usize] };
        for (k, img) in images.iter().enumerate() {
            assert_eq!((img.width, img.height), (w, h), "tiled images must share one size");
            let x0 = gap_px + (k % columns) as u32 * (w + gap_px);
            let y0 = gap_px + (k / columns) as u32 * (h + gap_px);
            for y in 0..h {
                let src = (y * w * 3) as usize;
                let dst = (((y0 + y) * sheet_w + x0) * 3) as usize;
                sheet.rgb[dst..dst + (w * 3) as usize].copy_from_slice(&img.rgb[src..src + (w * 3) as usize]);
            }
        }
        sheet
    }
}

/// Writes `bytes` to `path` through a temporary file in the same folder and a rename, so that
/// a reader never sees a half-written file.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SimError> {
    let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| SimError::io("creating", dir, e))?;
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    // A failed write (a full disk, a lost permission) takes its temporary file with it.
    let written = std::fs::write(&tmp, bytes)
        .map_err(|e| SimError::io("writing", path, e))
        .and_then(|()| std::fs::rename(&tmp, path).map_err(|e| SimError::io("renaming into", path, e)));
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_abs_diff_of_hand_made_images() {
        let black = Image::black(2, 1);
        let mut grey = Image::black(2, 1);
        grey.rgb = vec![10, 20, 30, 0, 0, 0];
        // |10| + |20| + |30| over 6 channels, and the same again for the second pair.
        assert_eq!(Image::mean_abs_diff(&[black.clone(), black.clone()], &[grey.clone(), grey]), 10.0);
        let same = [black];
        assert_eq!(Image::mean_abs_diff(&same, &same), 0.0);
        assert_eq!(Image::mean_abs_diff(&[], &[]), 0.0);
    }

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file() {
        // Renaming onto a non-empty directory fails after the temporary file was written.
        let dir = std::env::temp_dir().join(format!("fovea-atomic-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(dir.join("target")).unwrap();
        std::fs::write(dir.join("target/inside"), b"x").unwrap();
        let err = write_atomic(&dir.join("target"), b"new bytes").unwrap_err().to_string();
        assert!(err.contains("target"), "{err}");
        let names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .flatten()
            .map(|e| e.file_name().to_string_lossy().into())
            .collect();
        assert_eq!(names, vec!["target".to_string()], "no temporary file left");
        write_atomic(&dir.join("file"), b"ok").unwrap();
        assert_eq!(std::fs::read(dir.join("file")).unwrap(), b"ok");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn tile_places_images_in_a_grid() {
        let mut a = Image::black(2, 1);
        a.rgb[0] = 255;
        let b = Image { width: 2, height: 1, rgb: vec![9; 6] };
        let sheet = Image::tile(&[a, b.clone(), b], 2, 1);
        assert_eq!((sheet.width, sheet.height), (7, 5));
        assert_eq!(sheet.pixel(1, 1), [255, 0, 0]);
        assert_eq!(sheet.pixel(4, 1), [9, 9, 9]);
        assert_eq!(sheet.pixel(1, 3), [9, 9, 9]);
        assert_eq!(sheet.pixel(0, 0), [40, 40, 40]);
    }

    #[test]
    fn png_round_trips_through_the_decoder() {
        let img = Image { width: 3, height: 2, rgb: (0..18).collect() };
        let bytes = img.encode_png();
        let mut reader = png::Decoder::new(std::io::Cursor::new(bytes)).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        assert_eq!(&buf[..info.buffer_size()], &img.rgb[..]);
    }
}
