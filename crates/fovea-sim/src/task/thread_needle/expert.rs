//! The thread-needle expert's plan: the right gripper grasps the needle top-down near its right
//! end, lifts it to the height of the wall's hole and pushes it through along −x; the left
//! gripper waits level (fingers along +x) well clear of the wall, slides its open fingers along
//! the needle over the protruding end and closes; the right lets go and withdraws; the left
//! pulls the needle straight out of the hole along −x, then lifts it (reward 5). Targets that
//! depend on where things really are (the grasp offset, the needle after insertion) are measured
//! from the simulation when their stage starts, so small slips do not accumulate.
//!
//! Each stage names what the operator would look at; [`attention_point`] says where that is.

use super::{HOLE, NEEDLE_CENTRE_Z_M, NEEDLE_HALF_SIZE_M};
use crate::geometry::{self, Vec3};
use crate::robot::Arm;
use crate::task::plan::{level, top_down, ArmTarget, ExpertPlan, Stage};
use crate::task::SceneView;
use crate::SimError;

/// Where the right gripper will grasp the needle.
const NEEDLE_GRASP: &str = "needle-grasp";
/// The hole in the wall.
const SLOT: &str = "slot";
/// The needle's end protruding on the far side, where the left gripper will take it.
const NEEDLE_TIP: &str = "needle-tip";
/// The needle in the left gripper as it is pulled clear.
const NEEDLE_HELD: &str = "needle-held";

/// Height of the `<arm>_gripper` site above the needle's centre when grasping top-down: the
/// fingertip spheres then sit at the needle's mid-height and the finger tips ~5 mm above the
/// table.
const GRASP_TCP_ABOVE_CENTRE_M: f64 = 0.013;
/// Grasp point of each gripper along the needle, from its centre (right: +x end, left: −x).
const GRASP_FROM_CENTRE_M: f64 = 0.035;
/// Height of the hole's centre above the wall origin (assets/tasks/thread_needle.xml).
const SLOT_CENTRE_Z_M: f64 = (HOLE.z_range_m.0 + HOLE.z_range_m.1) / 2.0;
/// Needle centre x relative to the wall when the needle waits in front of the hole, and when
/// it is fully inserted (its left end then protrudes 5.5 cm beyond the far face).
const PRE_INSERT_X_M: f64 = 0.085;
const INSERTED_X_M: f64 = -0.015;
/// How far the left gripper pulls the needle along −x after the hand-over: its right end then
/// clears the wall's far face (and the hole's sensor) by 1.5 cm.
const PULL_OUT_X_M: f64 = 0.065;
/// Hover height above a grasp point before descending.
const HOVER_M: f64 = 0.08;
/// Height of the right gripper's site after lifting the needle.
const LIFT_Z_M: f64 = 0.10;
/// Where the left gripper's site waits during the insertion, in x from the wall: its
/// fingertips then stay ~10 cm short of the needle's protruding end. (Both grippers top-down
/// would put their wrist cameras into each other: the left takes the needle level, from −x.)
const LEFT_WAIT_X_M: f64 = -0.16;

/// The needle's centre (its body origin is its bottom centre), world frame.
fn needle(env: &dyn SceneView) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose("needle")?;
    let up = geometry::mat_mul_vec(&geometry::quat_to_mat(quat), [0.0, 0.0, NEEDLE_CENTRE_Z_M]);
    Ok(geometry::add(pos, up))
}

/// The wall's origin: on the table at its centre.
fn wall(env: &dyn SceneView) -> Result<Vec3, SimError> {
    Ok(env.body_pose("wall")?.0)
}

/// The plan, for a scene right after reset.
pub fn plan() -> ExpertPlan {
    ExpertPlan {
        stages: stages(),
        attention_point,
        // The needle sits wherever the right fingers put it: its offset is measured once they
        // have closed (after stage 2).
        measure_holds: vec![(GRASP_CLOSED_STAGE, Arm::Right, needle)],
        primary_body: "needle",
        retry_other_wrist: false,
    }
}

/// Index of the stage after which the right gripper holds the needle.
const GRASP_CLOSED_STAGE: usize = 2;

