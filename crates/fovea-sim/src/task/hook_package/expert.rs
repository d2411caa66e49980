//! The hook-package expert's plan: both grippers come in level from their sides and take the
//! package by its side edges; they lift it, bring its loop in front of the hook's tip on the
//! hook's axis, line the loop up with the axis where the hook and the loop really are, and
//! slide the package along the axis toward the wall until the hook is through the loop
//! (reward 4). The eyes go to the package until it is held, then to the hook.
//!
//! Frames: world. The hook's axis leaves the wall toward −y, rising.

use super::{HOOK_HALF_LENGTH_M, HOOK_TILT_RAD, LOOP_CENTRE_M, PACKAGE_BOX_Y_M, PACKAGE_HALF_WIDTH_M};
use crate::geometry::{self, Vec3};
use crate::robot::Arm;
use crate::task::plan::{level, ArmTarget, ExpertPlan, Stage, Targets};
use crate::task::SceneView;
use crate::SimError;

/// The package.
const PACKAGE: &str = "package";
/// The hook.
const HOOK: &str = "hook";

/// Height of the grasp above the package's origin: the box's mid-height.
const GRASP_Z_M: f64 = 0.05;
/// How far inside the package's side edges the fingertips reach, metres.
const GRASP_DEPTH_M: f64 = 0.02;
/// How far the tool site stays back from the fingertips along the gripper, metres.
const TCP_BACK_M: f64 = 0.013;
/// Where the grippers wait before sliding in, outward from the package's edges along x.
const APPROACH_X_M: f64 = 0.08;
/// Height above the package's origin at which the grippers first go out to their approach
/// points: clear of its loop (13 cm). Going there straight from the start pose, a gripper that
/// starts over the package (one placed at x < −0.09) swept through its corner and knocked it
/// over (seed 500140).
const CLEAR_Z_M: f64 = 0.17;
/// Where along the hook's axis (from its centre on the wall, outward) the loop waits before
/// sliding on: 6 cm beyond the tip.
const BEFORE_TIP_M: f64 = HOOK_HALF_LENGTH_M + 0.06;
/// Where along the hook's axis the loop ends: 4 cm out from the wall, well onto the hook's
/// sensor (7.5 cm long).
const ON_HOOK_M: f64 = 0.04;

/// The loop's centre, world frame.
fn loop_centre(env: &dyn SceneView) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose(PACKAGE)?;
    Ok(geometry::add(pos, geometry::mat_mul_vec(&geometry::quat_to_mat(quat), LOOP_CENTRE_M)))
}

/// The point of the hook's axis `along_m` out from its centre, world frame.
fn hook_axis(env: &dyn SceneView, along_m: f64) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose(HOOK)?;
    // The geoms' euler (HOOK_TILT_RAD, 0, 0) turns their z axis to (0, −sin, cos).
    let out = [0.0, -HOOK_TILT_RAD.sin(), HOOK_TILT_RAD.cos()];
    Ok(geometry::add_scaled(pos, along_m, geometry::mat_mul_vec(&geometry::quat_to_mat(quat), out)))
}

/// The plan, for a scene right after reset.
pub fn plan() -> ExpertPlan {
    ExpertPlan {
        stages: stages(),
        attention_point: |env, attention| match attention {
            HOOK => hook_axis(env, HOOK_HALF_LENGTH_M),
            _ => loop_centre(env),
        },
        measure_holds: vec![
            (GRASP_CLOSED_STAGE, Arm::Left, loop_centre),
            (GRASP_CLOSED_STAGE, Arm::Right, loop_centre),
        ],
        primary_body: PACKAGE,
        retry_other_wrist: false,
    }
}

/// Index of the stage after which both grippers hold the package.
const GRASP_CLOSED_STAGE: usize = 3;

/// Where an arm's tool site grasps the package's side edge (level, from its side), `out_m`
/// further out along x.
fn grasp(env: &dyn SceneView, arm: Arm, out_m: f64) -> Result<ArmTarget, SimError> {
    let side = if arm == Arm::Right { 1.0 } else { -1.0 };
    let (p, _) = env.body_pose(PACKAGE)?;
    let x = p[0] + side * (PACKAGE_HALF_WIDTH_M - GRASP_DEPTH_M + TCP_BACK_M + out_m);
    Ok(ArmTarget { pos: [x, p[1] + PACKAGE_BOX_Y_M, p[2] + GRASP_Z_M], quat: level(arm), gripper: 1.0 })
}

/// Both targets moved by what the loop still misses of the hook's axis point `along_m` out
/// (the arms' sag is kept).
fn onto_axis(env: &dyn SceneView, t: &Targets, along_m: f64) -> Result<(ArmTarget, ArmTarget), SimError> {
    Ok(t.both_moved(geometry::sub(hook_axis(env, along_m)?, loop_centre(env)?)))
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 0.8,
            attention: PACKAGE,
            plan: |env, _| {
                let above = |arm| {
                    grasp(env, arm, APPROACH_X_M).map(|g| ArmTarget {
                        pos: [g.pos[0], g.pos[1], g.pos[2] - GRASP_Z_M + CLEAR_Z_M],
                        ..g
                    })
                };
                Ok((above(Arm::Left)?, above(Arm::Right)?))
            },
        },
        Stage {
            duration_s: 0.6,
            attention: PACKAGE,
            plan: |env, _| Ok((grasp(env, Arm::Left, APPROACH_X_M)?, grasp(env, Arm::Right, APPROACH_X_M)?)),
        },
        Stage {
            duration_s: 0.8,
            attention: PACKAGE,
            plan: |env, _| Ok((grasp(env, Arm::Left, 0.0)?, grasp(env, Arm::Right, 0.0)?)),
        },
        Stage {
            duration_s: 0.5,
            attention: PACKAGE,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, ArmTarget { gripper: 0.0, ..t.right })),
        },
        // Up first, then before the hook's tip.
        Stage {
            duration_s: 1.0,
            attention: HOOK,
            plan: |env, t| {
                let (c, before) = (loop_centre(env)?, hook_axis(env, BEFORE_TIP_M)?);
                Ok(t.both_holding_at([c[0], c[1], before[2]]))
            },
        },
        Stage {
            duration_s: 1.2,
            attention: HOOK,
            plan: |env, t| Ok(t.both_holding_at(hook_axis(env, BEFORE_TIP_M)?)),
        },
        // Lined up on the axis where the hook and the loop really are (the loop's opening
        // leaves 4 mm around the hook), twice: the first move changes the arms' sag.
        Stage { duration_s: 0.6, attention: HOOK, plan: |env, t| onto_axis(env, t, BEFORE_TIP_M) },
        Stage { duration_s: 0.3, attention: HOOK, plan: |_, t| Ok((t.left, t.right)) },
        Stage { duration_s: 0.4, attention: HOOK, plan: |env, t| onto_axis(env, t, BEFORE_TIP_M) },
        Stage { duration_s: 0.3, attention: HOOK, plan: |_, t| Ok((t.left, t.right)) },
        // Slid on along the axis, lined up again halfway.
        Stage { duration_s: 1.0, attention: HOOK, plan: |env, t| onto_axis(env, t, HOOK_HALF_LENGTH_M) },
        Stage { duration_s: 1.0, attention: HOOK, plan: |env, t| onto_axis(env, t, ON_HOOK_M) },
        Stage { duration_s: 1.0, attention: HOOK, plan: |_, t| Ok((t.left, t.right)) },
    ]
}
