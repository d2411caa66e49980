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
