//! The cube-transfer expert's plan: the right gripper grasps the cube top-down, lifts it to a
//! hand-over point above the table's centre; the left gripper comes in level from −x, turned a
//! quarter about its pointing axis so that its fingers close on the cube's top and bottom faces
//! (the right fingers hold the side faces), and closes; the right lets go and rises, and the
//! left draws the cube away (reward 4). Targets that depend on where the cube really is are
//! measured when their stage starts.
//!
//! The plan is generic over [`HandedCube`], which says which body is the cube: cube-transfer's
//! one cube, or color-cubes' cube named by the prompt. A cube that lies turned about z is
//! grasped with the gripper turned the same (modulo a quarter turn, the cube's symmetry) and
//! turned back while it is lifted, so the hand-over sees it square.

use super::CUBE_CENTRE_Z_M;
use crate::geometry::{self, Quat, Vec3};
use crate::robot::Arm;
use crate::task::plan::{top_down, ArmTarget, ExpertPlan, Stage};
use crate::task::SceneView;
use crate::SimError;

/// Which body a hand-over plan moves.
pub trait HandedCube: 'static {
    /// The cube's body in the episode under way (its origin 2 cm below its centre, as the
    /// original's cubes).
    fn body(env: &dyn SceneView) -> Result<&'static str, SimError>;
    /// How long the right arm takes to its hover point over the cube, seconds.
    const APPROACH_S: f64 = 0.8;
    /// Height of the hover point above the grasp, metres.
    const HOVER_M: f64 = 0.08;
}

/// The cube, where the eyes stay throughout.
const CUBE: &str = "cube";

/// cube-transfer's one cube.
pub struct OneCube;

impl HandedCube for OneCube {
    fn body(_env: &dyn SceneView) -> Result<&'static str, SimError> {
        Ok(CUBE)
    }
}

/// Height of the right gripper's site above the cube's centre when grasping: the fingertip
/// spheres then sit at the cube's mid-height.
const GRASP_TCP_ABOVE_CENTRE_M: f64 = 0.013;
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
pub fn plan<C: HandedCube>(env: &dyn SceneView) -> Result<ExpertPlan, SimError> {
    Ok(ExpertPlan {
        stages: stages::<C>(),
        attention_point: |env, _| cube::<C>(env),
        measure_holds: vec![(GRASP_CLOSED_STAGE, Arm::Right, cube::<C>)],
        primary_body: C::body(env)?,
        retry_other_wrist: true,
    })
}

/// Index of the stage after which the right gripper holds the cube.
const GRASP_CLOSED_STAGE: usize = 3;

/// The cube's centre, world frame (its body origin is 2 cm below).
fn cube<C: HandedCube>(env: &dyn SceneView) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose(C::body(env)?)?;
    let up = geometry::mat_mul_vec(&geometry::quat_to_mat(quat), [0.0, 0.0, CUBE_CENTRE_Z_M]);
    Ok(geometry::add_scaled(pos, 1.0, up))
}

/// The right gripper top-down, turned about world z to grasp the cube square.
fn grasp_top_down<C: HandedCube>(env: &dyn SceneView) -> Result<Quat, SimError> {
    let (_, quat) = env.body_pose(C::body(env)?)?;
    let m = geometry::quat_to_mat(quat);
    // The yaw of the cube's x axis (m is row-major: column 0 is (m[0], m[3], m[6])).
    let yaw = m[3].atan2(m[0]);
    Ok(geometry::quat_mul(geometry::yaw_quat(square_yaw(yaw)), top_down(Arm::Right)))
}

/// A cube's yaw brought into [−π/4, π/4): the turn that grasps it square, by its quarter-turn
/// symmetry.
pub fn square_yaw(yaw_rad: f64) -> f64 {
    let quarter = std::f64::consts::FRAC_PI_2;
    (yaw_rad + quarter / 2.0).rem_euclid(quarter) - quarter / 2.0
}

/// The left gripper level along +x, turned a quarter about x: its fingers close along world z.
fn left_sideways() -> [f64; 4] {
    let h = std::f64::consts::FRAC_1_SQRT_2;
    [h, h, 0.0, 0.0]
}

fn stages<C: HandedCube>() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: C::APPROACH_S,
            attention: CUBE,
            plan: |env, _| {
                let c = cube::<C>(env)?;
                let right = ArmTarget {
                    pos: [c[0], c[1], c[2] + GRASP_TCP_ABOVE_CENTRE_M + C::HOVER_M],
                    quat: top_down(Arm::Right),
                    gripper: 1.0,
                };
                // The left gripper starts 7 cm left of the centre, where the right arm reaches
                // for a cube near the centre: it backs off, already turned for the hand-over.
                let left = ArmTarget { pos: LEFT_CLEAR_M, quat: left_sideways(), gripper: 1.0 };
                Ok((left, right))
            },
        },
        // Then turned about the vertical to the cube's yaw, over the cube: turning while
        // pitching down from level sends the wrist through its singularity (measured: the
        // gripper swings and knocks the cube), turning top-down is the wrist's last joint alone.
        Stage {
            duration_s: 0.4,
            attention: CUBE,
            plan: |env, t| Ok((t.left, ArmTarget { quat: grasp_top_down::<C>(env)?, ..t.right })),
        },
        Stage {
            duration_s: 0.6,
            attention: CUBE,
            plan: |env, t| {
                let c = cube::<C>(env)?;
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
                // Turned back square while lifting: the hand-over sees the cube square.
                let right = ArmTarget {
                    pos: geometry::add_scaled(HANDOVER_M, 1.0, t.held_offsets[1]),
                    quat: top_down(Arm::Right),
                    ..t.right
                };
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
                let c = cube::<C>(env)?;
                // The left arm, waiting still, sags and lags its target by up to ~1 cm: what it
                // misses across its approach (y, z) is added to the grasp, so its fingers close
                // on the middle of the cube's faces.
                let (tool, _) = env.site_pose(Arm::Left.tool_site())?;
                let miss = geometry::sub(t.left.pos, tool);
                let pos = [c[0] + LEFT_GRASP_X_M, c[1] + miss[1], c[2] + miss[2]];
                Ok((ArmTarget { pos, ..t.left }, t.right))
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

#[cfg(test)]
mod tests {
    use super::square_yaw;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    #[test]
    fn a_cube_is_grasped_within_an_eighth_turn() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(square_yaw(0.0), 0.0));
        assert!(close(square_yaw(0.3), 0.3));
        // A quarter turn looks the same: 100° is grasped at 10°, 170° at −10°.
        assert!(close(square_yaw(100f64.to_radians()), 10f64.to_radians()));
        assert!(close(square_yaw(170f64.to_radians()), (-10f64).to_radians()));
        assert!(close(square_yaw(PI), 0.0));
        assert!(close(square_yaw(-FRAC_PI_2 - 0.2), -0.2));
        for k in 0..100 {
            let y = square_yaw(k as f64 * 0.37 - 10.0);
            assert!((-FRAC_PI_4..FRAC_PI_4).contains(&y), "{y}");
        }
    }
}
