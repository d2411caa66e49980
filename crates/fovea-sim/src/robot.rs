//! The robot's constants: one source of truth for the actuator order, joint, site and actuator
//! names, start pose, gripper range and timing, as in the original AV-ALOHA
//! (docs/av-aloha.md §2, §3, §7). Everything else (MJCF assembly, env, datasets) reads
//! these.

/// Length of an action and of the `state` observation.
pub const ACTION_DIM: usize = 21;

/// Physics step (docs/av-aloha.md §7).
pub const PHYSICS_DT_S: f64 = 0.002;
/// Control tick: the recording rate, 25 Hz (docs/av-aloha.md §7).
pub const CONTROL_DT_S: f64 = 0.04;
/// Control ticks per policy step: the policy runs at 25 / 3 = 8.333 Hz (docs/av-aloha.md §7).
pub const POLICY_TICKS_PER_STEP: u32 = 3;

/// The recording rate in frames per second: one frame per control tick (25).
pub fn recording_fps() -> u32 {
    (1.0 / CONTROL_DT_S).round() as u32
}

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
    /// Prefix of the arm's names in the MJCF (`left_waist`, `middle_wrist_1_joint`, ...).
    pub fn prefix(self) -> &'static str {
        match self {
            Arm::Left => "left",
            Arm::Right => "right",
            Arm::Camera => "middle",
        }
    }

    /// The MJCF name of one of the arm's joints (`left_waist`, `middle_wrist_3_joint`).
    pub fn joint(self, joint: &str) -> String {
        format!("{}_{joint}", self.prefix())
    }

    /// The site that inverse kinematics and the scripted expert drive: between the fingertips
    /// for the gripper arms (`<arm>_gripper`), the stereo pair's centre for the camera arm
    /// (`middle_zed_camera_center`, x = optical axis, y = image left, z = image up).
    pub const fn tool_site(self) -> &'static str {
        match self {
            Arm::Left => "left_gripper",
            Arm::Right => "right_gripper",
            Arm::Camera => "middle_zed_camera_center",
        }
    }

    /// The end-effector site whose pose the datasets record (`<arm>_arm_pose`): the original's
    /// teleoperation site (`<arm>_gripper_control`, `middle_zed_camera_center`).
    pub const fn pose_site(self) -> &'static str {
        match self {
            Arm::Left => "left_gripper_control",
            Arm::Right => "right_gripper_control",
            Arm::Camera => "middle_zed_camera_center",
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

/// Action/state indices of the two gripper arms' joints (the grippers excluded), left arm
/// first.
pub fn gripper_arm_joint_indices() -> [usize; 12] {
    std::array::from_fn(|k| if k < 6 { Arm::Left } else { Arm::Right }.action_offset() + k % 6)
}

/// Gripper-arm joints (ViperX-300S), in actuator order.
pub const GRIPPER_ARM_JOINTS: [&str; 6] =
    ["waist", "shoulder", "elbow", "forearm_roll", "wrist_angle", "wrist_rotate"];
/// Camera-arm joints: four as on the ViperX, then wrist_1 (x), wrist_2 (−y), wrist_3 (−z).
pub const CAMERA_ARM_JOINTS: [&str; 7] =
    ["waist", "shoulder", "elbow", "forearm_roll", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"];

/// Names of the 21 actuators in the original's order (also the names of `state` and
/// `action`).
pub const ACTUATOR_NAMES: [&str; ACTION_DIM] = [
    "left_waist",
    "left_shoulder",
    "left_elbow",
    "left_forearm_roll",
    "left_wrist_angle",
    "left_wrist_rotate",
    "left_gripper",
    "right_waist",
    "right_shoulder",
    "right_elbow",
    "right_forearm_roll",
    "right_wrist_angle",
    "right_wrist_rotate",
    "right_gripper",
    "middle_waist",
    "middle_shoulder",
    "middle_elbow",
    "middle_forearm_roll",
    "middle_wrist_1_joint",
    "middle_wrist_2_joint",
    "middle_wrist_3_joint",
];

/// The MJCF joint each actuator drives (a gripper drives its arm's `left_finger`; the
/// `right_finger` follows through an equality constraint).
pub fn actuated_joint_name(index: usize) -> String {
    match index {
        6 => "left_left_finger".to_string(),
        13 => "right_left_finger".to_string(),
        i => ACTUATOR_NAMES[i].to_string(),
    }
}

/// The finger joint whose position a gripper arm reports as its gripper state. The original
/// reads the actuated finger on the left arm but the follower on the right arm
/// (docs/av-aloha.md §2.6); kept, since datasets made for the original carry that value.
pub fn reported_finger_joint(arm: Arm) -> Option<&'static str> {
    match arm {
        Arm::Left => Some("left_left_finger"),
        Arm::Right => Some("right_right_finger"),
        Arm::Camera => None,
    }
}

/// The follower finger of a gripper arm (it mirrors the actuated one).
pub fn follower_finger_joint(arm: Arm) -> Option<&'static str> {
    match arm {
        Arm::Left => Some("left_right_finger"),
        Arm::Right => Some("right_right_finger"),
        Arm::Camera => None,
    }
}

