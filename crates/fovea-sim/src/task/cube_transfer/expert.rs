//! The cube-transfer expert's plan: the right gripper grasps the cube top-down, lifts it to a
//! hand-over point above the table's centre; the left gripper comes in level from −x, turned a
//! quarter about its pointing axis so that its fingers close on the cube's top and bottom faces
//! (the right fingers hold the side faces), and closes; the right lets go and rises, and the
//! left draws the cube away (reward 4). Targets that depend on where the cube really is are
//! measured when their stage starts.

use super::CUBE_CENTRE_Z_M;
use crate::expert::{top_down, ArmTarget, ExpertPlan, Stage};
use crate::geometry::{self, Vec3};
use crate::robot::Arm;
use crate::{Env, SimError};

/// The cube, where the eyes stay throughout.
const CUBE: &str = "cube";

/// Height of the right gripper's site above the cube's centre when grasping: the fingertip
/// spheres then sit at the cube's mid-height.
const GRASP_TCP_ABOVE_CENTRE_M: f64 = 0.013;
/// Hover height above the grasp before descending.
const HOVER_M: f64 = 0.08;
/// Where the cube's centre is handed over, world frame.
const HANDOVER_M: Vec3 = [0.0, 0.05, 0.18];
/// Where the left gripper's site waits while the right picks the cube up, world frame.
const LEFT_CLEAR_M: Vec3 = [-0.22, 0.05, 0.18];
/// Where the left gripper's site waits before the hand-over, from the cube's centre along −x.
const LEFT_WAIT_X_M: f64 = -0.10;
/// Where the left gripper's site grasps, from the cube's centre along −x: its fingertip
/// spheres 1.25 cm beyond it then reach 0.75 cm past the cube's near face.
const LEFT_GRASP_X_M: f64 = -0.02;

/// The plan, for a scene right after reset.
pub fn plan() -> ExpertPlan {
    ExpertPlan {
        stages: stages(),
        attention_point: |env, _| cube(env),
        measure_holds: vec![(GRASP_CLOSED_STAGE, Arm::Right, cube)],
        primary_body: "cube",
    }
}

/// Index of the stage after which the right gripper holds the cube.
const GRASP_CLOSED_STAGE: usize = 2;

/// The cube's centre, world frame (its body origin is 2 cm below).
fn cube(env: &Env) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose("cube")?;
    let up = geometry::mat_mul_vec(&geometry::quat_to_mat(quat), [0.0, 0.0, CUBE_CENTRE_Z_M]);
    Ok(geometry::add_scaled(pos, 1.0, up))
}

/// The left gripper level along +x, turned a quarter about x: its fingers close along world z.
fn left_sideways() -> [f64; 4] {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    [h, h, 0.0, 0.0]
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 0.8,
            attention: CUBE,
            plan: |env, _| {
                let c = cube(env)?;
                let right = ArmTarget {
                    pos: [c[0], c[1], c[2] + GRASP_TCP_ABOVE_CENTRE_M + HOVER_M],
                    quat: top_down(Arm::Right),
                    gripper: 1.0,
                };
                // The left gripper starts 7 cm left of the centre, where the right arm reaches
                // for a cube near the centre: it backs off, already turned for the hand-over.
                let left = ArmTarget { pos: LEFT_CLEAR_M, quat: left_sideways(), gripper: 1.0 };
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 0.6,
            attention: CUBE,
            plan: |env, t| {
                let c = cube(env)?;
                Ok((t.left, ArmTarget { pos: [c[0], c[1], c[2] + GRASP_TCP_ABOVE_CENTRE_M], ..t.right }))
            },
        },
        Stage {
            duration_s: 0.4,
            attention: CUBE,
            plan: |_, t| Ok((t.left, ArmTarget { gripper: 0.0, ..t.right })),
        },
        Stage {
            duration_s: 1.0,
            attention: CUBE,
            plan: |_, t| {
                let right =
                    ArmTarget { pos: geometry::add_scaled(HANDOVER_M, 1.0, t.held_offsets[1]), ..t.right };
                let left = ArmTarget {
                    pos: [HANDOVER_M[0] + LEFT_WAIT_X_M, HANDOVER_M[1], HANDOVER_M[2]],
                    quat: left_sideways(),
                    gripper: 1.0,
                };
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: CUBE,
            plan: |env, t| {
                let c = cube(env)?;
                Ok((ArmTarget { pos: [c[0] + LEFT_GRASP_X_M, c[1], c[2]], ..t.left }, t.right))
            },
        },
        Stage {
            duration_s: 0.4,
            attention: CUBE,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, t.right)),
        },
        Stage {
            duration_s: 0.3,
            attention: CUBE,
            plan: |_, t| Ok((t.left, ArmTarget { gripper: 1.0, ..t.right })),
        },
        Stage {
            duration_s: 0.8,
            attention: CUBE,
            plan: |_, t| {
                let right =
                    ArmTarget { pos: geometry::add_scaled(t.right.pos, 1.0, [0.0, 0.0, 0.08]), ..t.right };
                let left =
                    ArmTarget { pos: geometry::add_scaled(t.left.pos, 1.0, [-0.08, 0.0, 0.0]), ..t.left };
                Ok((left, right))
            },
        },
    ]
}