/// The world point an attention label of this plan refers to in the current scene.
fn attention_point(env: &dyn SceneView, attention: &str) -> Result<Vec3, SimError> {
    let n = needle(env)?;
    let b = wall(env)?;
    Ok(match attention {
        NEEDLE_GRASP => [n[0] + GRASP_FROM_CENTRE_M, n[1], n[2]],
        SLOT => [b[0], b[1], b[2] + SLOT_CENTRE_Z_M],
        NEEDLE_TIP => {
            let (_, q) = env.body_pose("needle")?;
            let axis = geometry::mat_mul_vec(&geometry::quat_to_mat(q), [1.0, 0.0, 0.0]);
            // The end farther toward −x world.
            let s = if axis[0] > 0.0 { -1.0 } else { 1.0 };
            geometry::add_scaled(n, s * (NEEDLE_HALF_SIZE_M[0] - 0.015), axis)
        }
        _ => n,
    })
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 1.2,
            attention: NEEDLE_GRASP,
            plan: |env, t| {
                let n = needle(env)?;
                let right = ArmTarget {
                    pos: [n[0] + GRASP_FROM_CENTRE_M, n[1], n[2] + GRASP_TCP_ABOVE_CENTRE_M + HOVER_M],
                    quat: top_down(Arm::Right),
                    gripper: 1.0,
                };
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: NEEDLE_GRASP,
            plan: |env, t| {
                let n = needle(env)?;
                let right = ArmTarget {
                    pos: [n[0] + GRASP_FROM_CENTRE_M, n[1], n[2] + GRASP_TCP_ABOVE_CENTRE_M],
                    ..t.right
                };
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 0.5,
            attention: NEEDLE_GRASP,
            plan: |_, t| Ok((t.left, ArmTarget { gripper: 0.0, ..t.right })),
        },
        Stage {
            duration_s: 1.0,
            attention: SLOT,
            plan: |_, t| {
                let mut right = t.right;
                right.pos[2] = LIFT_Z_M;
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 1.2,
            attention: SLOT,
            plan: |env, t| {
                let b = wall(env)?;
                let right = ArmTarget {
                    pos: geometry::add(
                        [b[0] + PRE_INSERT_X_M, b[1], b[2] + SLOT_CENTRE_Z_M],
                        t.held_offsets[1],
                    ),
                    ..t.right
                };
                // The left gripper waits level, fingers along +x, well clear of the wall.
                let left = ArmTarget {
                    pos: [b[0] + LEFT_WAIT_X_M, b[1], b[2] + SLOT_CENTRE_Z_M],
                    quat: level(Arm::Left),
                    gripper: 1.0,
                };
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 1.4,
            attention: SLOT,
            plan: |env, t| {
                let b = wall(env)?;
                let right = ArmTarget {
                    pos: geometry::add(
                        [b[0] + INSERTED_X_M, b[1], b[2] + SLOT_CENTRE_Z_M],
                        t.held_offsets[1],
                    ),
                    ..t.right
                };
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 1.0,
            attention: NEEDLE_TIP,
            plan: |env, t| {
                // Slide the open fingers along the needle's axis over its protruding end.
                let n = needle(env)?;
                let left = ArmTarget { pos: [n[0] - GRASP_FROM_CENTRE_M, n[1], n[2]], ..t.left };
                Ok((left, t.right))
            },
        },
        Stage {
            duration_s: 0.5,
            attention: NEEDLE_TIP,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, t.right)),
        },
        Stage {
            duration_s: 0.4,
            attention: NEEDLE_TIP,
            plan: |_, t| Ok((t.left, ArmTarget { gripper: 1.0, ..t.right })),
        },
        Stage {
            duration_s: 1.0,
            attention: NEEDLE_HELD,
            plan: |_, t| {
                let mut right = t.right;
                right.pos = geometry::add(right.pos, [0.06, 0.0, 0.08]);
                // Straight out of the hole first: lifting inside it would jam on the hole's edge.
                let mut left = t.left;
                left.pos = geometry::add(left.pos, [-PULL_OUT_X_M, 0.0, 0.0]);
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: NEEDLE_HELD,
            plan: |_, t| {
                let mut left = t.left;
                left.pos = geometry::add(left.pos, [-0.03, 0.0, 0.08]);
                Ok((left, t.right))
            },
        },
    ]
}
