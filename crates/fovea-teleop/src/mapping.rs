//! Operator poses → the robot's 21-D joint targets (SPEC §3).
//!
//! Frames. The client's tracking frame `X` is WebXR's / OpenXR's: +x right, +y up, −z forward.
//! The robot's world frame `W` is z up with the operator (the camera arm) looking toward +y, so
//! `W = (x, −z, y)` of `X` (a proper rotation: right stays right, forward becomes +y, up +z).
//!
//! Mapping. Everything is relative to the moment the operator engaged: a hand that moved by
//! Δp and turned by ΔR (both in `W`) moves its gripper's TCP from where it was at engage by
//! `scale·Δp` and turns it by ΔR; the head's turn ΔR turns the camera's optical axis, and the
//! camera arm aims at the point that far along it (head translation is not used: the camera
//! arm aims, it does not carry the eyes around). Trigger → gripper = 1 − trigger. Joint targets
//! come from the same inverse kinematics as the scripted expert's, warm-started at the previous
//! solution.

use crate::protocol::{Control, Pose};
use fovea_sim::geometry::{self, Mat3, Quat, Vec3};
use fovea_sim::ik::{IkConfig, IkSolver};
use fovea_sim::robot::{Arm, ACTION_DIM};
use fovea_sim::{Env, SimError};

/// A position of the client's frame in the world frame.
pub fn xr_to_world_position(p: [f64; 3]) -> Vec3 {
    [p[0], -p[2], p[1]]
}

/// A world position in the client's frame (inverse of [`xr_to_world_position`]).
pub fn world_to_xr_position(p: Vec3) -> [f64; 3] {
    [p[0], p[2], -p[1]]
}

/// A client quaternion `[x, y, z, w]` as a world quaternion `[w, x, y, z]`: the same turn
/// about the axis expressed in the world frame.
pub fn xr_to_world_quat(q: [f64; 4]) -> Quat {
    let v = xr_to_world_position([q[0], q[1], q[2]]);
    normalize([q[3], v[0], v[1], v[2]])
}

/// A world quaternion `[w, x, y, z]` as a client quaternion `[x, y, z, w]`.
pub fn world_to_xr_quat(q: Quat) -> [f64; 4] {
    let v = world_to_xr_position([q[1], q[2], q[3]]);
    [v[0], v[1], v[2], q[0]]
}

/// A client pose as a world position and rotation matrix.
pub fn xr_pose_to_world(p: &Pose) -> (Vec3, Mat3) {
    (xr_to_world_position(p.position), geometry::quat_to_mat(xr_to_world_quat(p.orientation)))
}

/// A world position and rotation matrix as a client pose.
pub fn world_to_xr_pose(position: Vec3, rotation: &Mat3) -> Pose {
    Pose {
        position: world_to_xr_position(position),
        orientation: world_to_xr_quat(geometry::mat_to_quat(rotation)),
    }
}

fn normalize(q: Quat) -> Quat {
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// The relative mapping of one hand: the TCP target for the hand pose `hand`, given the hand's
/// and the TCP's poses at engage (all world frame). Position `tcp0 + scale·(p − p0)`, rotation
/// `R·R0ᵀ·T0`.
pub fn relative_target(
    hand_at_engage: (Vec3, Mat3),
    tcp_at_engage: (Vec3, Mat3),
    hand: (Vec3, Mat3),
    scale: f64,
) -> (Vec3, Mat3) {
    let position = geometry::add_scaled(tcp_at_engage.0, scale, geometry::sub(hand.0, hand_at_engage.0));
    let turn = geometry::mat_mul(&hand.1, &geometry::transpose(&hand_at_engage.1));
    (position, geometry::mat_mul(&turn, &tcp_at_engage.1))
}

/// Settings of the mapping.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MappingConfig {
    /// TCP metres per hand metre. Default: 1.
    pub position_scale: f64,
}

impl Default for MappingConfig {
    fn default() -> Self {
        MappingConfig { position_scale: 1.0 }
    }
}

/// Poses captured when the operator engaged.
#[derive(Clone, Copy, Debug)]
struct Anchor {
    hands: [(Vec3, Mat3); 2],
    tcps: [(Vec3, Mat3); 2],
    head: Mat3,
    camera_eye: Vec3,
    camera_axis: Vec3,
    look_distance_m: f64,
}

/// Turns control messages into joint targets. One per episode (create after `Env::reset`).
pub struct TeleopMapping {
    ik: IkSolver,
    config: MappingConfig,
    /// Joints of the last solution: left, right, camera (radians).
    joints: [Vec<f64>; 3],
    grippers: [f64; 2],
    anchor: Option<Anchor>,
}

/// The sites whose poses the mapping moves (the IK's tool sites).
pub const TCP_SITES: [&str; 2] = [Arm::Left.tool_site(), Arm::Right.tool_site()];
/// The camera arm's optical centre site (x axis = optical axis).
pub const CAMERA_SITE: &str = Arm::Camera.tool_site();

impl TeleopMapping {
    /// A mapping that starts from the joints of `state` (the 21-D state after reset).
    pub fn new(env: &Env, state: &[f32; ACTION_DIM], config: MappingConfig) -> Result<Self, SimError> {
        let ik = env.ik_solver(IkConfig::default())?;
        let arm = |a: Arm, n: usize| {
            let o = a.action_offset();
            state[o..o + n].iter().map(|v| *v as f64).collect::<Vec<f64>>()
        };
        let joints = [arm(Arm::Left, 6), arm(Arm::Right, 6), arm(Arm::Camera, 7)];
        let grippers = [state[6] as f64, state[13] as f64];
        Ok(TeleopMapping { ik, config, joints, grippers, anchor: None })
    }

