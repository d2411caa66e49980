//! The names of a dataset's features, as LeRobot and the original's datasets name them: one
//! place for every crate that reads or writes them.

/// The robot's joint state, 21 values (`observation.state`).
pub const STATE: &str = "observation.state";
/// The task objects' poses (`observation.environment_state`), of the task's length.
pub const ENVIRONMENT_STATE: &str = "observation.environment_state";
/// The joint targets commanded, 21 values.
pub const ACTION: &str = "action";
/// The left eye's gaze, (x, y) in [−1, 1] of the left image.
pub const LEFT_EYE: &str = "left_eye";
/// The right eye's gaze, in the right image.
pub const RIGHT_EYE: &str = "right_eye";
/// The left TCP's 4×4 world pose, row-major.
pub const LEFT_ARM_POSE: &str = "left_arm_pose";
/// The right TCP's pose.
pub const RIGHT_ARM_POSE: &str = "right_arm_pose";
/// The camera arm's optical centre's pose.
pub const MIDDLE_ARM_POSE: &str = "middle_arm_pose";

/// The image feature of a camera (`observation.images.zed_cam_left`).
pub fn image(camera_name: &str) -> String {
    format!("observation.images.{camera_name}")
}
