//! The six observation cameras of AV-ALOHA (docs/av-aloha.md §4) and their dataset names.

use crate::SimError;
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// A camera of the scene. The name is the MJCF camera name and the dataset key suffix
/// (`observation.images.<name>`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Camera {
    /// Left camera of the stereo pair on the camera arm (fovy 95°): the policy's input.
    ZedLeft,
    /// Right camera of the stereo pair, 6 cm to the right of the left one.
    ZedRight,
    /// Wrist camera of the left gripper arm (fovy 58°).
    WristLeft,
    /// Wrist camera of the right gripper arm (fovy 58°).
    WristRight,
    /// Overhead camera above the front edge, tilted 25° to look down across the table (fovy 58°).
    Overhead,
    /// Low camera in front of the table (fovy 58°).
    WormsEye,
}

impl Camera {
    /// All cameras, in dataset order.
    pub const ALL: [Camera; 6] = [
        Camera::ZedLeft,
        Camera::ZedRight,
        Camera::WristLeft,
        Camera::WristRight,
        Camera::Overhead,
        Camera::WormsEye,
    ];

    /// MJCF and dataset name.
    pub fn name(self) -> &'static str {
        match self {
            Camera::ZedLeft => "zed_cam_left",
            Camera::ZedRight => "zed_cam_right",
            Camera::WristLeft => "wrist_cam_left",
            Camera::WristRight => "wrist_cam_right",
            Camera::Overhead => "overhead_cam",
            Camera::WormsEye => "worms_eye_cam",
        }
    }

    /// Parses `all` or a comma-separated list of camera names.
    pub fn parse_list(list: &str) -> Result<Vec<Camera>, SimError> {
        if list.trim() == "all" {
            return Ok(Camera::ALL.to_vec());
        }
        let mut cams = Vec::new();
        for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let cam: Camera = name.parse()?;
            if !cams.contains(&cam) {
                cams.push(cam);
            }
        }
        if cams.is_empty() {
            return Err(SimError::UnknownCamera { given: list.to_string(), known: known_names() });
        }
        Ok(cams)
    }
}

/// Projects a world point into a camera image (pinhole model, as MuJoCo renders).
///
/// `cam_pos` and `cam_mat` are the camera's world pose as MuJoCo reports it (`cam_xpos`,
/// row-major `cam_xmat` whose columns are the camera's x = image right, y = image up, and z,
/// the camera looks along −z). Returns pixel coordinates (x right, y down, origin at the
/// top-left corner of the top-left pixel, so pixel `i` spans `i..i+1`), or `None` for points
/// behind the camera. The point may land outside the image.
pub fn project_to_pixel(
    cam_pos: [f64; 3],
    cam_mat: &[f64; 9],
    fovy_deg: f64,
    (width, height): (u32, u32),
    point: [f64; 3],
) -> Option<[f64; 2]> {
    let p = crate::geometry::world_to_local(cam_pos, cam_mat, point);
    let depth = -p[2];
    if depth <= 1e-9 {
        return None;
    }
    let focal_px = 0.5 * height as f64 / (0.5 * fovy_deg.to_radians()).tan();
    Some([0.5 * width as f64 + focal_px * p[0] / depth, 0.5 * height as f64 - focal_px * p[1] / depth])
}

/// Pixel coordinates to the normalised gaze convention of the datasets (SPEC §3):
/// x/W·2−1, y/H·2−1, so (−1, −1) is the top-left corner and (1, 1) the bottom-right.
pub fn pixel_to_normalized([x, y]: [f64; 2], (width, height): (u32, u32)) -> [f64; 2] {
    [x / width as f64 * 2.0 - 1.0, y / height as f64 * 2.0 - 1.0]
}

/// The inverse of [`pixel_to_normalized`]: normalised gaze to pixel coordinates in an image of
/// `width`×`height`.
pub fn normalized_to_pixel([x, y]: [f64; 2], (width, height): (u32, u32)) -> [f64; 2] {
    [(x + 1.0) * 0.5 * width as f64, (y + 1.0) * 0.5 * height as f64]
}

fn known_names() -> String {
    Camera::ALL.iter().map(|c| c.name()).collect::<Vec<_>>().join(", ")
}

impl FromStr for Camera {
    type Err = SimError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Camera::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| SimError::UnknownCamera { given: s.to_string(), known: known_names() })
    }
}

impl std::fmt::Display for Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_names_lists_and_all() {
        assert_eq!("overhead_cam".parse::<Camera>().unwrap(), Camera::Overhead);
        assert_eq!(Camera::parse_list("all").unwrap().len(), 6);
        assert_eq!(
            Camera::parse_list("zed_cam_left, worms_eye_cam,zed_cam_left").unwrap(),
            vec![Camera::ZedLeft, Camera::WormsEye]
        );
    }

    #[test]
    fn projection_by_hand() {
        // Camera at the origin looking along -z, fovy 90°, 320x240: focal length 120 px.
        let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let px = project_to_pixel([0.0; 3], &identity, 90.0, (320, 240), [0.5, 0.25, -1.0]).unwrap();
        assert!((px[0] - 220.0).abs() < 1e-9 && (px[1] - 90.0).abs() < 1e-9, "{px:?}");
        assert!(project_to_pixel([0.0; 3], &identity, 90.0, (320, 240), [0.0, 0.0, 1.0]).is_none());
        assert_eq!(pixel_to_normalized([220.0, 90.0], (320, 240)), [0.375, -0.25]);
        assert_eq!(pixel_to_normalized([0.0, 240.0], (320, 240)), [-1.0, 1.0]);
        assert_eq!(normalized_to_pixel([0.375, -0.25], (320, 240)), [220.0, 90.0]);
        assert_eq!(normalized_to_pixel([0.0, 0.0], (640, 480)), [320.0, 240.0], "the centre");
    }

    #[test]
    fn unknown_camera_names_the_valid_ones() {
        let err = Camera::parse_list("zed_cam_left,top").unwrap_err().to_string();
        assert!(err.contains("unknown camera 'top'"), "{err}");
        assert!(err.contains("worms_eye_cam"), "{err}");
    }
}
