//! Arguments shared by several subcommands.

use anyhow::Result;
use clap::Args;
use fovea_sim::Camera;

/// Which cameras to render, and at what size.
#[derive(Args, Clone)]
pub struct CameraArgs {
    /// Cameras: `all` or a comma-separated list (zed_cam_left, zed_cam_right, wrist_cam_left,
    /// wrist_cam_right, overhead_cam, worms_eye_cam). The policy needs zed_cam_left.
    #[arg(long, default_value = "all")]
    pub cameras: String,
    /// Image width, pixels.
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 240)]
    pub height: u32,
}

impl CameraArgs {
    /// The parsed camera list.
    pub fn camera_list(&self) -> Result<Vec<Camera>> {
        Ok(Camera::parse_list(&self.cameras)?)
    }

    /// (width, height).
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// Progress of a long command: a bar on a terminal; without one (a log file, a batch job) a
/// line on stderr every `every` items and at the end, with the rate and the time left.
pub struct Progress {
    bar: indicatif::ProgressBar,
    tty: bool,
    label: String,
    unit: &'static str,
    total: u64,
    every: u64,
    started: std::time::Instant,
}

impl Progress {
    /// Progress over `total` items (`unit`: "episodes", "rollouts"), a line every 2 % of
    /// them (at least every item, at most every 50) when there is no terminal.
    pub fn new(label: &str, total: u64, unit: &'static str) -> Result<Self> {
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let bar = if tty { indicatif::ProgressBar::new(total) } else { indicatif::ProgressBar::hidden() };
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{prefix:>8}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{per_sec}}  eta {{eta}}  {{msg}}"
            ))?
            .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        Ok(Progress {
            bar,
            tty,
            label: label.to_string(),
            unit,
            total,
            every: (total / 50).clamp(1, 50),
            started: std::time::Instant::now(),
        })
    }

    /// `done` items finished (`ran` of them by this invocation, for the rate); `message`
    /// says what the last one did.
    pub fn update(&self, done: u64, ran: u64, message: &str) {
        self.bar.set_position(done);
        self.bar.set_message(message.to_string());
        let total = self.total;
        if !self.tty && (done.is_multiple_of(self.every) || done == total) {
            let secs = self.started.elapsed().as_secs_f64();
            let per_min = 60.0 * ran as f64 / secs.max(1e-9);
            let left = total.saturating_sub(done) as f64 / (per_min / 60.0).max(1e-9);
            eprintln!(
                "{} {done}/{total} {}  {per_min:.1}/min  eta {}  {message}",
                self.label,
                self.unit,
                indicatif::HumanDuration(std::time::Duration::from_secs_f64(left))
            );
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
