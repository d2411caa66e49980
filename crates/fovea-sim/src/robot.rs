//! The robot's constants: one source of truth for the actuator order, joint names, start pose,
//! gripper range and timing (SPEC §2). Everything else (MJCF assembly, env, datasets) reads
//! these.

/// Length of an action and of the `state` observation.
pub const ACTION_DIM: usize = 21;
/// Length of the `environment_state` observation (needle pose, then block pose).
pub const ENV_STATE_DIM: usize = 14;

/// Physics step (SPEC §2).
pub const PHYSICS_DT_S: f64 = 0.002;
/// Control tick: the recording rate, 25 Hz (SPEC §2).
pub const CONTROL_DT_S: f64 = 0.04;
/// Control ticks per policy step: the policy runs at 25 / 3 = 8.333 Hz (SPEC §2).
pub const POLICY_TICKS_PER_STEP: u32 = 3;

/// Physics steps per control tick, derived from the two periods (20).
pub fn physics_steps_per_tick() -> u32 {
    (CONTROL_DT_S / PHYSICS_DT_S).round() as u32
}

/// The three arms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Arm {
    /// The gripper arm at x < 0.
    Left,
    /// The gripper arm at x > 0, turned 180° about z.
    Right,
    /// The 7-DoF arm carrying the stereo camera.
    Camera,
}

impl Arm {
    /// Prefix of the arm's names in the MJCF (`left/waist`, ...).
    pub fn prefix(self) -> &'static str {
        match self {
            Arm::Left => "left",
            Arm::Right => "right",
            Arm::Camera => "camera",
        }
    }

    /// Joint names of the arm (without the gripper), in actuator order.
    pub fn joint_names(self) -> &'static [&'static str] {
        match self {
            Arm::Left | Arm::Right => &GRIPPER_ARM_JOINTS,
            Arm::Camera => &CAMERA_ARM_JOINTS,
        }
    }

    /// Index of the arm's first joint in the 21-D action/state vector.
    pub fn action_offset(self) -> usize {
        match self {
            Arm::Left => 0,
            Arm::Right => 7,
            Arm::Camera => 14,
        }
    }

    /// Index of the arm's gripper value in the action/state vector (gripper arms only).
    pub fn gripper_index(self) -> Option<usize> {
        match self {
            Arm::Left => Some(6),
            Arm::Right => Some(13),
            Arm::Camera => None,
        }
    }
}

/// Gripper-arm joints (ViperX-300S), in actuator order.
pub const GRIPPER_ARM_JOINTS: [&str; 6] =
    ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate"];
/// Camera-arm joints: four ViperX-like, then a 3-DoF wrist.
pub const CAMERA_ARM_JOINTS: [&str; 7] =
    ["waist", "shoulder", "elbow", "forearm_roll", "wrist_pitch", "wrist_yaw", "wrist_roll"];

/// Names of the 21 actuators in the SPEC order (also the names of `state` and `action`).
pub const ACTUATOR_NAMES: [&str; ACTION_DIM] = [
    "left/waist",
    "left/shoulder",
    "left/elbow",
    "left/forearm_roll",
    "left/wrist_angle",
    "left/wrist_rotate",
    "left/gripper",
    "right/waist",
    "right/shoulder",
    "right/elbow",
    "right/forearm_roll",
    "right/wrist_angle",
    "right/wrist_rotate",
    "right/gripper",
    "camera/waist",
    "camera/shoulder",
    "camera/elbow",
    "camera/forearm_roll",
    "camera/wrist_pitch",
    "camera/wrist_yaw",
    "camera/wrist_roll",
];

/// The MJCF joint each actuator drives (a gripper drives its first finger; the second finger
/// follows through an equality constraint).
pub fn actuated_joint_name(index: usize) -> String {
    match index {
        6 => "left/left_finger".to_string(),
        13 => "right/left_finger".to_string(),
        i => ACTUATOR_NAMES[i].to_string(),
    }
}

/// Start pose of each gripper arm (SPEC §2).
pub const GRIPPER_ARM_START: [f64; 6] = [0.0, -0.082, 1.06, 0.0, -0.953, 0.0];
/// Start pose of the camera arm (SPEC §2).
pub const CAMERA_ARM_START: [f64; 7] = [0.0, -0.6, 0.5, 0.0, 0.5, 0.0, 0.0];

/// Finger travel of each gripper finger, metres (SPEC §2): closed .. open.
pub const FINGER_RANGE_M: (f64, f64) = (0.002, 0.037);

/// Normalised gripper command (0 = closed, 1 = open) to finger position, metres.
/// Values outside 0..=1 are clamped to the finger range.
pub fn gripper_to_finger_m(gripper: f64) -> f64 {
    let (lo, hi) = FINGER_RANGE_M;
    lo + gripper.clamp(0.0, 1.0) * (hi - lo)
}

/// Finger position, metres, to the normalised gripper value (0 = closed, 1 = open).
pub fn finger_m_to_gripper(finger_m: f64) -> f64 {
    let (lo, hi) = FINGER_RANGE_M;
    (finger_m - lo) / (hi - lo)
}

/// Base poses (position, quaternion w-x-y-z) of the arms in the world frame (SPEC §2).
pub fn base_pose(arm: Arm) -> ([f64; 3], [f64; 4]) {
    match arm {
        Arm::Left => ([-0.469, 0.032, 0.02], [1.0, 0.0, 0.0, 0.0]),
        Arm::Right => ([0.469, 0.032, 0.02], [0.0, 0.0, 0.0, 1.0]),
        Arm::Camera => ([0.0, -0.513, 0.02], [FRAC_1_SQRT_2, 0.0, 0.0, FRAC_1_SQRT_2]),
    }
}
use std::f64::consts::FRAC_1_SQRT_2;

/// The start action: both gripper arms and the camera arm at their start pose, grippers open.
pub fn start_action() -> [f32; ACTION_DIM] {
    let mut a = [0.0f32; ACTION_DIM];
    for arm in [Arm::Left, Arm::Right] {
        let o = arm.action_offset();
        for (i, q) in GRIPPER_ARM_START.iter().enumerate() {
            a[o + i] = *q as f32;
        }
        a[arm.gripper_index().unwrap_or(o + 6)] = 1.0;
    }
    for (i, q) in CAMERA_ARM_START.iter().enumerate() {
        a[Arm::Camera.action_offset() + i] = *q as f32;
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timing_is_derived_from_the_periods() {
        assert_eq!(physics_steps_per_tick(), 20);
        let policy_hz = 1.0 / (CONTROL_DT_S * POLICY_TICKS_PER_STEP as f64);
        assert!((policy_hz - 8.3333).abs() < 1e-3);
    }

    #[test]
    fn gripper_normalisation_round_trips() {
        assert_eq!(gripper_to_finger_m(0.0), 0.002);
        assert!((gripper_to_finger_m(1.0) - 0.037).abs() < 1e-12);
        assert!((finger_m_to_gripper(gripper_to_finger_m(0.25)) - 0.25).abs() < 1e-12);
        assert_eq!(gripper_to_finger_m(7.0), gripper_to_finger_m(1.0));
    }

    #[test]
    fn start_action_follows_the_spec_layout() {
        let a = start_action();
        assert_eq!(a[2], 1.06);
        assert_eq!(a[6], 1.0);
        assert_eq!(a[9], 1.06);
        assert_eq!(a[13], 1.0);
        assert_eq!(a[15], -0.6);
        assert_eq!(ACTUATOR_NAMES[13], "right/gripper");
        assert_eq!(actuated_joint_name(6), "left/left_finger");
    }
}
