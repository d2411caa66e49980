//! The peg-insertion expert's plan: both grippers go top-down over their objects and turn a
//! half turn there (gripper bases outward), then grasp at once — the left the socket at its
//! centre (its fingers on the side plates), the right the peg 2 cm toward its +x end — and
//! lift them to a meeting point above the table's centre, the peg's axis on the socket's bore
//! 2 cm short of its mouth; the peg is lined up with the bore where the socket really is, then
//! pushed along −x until it reaches the pin (reward 4). Targets that depend on where things
//! really are (the grasp offsets, the held socket) are measured when their stage starts.
//!
//! The eyes follow the peg until it is held, then the socket's mouth: where the insertion that
//! decides success happens.

use super::{PEG_HALF_SIZE_M, PIN_HALF_LENGTH_M, SOCKET_HALF_LENGTH_M};
use crate::geometry::{self, Vec3};
use crate::robot::Arm;
use crate::task::plan::{top_down, ArmTarget, ExpertPlan, Stage};
use crate::task::SceneView;
use crate::SimError;

/// The peg, where the right gripper takes it.
const PEG: &str = "peg";
/// The socket, where the left gripper takes it.
const SOCKET: &str = "socket";
/// The socket's mouth (its +x end), where the peg goes in.
const MOUTH: &str = "mouth";

/// Height of a gripper's site above the centre of what it grasps top-down: the fingertip
/// spheres then sit at its mid-height (thread-needle's needle has the peg's cross-section).
const GRASP_TCP_ABOVE_CENTRE_M: f64 = 0.013;
/// Where each gripper grasps along x, from the centre of its object. The left takes the socket
/// at its centre (its fingers hold the side plates from outside, clear of the bore); the right
/// takes the peg 2 cm toward its far end, so that 5 cm of it can enter with the fingers 2 cm
/// short of the mouth, and close to its centre of mass.
const SOCKET_GRASP_X_M: f64 = 0.0;
const PEG_GRASP_X_M: f64 = 0.02;
/// Hover height above a grasp before descending.
const HOVER_M: f64 = 0.08;
/// Where the socket's centre is held for the insertion, world frame.
const SOCKET_HELD_M: Vec3 = [-0.07, 0.0, 0.15];
/// Gap between the peg's end and the socket's mouth before the insertion.
const PRE_INSERT_GAP_M: f64 = 0.02;
/// How far the peg's end goes past the mouth: beyond the pin's near face (the bore's half
/// length minus the pin's), by 1 cm.
const INSERT_DEPTH_M: f64 = SOCKET_HALF_LENGTH_M - PIN_HALF_LENGTH_M + 0.01;

/// A body's origin (the peg's and the socket's are their centres), world frame.
fn centre(env: &dyn SceneView, body: &str) -> Result<Vec3, SimError> {
    Ok(env.body_pose(body)?.0)
}

fn peg(env: &dyn SceneView) -> Result<Vec3, SimError> {
    centre(env, "peg")
}

fn socket(env: &dyn SceneView) -> Result<Vec3, SimError> {
    centre(env, "hole")
}

/// The peg's centre where its −x end is `gap` short of the mouth of a socket centred at `s`.
fn peg_before_mouth(s: Vec3, gap_m: f64) -> Vec3 {
    [s[0] + SOCKET_HALF_LENGTH_M + gap_m + PEG_HALF_SIZE_M[0], s[1], s[2]]
}

/// The plan, for a scene right after reset.
pub fn plan() -> ExpertPlan {
    ExpertPlan {
        stages: stages(),
        attention_point,
        // Each object sits wherever the fingers put it: the offsets are measured once both
        // grasps have closed.
        measure_holds: vec![(GRASP_CLOSED_STAGE, Arm::Left, socket), (GRASP_CLOSED_STAGE, Arm::Right, peg)],
        primary_body: "peg",
        retry_other_wrist: false,
    }
}

/// Index of the stage after which both grippers hold their objects.
const GRASP_CLOSED_STAGE: usize = 4;
/// A quarter turn, radians.
const QUARTER: f64 = std::f64::consts::FRAC_PI_2;