/// Start pose of each gripper arm (docs/av-aloha.md §7).
pub const GRIPPER_ARM_START: [f64; 6] = [0.0, -0.082, 1.06, 0.0, -0.953, 0.0];
/// Start pose of the camera arm (docs/av-aloha.md §3: G, every task).
pub const CAMERA_ARM_START: [f64; 7] = [0.0, -0.6, 0.5, 0.0, 0.5, 0.0, 0.0];

/// Commanded finger travel, metres (docs/av-aloha.md §2.6, the actuator's ctrlrange): closed ..
/// open. The joint itself ranges over 0 .. 0.041 m.
pub const FINGER_RANGE_M: (f64, f64) = (0.002, 0.037);

/// Normalised gripper command (0 = closed, 1 = open) to finger position, metres.
/// The command is clipped to 0..=1 first, as the original does.
pub fn gripper_to_finger_m(gripper: f64) -> f64 {
    let (lo, hi) = FINGER_RANGE_M;
    lo + gripper.clamp(0.0, 1.0) * (hi - lo)
}

/// Finger position, metres, to the normalised gripper value (0 = closed, 1 = open). Not
/// clipped (the original's state ranges about −0.057 .. 1.114).
pub fn finger_m_to_gripper(finger_m: f64) -> f64 {
    let (lo, hi) = FINGER_RANGE_M;
    (finger_m - lo) / (hi - lo)
}

/// Base poses (position, quaternion w-x-y-z) of the arms in the world frame (docs/av-aloha.md
/// §2.1, §3: the camera arm's base is turned by euler z = 1.5707, as written there).
pub fn base_pose(arm: Arm) -> ([f64; 3], [f64; 4]) {
    match arm {
        Arm::Left => ([-0.469, 0.032, 0.02], [1.0, 0.0, 0.0, 0.0]),
        Arm::Right => ([0.469, 0.032, 0.02], [0.0, 0.0, 0.0, 1.0]),
        Arm::Camera => {
            // The original's literal, not π/2 (0.1 mrad short of it).
            #[allow(clippy::approx_constant)]
            let half_yaw = 1.5707f64 / 2.0;
            ([0.0, -0.513, 0.02], [half_yaw.cos(), 0.0, 0.0, half_yaw.sin()])
        }
    }
}

/// Yaw of each gripper arm's `<arm>_gripper_control` site about its gripper link's z
/// (docs/av-aloha.md §2.2): +1.57 on the left arm, −1.57 on the right.
pub fn control_site_yaw(arm: Arm) -> f64 {
    match arm {
        Arm::Right => -1.57,
        _ => 1.57,
    }
}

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
        // The state is not clipped: a finger pressed past the closed command reads below 0.
        assert!((finger_m_to_gripper(0.0) + 0.002 / 0.035).abs() < 1e-12);
    }

    #[test]
    fn start_action_follows_the_spec_layout() {
        let a = start_action();
        assert_eq!(a[2], 1.06);
        assert_eq!(a[6], 1.0);
        assert_eq!(a[9], 1.06);
        assert_eq!(a[13], 1.0);
        assert_eq!(a[15], -0.6);
        assert_eq!(ACTUATOR_NAMES[13], "right_gripper");
        assert_eq!(ACTUATOR_NAMES[20], "middle_wrist_3_joint");
        assert_eq!(actuated_joint_name(6), "left_left_finger");
        assert_eq!(Arm::Camera.joint(CAMERA_ARM_JOINTS[4]), "middle_wrist_1_joint");
    }
}
