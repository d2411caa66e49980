//! Video features through an `ffmpeg` subprocess (Debian's ffmpeg, installed by the set-up):
//! AV1 with LeRobot's default settings (libsvtav1, crf 30, GOP 2, yuv420p), which LeRobot
//! decodes frame-accurately.

use crate::format::DatasetError;
use fovea_sim::Image;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// Codec name recorded in info.json.
pub const CODEC: &str = "av1";

fn ffmpeg_error(path: &Path, what: &str, e: impl std::fmt::Display) -> DatasetError {
    DatasetError::File {
        path: path.to_path_buf(),
        source: format!("{what}: {e} (video needs ffmpeg with libsvtav1: run scripts/setup.sh)").into(),
    }
}

/// Encodes `frames` (all the same size) at `fps` into an MP4 at `path`, written atomically.
pub fn encode(frames: &[&Image], fps: u32, path: &Path) -> Result<(), DatasetError> {
    encode_at_rate(frames, (fps, 1), path)
}

/// Encodes `frames` at the frame rate `numerator / denominator` per second (a policy's
/// 25/3 Hz, say) into an MP4 at `path`, written atomically.
pub fn encode_at_rate(frames: &[&Image], rate: (u32, u32), path: &Path) -> Result<(), DatasetError> {
    let Some(first) = frames.first() else { return Ok(()) };
    let mut encoder = VideoEncoder::start(path, (first.width, first.height), rate)?;
    for f in frames {
        encoder.push(f)?;
    }
    encoder.finish()
}

/// An MP4 encoded frame by frame as the frames arrive (`push`), into a temporary file that
/// `finish` moves to its path; dropped unfinished, it stops ffmpeg and removes the file.
pub struct VideoEncoder {
    child: Option<Child>,
    /// ffmpeg's stderr, drained as it comes (an encoder that logs more than a pipe holds must
    /// not stop reading its frames), its first 16 KiB kept for the error message.
    stderr: Option<std::thread::JoinHandle<String>>,
    tmp: PathBuf,
    path: PathBuf,
    size: (u32, u32),
}

fn drain(mut from: impl Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let (mut kept, mut buf) = (Vec::new(), [0u8; 4096]);
        while let Ok(n) = from.read(&mut buf) {
            if n == 0 {
                break;
            }
            let room = (16usize << 10).saturating_sub(kept.len());
            kept.extend_from_slice(&buf[..n.min(room)]);
        }
        String::from_utf8_lossy(&kept).trim().to_string()
    })
}

impl VideoEncoder {
    /// Starts ffmpeg for frames of `(width, height)` at `numerator / denominator` per second.
    pub fn start(
        path: &Path,
        (width, height): (u32, u32),
        (numerator, denominator): (u32, u32),
    ) -> Result<Self, DatasetError> {
        let dir = path.parent().unwrap_or(Path::new("."));
        std::fs::create_dir_all(dir).map_err(|e| ffmpeg_error(path, "creating the folder", e))?;
        let tmp = dir.join(format!(
            ".{}.tmp{}.mp4",
            path.file_name().unwrap_or_default().to_string_lossy(),
            std::process::id()
        ));
        let mut child = Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-f", "rawvideo", "-pix_fmt", "rgb24", "-s"])
            .arg(format!("{width}x{height}"))
            .arg("-r")
            .arg(format!("{numerator}/{denominator}"))
            .args(["-i", "-"])
            .args(["-c:v", "libsvtav1", "-crf", "30", "-g", "2", "-pix_fmt", "yuv420p"])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| ffmpeg_error(path, "starting ffmpeg", e))?;
        let stderr = child.stderr.take().map(drain);
        Ok(VideoEncoder { child: Some(child), stderr, tmp, path: path.to_path_buf(), size: (width, height) })
    }

    /// Sends one frame to the encoder.
    pub fn push(&mut self, frame: &Image) -> Result<(), DatasetError> {
        if (frame.width, frame.height) != self.size {
            return Err(ffmpeg_error(
                &self.path,
                "a frame of another size",
                format!("{}x{} in a {}x{} video", frame.width, frame.height, self.size.0, self.size.1),
            ));
        }
        let written = match self.child.as_mut().and_then(|c| c.stdin.as_mut()) {
            Some(stdin) => stdin.write_all(&frame.rgb),
            None => Err(std::io::Error::other("the encoder was stopped")),
        };
        // ffmpeg stopped reading: its own message says why.
        written.map_err(|_| self.stop())
    }

    /// Waits for ffmpeg and moves the video into place.
    pub fn finish(mut self) -> Result<(), DatasetError> {
        let mut child = self.child.take().expect("finish runs once");
        drop(child.stdin.take());
        let status = child.wait();
        let said = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        match status {
            Ok(s) if s.success() => {}
            Ok(_) => {
                let _ = std::fs::remove_file(&self.tmp);
                return Err(ffmpeg_error(&self.path, "ffmpeg failed", said));
            }
            Err(e) => {
                let _ = std::fs::remove_file(&self.tmp);
                return Err(ffmpeg_error(&self.path, "waiting for ffmpeg", e));
            }
        }
        std::fs::rename(&self.tmp, &self.path).map_err(|e| {
            let _ = std::fs::remove_file(&self.tmp);
            ffmpeg_error(&self.path, "renaming the video into place", e)
        })
    }

    /// Stops ffmpeg after a failed write, removes the temporary file, and says what ffmpeg said.
    fn stop(&mut self) -> DatasetError {
        if let Some(mut c) = self.child.take() {
            drop(c.stdin.take());
            let _ = c.wait();
        }
        let said = self.stderr.take().and_then(|h| h.join().ok()).unwrap_or_default();
        let _ = std::fs::remove_file(&self.tmp);
        ffmpeg_error(&self.path, "ffmpeg failed", said)
    }
}

impl Drop for VideoEncoder {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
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
