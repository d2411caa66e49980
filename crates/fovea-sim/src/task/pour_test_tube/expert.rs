//! The pour-test-tube expert's plan: both grippers come in level from their sides and grasp
//! their tube 3.5 cm below its mouth; the left lifts the target tube to the pouring place, the
//! right lifts the source tube beside it and tips it about world x, its mouth moving to just
//! above and before the target's, until the ball rolls out into the target (reward 3). The
//! eyes go to the source tube until both are held, then to the target tube.
//!
//! Frames: world. A tube's tilt turns its axis from +z toward +y.

use super::{TUBE_MOUTH_Z_M, TUBE_OUTER_HALF_WIDTH_M};
use crate::geometry::{self, Quat, Vec3};
use crate::robot::Arm;
use crate::task::plan::{level, ArmTarget, ExpertPlan, Stage, Targets};
use crate::task::SceneView;
use crate::SimError;

/// The source tube, with the ball.
const TUBE1: &str = "tube1";
/// The target tube.
const TUBE2: &str = "tube2";

/// Height of the grasp above a tube's origin: 3.5 cm below its mouth.
const GRASP_Z_M: f64 = TUBE_MOUTH_Z_M - 0.035;
/// How far the tool site stays back from the tube's axis along the gripper: the fingertips
/// then reach the axis.
const TCP_BACK_M: f64 = 0.013;
/// Where the grippers wait before sliding in, outward from their tube along x.
const APPROACH_X_M: f64 = 0.10;
/// The target tube's mouth while pouring, world frame.
const TARGET_MOUTH_M: Vec3 = [-0.01, 0.03, 0.16];
/// The source tube's mouth while the ball rolls out, from the target's mouth: before it along
/// −y (the ball leaves moving toward +y) and above its rim.
const POUR_FROM_TARGET_M: Vec3 = [0.0, -0.015, 0.03];
/// The source tube's last tilt from the vertical, degrees: the ball rolls out past 90.
const POUR_TILT_DEG: f64 = 105.0;

/// A point of a tube: `local` in its body frame, world frame.
fn tube_point(env: &dyn SceneView, tube: &str, local: Vec3) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose(tube)?;
    Ok(geometry::add(pos, geometry::mat_mul_vec(&geometry::quat_to_mat(quat), local)))
}

/// The centre of a tube's mouth, world frame.
fn mouth(env: &dyn SceneView, tube: &str) -> Result<Vec3, SimError> {
    tube_point(env, tube, [0.0, 0.0, TUBE_MOUTH_Z_M])
}

/// The plan, for a scene right after reset.
pub fn plan() -> ExpertPlan {
    ExpertPlan {
        stages: stages(),
        attention_point: |env, attention| match attention {
            TUBE2 => mouth(env, TUBE2),
            _ => mouth(env, TUBE1),
        },
        measure_holds: vec![
            (GRASP_CLOSED_STAGE, Arm::Left, |env| mouth(env, TUBE2)),
            (GRASP_CLOSED_STAGE, Arm::Right, |env| mouth(env, TUBE1)),
        ],
        primary_body: TUBE1,
        retry_other_wrist: false,
    }
}

/// Index of the stage after which both grippers hold their tube.
const GRASP_CLOSED_STAGE: usize = 2;

/// Where an arm's tool site grasps `tube` (level, from its side), `out_m` further out along x.
fn grasp(env: &dyn SceneView, arm: Arm, tube: &str, out_m: f64) -> Result<ArmTarget, SimError> {
    let side = if arm == Arm::Right { 1.0 } else { -1.0 };
    let p = tube_point(env, tube, [0.0, 0.0, GRASP_Z_M])?;
    Ok(ArmTarget { pos: [p[0] + side * (TCP_BACK_M + out_m), p[1], p[2]], quat: level(arm), gripper: 1.0 })
}

/// The rotation that tilts a tube's axis by `tilt_deg` from +z toward +y (about world x).
fn tilt(tilt_deg: f64) -> Quat {
    let half = -tilt_deg.to_radians() / 2.0;
    [half.cos(), half.sin(), 0.0, 0.0]
}

/// The right arm's target that puts the source tube's mouth at `mouth_m`, tilted by
/// `tilt_deg`, keeping the grasp.
fn source_at(t: &Targets, mouth_m: Vec3, tilt_deg: f64) -> ArmTarget {
    let q = tilt(tilt_deg);
    let r = geometry::quat_to_mat(q);
    ArmTarget {
        pos: geometry::add(mouth_m, geometry::mat_mul_vec(&r, t.held_offsets[1])),
        quat: geometry::quat_mul(q, level(Arm::Right)),
        gripper: t.right.gripper,
    }
}

/// The left arm's target that holds the target tube's mouth at [`TARGET_MOUTH_M`].
fn target_held(t: &Targets) -> ArmTarget {
    ArmTarget { pos: geometry::add(TARGET_MOUTH_M, t.held_offsets[0]), ..t.left }
}

/// The source tube's mouth while pouring.
fn pour_point() -> Vec3 {
    geometry::add(TARGET_MOUTH_M, POUR_FROM_TARGET_M)
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 1.2,
            attention: TUBE1,
            plan: |env, _| {
                Ok((
                    grasp(env, Arm::Left, TUBE2, APPROACH_X_M)?,
                    grasp(env, Arm::Right, TUBE1, APPROACH_X_M)?,
                ))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: TUBE1,
            plan: |env, _| Ok((grasp(env, Arm::Left, TUBE2, 0.0)?, grasp(env, Arm::Right, TUBE1, 0.0)?)),
        },
        Stage {
            duration_s: 0.5,
            attention: TUBE1,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, ArmTarget { gripper: 0.0, ..t.right })),
        },
        // Both up: the target to the pouring place, the source upright beside it, clear of its
        // rim by more than both tubes' half widths.
        Stage {
            duration_s: 1.2,
            attention: TUBE2,
            plan: |_, t| {
                let beside =
                    geometry::add(pour_point(), [0.0, -(0.06 + 2.0 * TUBE_OUTER_HALF_WIDTH_M), 0.03]);
                Ok((target_held(t), source_at(t, beside, 0.0)))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: TUBE2,
            plan: |_, t| {
                Ok((target_held(t), source_at(t, geometry::add(pour_point(), [0.0, -0.04, 0.03]), 45.0)))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: TUBE2,
            plan: |_, t| {
                Ok((target_held(t), source_at(t, geometry::add(pour_point(), [0.0, 0.0, 0.01]), 85.0)))
            },
        },
        // Tipped past level with the mouth at the pouring point: the ball rolls out.
        Stage {
            duration_s: 1.5,
            attention: TUBE2,
            plan: |_, t| Ok((target_held(t), source_at(t, pour_point(), POUR_TILT_DEG))),
        },
        Stage { duration_s: 1.5, attention: TUBE2, plan: |_, t| Ok((t.left, t.right)) },
    ]
}
