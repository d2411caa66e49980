//! Video features through an `ffmpeg` subprocess (Debian's ffmpeg, installed by the set-up):
//! AV1 with LeRobot's default settings (libsvtav1, crf 30, GOP 2, yuv420p), which LeRobot
//! decodes frame-accurately.

use crate::lerobot::DatasetError;
use fovea_sim::Image;
use std::io::{Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};

/// Codec name recorded in info.json.
pub const CODEC: &str = "av1";

fn ffmpeg_error(path: &Path, what: &str, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::File {
        path: path.to_path_buf(),
        message: format!("{what}: {e} (video needs ffmpeg with libsvtav1: run scripts/setup.sh)"),
    }
}

/// Encodes `frames` (all the same size) at `fps` into an MP4 at `path`, written atomically.
pub fn encode(frames: &[&Image], fps: u32, path: &Path) -> Result<(), DatasetError> {
    encode_at_rate(frames, (fps, 1), path)
}

/// Encodes `frames` at the frame rate `numerator / denominator` per second (a policy's
/// 25/3 Hz, say) into an MP4 at `path`, written atomically.
pub fn encode_at_rate(
    frames: &[&Image],
    (numerator, denominator): (u32, u32),
    path: &Path,
) -> Result<(), DatasetError> {
    let Some(first) = frames.first() else { return Ok(()) };
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|e| ffmpeg_error(path, "creating the folder", e))?;
    let tmp = dir.join(format!(
        ".{}.tmp{}.mp4",
        path.file_name().unwrap_or_default().to_string_lossy(),
        std::process::id()
    ));
    let size = format!("{}x{}", first.width, first.height);
    let mut child = Command::new("ffmpeg")
        .args([
            "-v",
            "error",
            "-y",
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            &size,
            "-r",
            &format!("{numerator}/{denominator}"),
            "-i",
            "-",
        ])
        .args(["-c:v", "libsvtav1", "-crf", "30", "-g", "2", "-pix_fmt", "yuv420p"])
        .arg(&tmp)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| ffmpeg_error(path, "starting ffmpeg", e))?;
    let mut piped = Ok(());
    if let Some(stdin) = child.stdin.as_mut() {
        piped = frames.iter().try_for_each(|f| stdin.write_all(&f.rgb));
    }
    drop(child.stdin.take());
    // Wait even when piping failed: ffmpeg's own message says why it stopped reading.
    let out = child.wait_with_output().map_err(|e| ffmpeg_error(path, "waiting for ffmpeg", e))?;
    if !out.status.success() || piped.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return Err(ffmpeg_error(path, "ffmpeg failed", String::from_utf8_lossy(&out.stderr).trim()));
    }
    std::fs::rename(&tmp, path).map_err(|e| ffmpeg_error(path, "renaming the video into place", e))
}

/// Decodes `frames` frames of `width`×`height` starting at `from_s` seconds.
pub fn decode(
    path: &Path,
    from_s: f64,
    frames: usize,
    (width, height): (u32, u32),
) -> Result<Vec<Image>, DatasetError> {
    let mut child = Command::new("ffmpeg")
        .args(["-v", "error", "-ss", &format!("{from_s:.6}"), "-i"])
        .arg(path)
        .args([
            "-frames:v",
            &frames.to_string(),
            "-f",
            "rawvideo",
            "-pix_fmt",
            "rgb24",
            "-s",
            &format!("{width}x{height}"),
            "-",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| ffmpeg_error(path, "starting ffmpeg", e))?;
    let mut raw = Vec::new();
    child
        .stdout
        .take()
        .map(|mut s| s.read_to_end(&mut raw))
        .transpose()
        .map_err(|e| ffmpeg_error(path, "reading frames", e))?;
    let out = child.wait_with_output().map_err(|e| ffmpeg_error(path, "waiting for ffmpeg", e))?;
    if !out.status.success() {
        return Err(ffmpeg_error(
            path,
            "ffmpeg could not decode",
            String::from_utf8_lossy(&out.stderr).trim(),
        ));
    }
    let n = (width * height * 3) as usize;
    if n == 0 {
        return Err(ffmpeg_error(path, "decoding", "the dataset's info.json gives no image size"));
    }
    if raw.len() < frames * n {
        return Err(ffmpeg_error(path, "decoding", format!("got {} of {frames} frames", raw.len() / n)));
    }
    Ok(raw.chunks_exact(n).take(frames).map(|c| Image { width, height, rgb: c.to_vec() }).collect())
}