    /// True between [`TeleopMapping::engage`] and [`TeleopMapping::disengage`].
    pub fn engaged(&self) -> bool {
        self.anchor.is_some()
    }

    /// Remembers the operator's poses in `control` and the robot's poses now.
    pub fn engage(&mut self, env: &Env, control: &Control) -> Result<(), SimError> {
        let tcp = |name: &str| env.site_pose(name);
        let (camera_eye, cam) = env.site_pose(CAMERA_SITE)?;
        let camera_axis = [cam[0], cam[3], cam[6]];
        // Aim at the distance where the optical axis meets the table (z = 0), within reason.
        let look_distance_m =
            if camera_axis[2] < -1e-3 { (-camera_eye[2] / camera_axis[2]).clamp(0.2, 2.0) } else { 0.6 };
        self.anchor = Some(Anchor {
            hands: [xr_pose_to_world(&control.left.pose), xr_pose_to_world(&control.right.pose)],
            tcps: [tcp(TCP_SITES[0])?, tcp(TCP_SITES[1])?],
            head: xr_pose_to_world(&control.head).1,
            camera_eye,
            camera_axis,
            look_distance_m,
        });
        Ok(())
    }

    /// Stops following; the last targets stay where they were.
    pub fn disengage(&mut self) {
        self.anchor = None;
    }

    /// The joint targets for `control` (the last targets again when not engaged).
    pub fn action(&mut self, control: &Control) -> [f32; ACTION_DIM] {
        if let Some(anchor) = self.anchor {
            for (k, (arm, hand)) in
                [(Arm::Left, &control.left), (Arm::Right, &control.right)].into_iter().enumerate()
            {
                let (pos, rot) = relative_target(
                    anchor.hands[k],
                    anchor.tcps[k],
                    xr_pose_to_world(&hand.pose),
                    self.config.position_scale,
                );
                self.joints[k] = self.ik.solve_tcp_either_wrist(arm, pos, &rot, &self.joints[k]).joints;
                self.grippers[k] = (1.0 - hand.trigger).clamp(0.0, 1.0);
            }
            let head = xr_pose_to_world(&control.head).1;
            let turn = geometry::mat_mul(&head, &geometry::transpose(&anchor.head));
            let axis = geometry::mat_mul_vec(&turn, anchor.camera_axis);
            let target = geometry::add_scaled(anchor.camera_eye, anchor.look_distance_m, axis);
            self.joints[2] = self.ik.solve_look_at(target, &self.joints[2]).joints;
        }
        self.current_action()
    }

    /// The targets of the last solution.
    pub fn current_action(&self) -> [f32; ACTION_DIM] {
        let mut action = [0.0f32; ACTION_DIM];
        for (k, arm) in [Arm::Left, Arm::Right, Arm::Camera].into_iter().enumerate() {
            let o = arm.action_offset();
            for (i, q) in self.joints[k].iter().enumerate() {
                action[o + i] = *q as f32;
            }
            if let Some(g) = arm.gripper_index() {
                action[g] = self.grippers[k] as f32;
            }
        }
        action
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: &[f64], b: &[f64], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn client_axes_land_on_the_world_axes_by_hand() {
        // Right stays right, forward (−z) becomes +y, up (+y) becomes +z.
        assert_eq!(xr_to_world_position([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0]);
        assert_eq!(xr_to_world_position([0.0, 0.0, -1.0]), [0.0, 1.0, 0.0]);
        assert_eq!(xr_to_world_position([0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(world_to_xr_position(xr_to_world_position([0.3, -0.2, 0.7])), [0.3, -0.2, 0.7]);
        // A quarter turn about the client's up axis is a quarter turn about world z.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!(close(&xr_to_world_quat([0.0, h, 0.0, h]), &[h, 0.0, 0.0, h], 1e-12));
        assert!(close(&world_to_xr_quat([h, 0.0, 0.0, h]), &[0.0, h, 0.0, h], 1e-12));
    }

    #[test]
    fn a_hand_that_moves_and_turns_moves_and_turns_the_tcp_alike() {
        let i3 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let yaw90 = geometry::quat_to_mat(geometry::yaw_quat(std::f64::consts::FRAC_PI_2));
        let tcp0 = ([0.1, 0.4, 0.2], i3);
        let hand0 = ([5.0, 5.0, 5.0], yaw90);
        // The hand goes 10 cm right, 5 cm forward and turns a further quarter turn left.
        let hand = ([5.1, 5.05, 5.0], geometry::mat_mul(&yaw90, &yaw90));
        let (p, r) = relative_target(hand0, tcp0, hand, 1.0);
        assert!(close(&p, &[0.2, 0.45, 0.2], 1e-12));
        assert!(close(&r, &yaw90, 1e-12));
        let (p, _) = relative_target(hand0, tcp0, hand, 0.5);
        assert!(close(&p, &[0.15, 0.425, 0.2], 1e-12));
        // Unmoved hand: unmoved TCP.
        let (p, r) = relative_target(hand0, tcp0, hand0, 1.0);
        assert!(close(&p, &tcp0.0, 1e-12) && close(&r, &i3, 1e-12));
    }

    #[test]
    fn pose_conversion_round_trips() {
        let m = geometry::quat_to_mat(normalize([0.9, 0.1, -0.3, 0.2]));
        let pose = world_to_xr_pose([0.1, 0.2, 0.3], &m);
        let (p, back) = xr_pose_to_world(&pose);
        assert!(close(&p, &[0.1, 0.2, 0.3], 1e-12));
        assert!(close(&back, &m, 1e-9));
    }
}