/// The world point an attention label of this plan refers to in the current scene.
fn attention_point(env: &dyn SceneView, attention: &str) -> Result<Vec3, SimError> {
    let s = socket(env)?;
    Ok(match attention {
        SOCKET => s,
        MOUTH => [s[0] + SOCKET_HALF_LENGTH_M, s[1], s[2]],
        _ => peg(env)?,
    })
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 1.0,
            attention: PEG,
            plan: |env, _| {
                let (s, p) = (socket(env)?, peg(env)?);
                let left = hover(s, SOCKET_GRASP_X_M, HOVER_M, Arm::Left);
                let right = hover(p, PEG_GRASP_X_M, HOVER_M, Arm::Right);
                Ok((left, right))
            },
        },
        // Then turned a half turn about the vertical, in two quarters (a half turn has no
        // shortest way), so that the gripper bases and their wrist cameras face outward.
        // Top-down puts them toward the table's centre, where the grippers meet: there the
        // bases collided (measured) with the peg still 13 cm from the socket. Turning while
        // pitching down instead swings the grippers through the objects.
        Stage {
            duration_s: 0.4,
            attention: PEG,
            plan: |_, t| Ok((turned(t.left, -QUARTER), turned(t.right, QUARTER))),
        },
        Stage {
            duration_s: 0.4,
            attention: PEG,
            plan: |_, t| Ok((turned(t.left, -QUARTER), turned(t.right, QUARTER))),
        },
        Stage {
            duration_s: 0.7,
            attention: PEG,
            plan: |env, t| {
                let (s, p) = (socket(env)?, peg(env)?);
                let left = ArmTarget { pos: hover(s, SOCKET_GRASP_X_M, 0.0, Arm::Left).pos, ..t.left };
                let right = ArmTarget { pos: hover(p, PEG_GRASP_X_M, 0.0, Arm::Right).pos, ..t.right };
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 0.5,
            attention: PEG,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, ArmTarget { gripper: 0.0, ..t.right })),
        },
        Stage {
            duration_s: 1.2,
            attention: SOCKET,
            plan: |_, t| {
                let left = ArmTarget { pos: geometry::add(SOCKET_HELD_M, t.held_offsets[0]), ..t.left };
                let peg_at = peg_before_mouth(SOCKET_HELD_M, PRE_INSERT_GAP_M);
                let right = ArmTarget { pos: geometry::add(peg_at, t.held_offsets[1]), ..t.right };
                Ok((left, right))
            },
        },
        // Lined up where the socket and the peg really are: the bore is 1.6 cm wider than the
        // peg, and the arms sag under what they hold.
        Stage {
            duration_s: 0.6,
            attention: MOUTH,
            plan: |env, t| {
                Ok((t.left, ArmTarget { pos: lined_up(env, t.right.pos, PRE_INSERT_GAP_M)?, ..t.right }))
            },
        },
        Stage {
            duration_s: 1.2,
            attention: MOUTH,
            plan: |env, t| {
                Ok((t.left, ArmTarget { pos: lined_up(env, t.right.pos, -INSERT_DEPTH_M)?, ..t.right }))
            },
        },
    ]
}

/// A gripper's target `above` over its grasp point on an object centred at `o`.
fn hover(o: Vec3, grasp_x_m: f64, above_m: f64, arm: Arm) -> ArmTarget {
    ArmTarget {
        pos: [o[0] + grasp_x_m, o[1], o[2] + GRASP_TCP_ABOVE_CENTRE_M + above_m],
        quat: top_down(arm),
        gripper: 1.0,
    }
}

/// `t` turned about the vertical by `turn_rad` (in place).
fn turned(t: ArmTarget, turn_rad: f64) -> ArmTarget {
    ArmTarget { quat: geometry::quat_mul(geometry::yaw_quat(turn_rad), t.quat), ..t }
}

/// The right gripper's target that moves the peg's centre from where it is to its place
/// `gap` short of the mouth of the socket where it is (negative: inside), keeping the grasp.
fn lined_up(env: &dyn SceneView, right_target: Vec3, gap_m: f64) -> Result<Vec3, SimError> {
    let want = peg_before_mouth(socket(env)?, gap_m);
    // The commanded target moves by what the peg still misses: the arm's sag is kept.
    Ok(geometry::add(right_target, geometry::sub(want, peg(env)?)))
}
