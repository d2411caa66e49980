//! The slot-insertion expert's plan: both grippers go top-down over the stick, 12 cm either side
//! of its centre, and turn a half turn there (gripper bases outward, as peg-insertion's: where
//! the grippers meet, top-down bases collide); they grasp it, lift it, carry it over the slot,
//! line it up with the channel where the slot really is, and lower it in until the pins meet
//! (reward 4). The eyes go to the stick until it is held, then to the slot.

use super::{SLOT_HEIGHT_M, STICK_CENTRE_Z_M, STICK_HALF_SIZE_M};
use crate::geometry::{self, Vec3};
use crate::robot::Arm;
use crate::task::plan::{top_down, ArmTarget, ExpertPlan, Stage};
use crate::task::SceneView;
use crate::SimError;

/// The stick.
const STICK: &str = "stick";
/// The slot's channel.
const SLOT: &str = "slot";

/// Height of a gripper's site above the stick's centre when grasping: the fingertip spheres at
/// its mid-height.
const GRASP_TCP_ABOVE_CENTRE_M: f64 = 0.013;
/// Where the grippers grasp, from the stick's centre along x: outside the slot's walls (±10 cm)
/// once the stick is in, 5 cm in from its ends.
const GRASP_X_M: f64 = STICK_HALF_SIZE_M[0] - 0.05;
/// Hover height above a grasp, where the half turn happens, before descending. At 8 cm the
/// turn at the recording rate dipped the left gripper 2.7 cm and its finger rolled the stick
/// onto its side (seed 0; 7 of seeds 0..19 failed so); at 12 cm none of 0..19 or
/// 500000..500059 did.
const HOVER_M: f64 = 0.12;
/// Height of the stick's centre while it is carried: its bottom 10 cm above the slot's walls.
const CARRY_CENTRE_Z_M: f64 = 0.16;
/// Height of the stick's centre just before it enters the channel: its bottom 1 cm above the
/// walls.
const ABOVE_WALLS_CENTRE_Z_M: f64 = SLOT_HEIGHT_M + 0.01 + STICK_CENTRE_Z_M;
/// Height of the stick's centre at the end: its bottom 3 mm above the table, in the channel.
const IN_SLOT_CENTRE_Z_M: f64 = STICK_CENTRE_Z_M + 0.003;
/// A quarter turn, radians.
const QUARTER: f64 = std::f64::consts::FRAC_PI_2;

/// The stick's centre (its body origin is on the table), world frame.
fn stick(env: &dyn SceneView) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose("stick")?;
    let up = geometry::mat_mul_vec(&geometry::quat_to_mat(quat), [0.0, 0.0, STICK_CENTRE_Z_M]);
    Ok(geometry::add(pos, up))
}

/// The slot's origin: on the table at the channel's centre.
fn slot(env: &dyn SceneView) -> Result<Vec3, SimError> {
    Ok(env.body_pose("slot")?.0)
}

/// The plan, for a scene right after reset.
pub fn plan() -> ExpertPlan {
    ExpertPlan {
        stages: stages(),
        attention_point: |env, attention| match attention {
            SLOT => slot(env),
            _ => stick(env),
        },
        // The stick sits wherever the fingers put it: both offsets are measured once both
        // grasps have closed.
        measure_holds: vec![(GRASP_CLOSED_STAGE, Arm::Left, stick), (GRASP_CLOSED_STAGE, Arm::Right, stick)],
        primary_body: "stick",
        retry_other_wrist: false,
    }
}

/// Index of the stage after which both grippers hold the stick.
const GRASP_CLOSED_STAGE: usize = 4;

/// Where the stick's centre must go so that it sits at height `z` over the channel, from
/// where it is: the commanded targets move by what the stick still misses (the arms' sag is
/// kept).
fn over_slot(
    env: &dyn SceneView,
    t: &crate::task::plan::Targets,
    z: f64,
) -> Result<(ArmTarget, ArmTarget), SimError> {
    let (s, c) = (slot(env)?, stick(env)?);
    Ok(t.both_moved(geometry::sub([s[0], s[1], z], c)))
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 1.0,
            attention: STICK,
            plan: |env, _| {
                let c = stick(env)?;
                Ok((hover(c, -GRASP_X_M, HOVER_M, Arm::Left), hover(c, GRASP_X_M, HOVER_M, Arm::Right)))
            },
        },
        // A half turn about the vertical in two quarters (a half turn has no shortest way).
        Stage {
            duration_s: 0.4,
            attention: STICK,
            plan: |_, t| Ok((turned(t.left, -QUARTER), turned(t.right, QUARTER))),
        },
        Stage {
            duration_s: 0.4,
            attention: STICK,
            plan: |_, t| Ok((turned(t.left, -QUARTER), turned(t.right, QUARTER))),
        },
        Stage {
            duration_s: 0.7,
            attention: STICK,
            plan: |env, t| {
                let c = stick(env)?;
                let left = ArmTarget { pos: hover(c, -GRASP_X_M, 0.0, Arm::Left).pos, ..t.left };
                let right = ArmTarget { pos: hover(c, GRASP_X_M, 0.0, Arm::Right).pos, ..t.right };
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 0.5,
            attention: STICK,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, ArmTarget { gripper: 0.0, ..t.right })),
        },
        Stage {
            duration_s: 1.0,
            attention: SLOT,
            plan: |env, t| {
                let c = stick(env)?;
                Ok(t.both_holding_at([c[0], c[1], CARRY_CENTRE_Z_M]))
            },
        },
        Stage {
            duration_s: 1.5,
            attention: SLOT,
            plan: |env, t| {
                let s = slot(env)?;
                Ok(t.both_holding_at([s[0], s[1], CARRY_CENTRE_Z_M]))
            },
        },
        // Lined up over the channel where the slot and the stick really are: the channel is
        // 8 mm wider than the stick.
        Stage { duration_s: 0.6, attention: SLOT, plan: |env, t| over_slot(env, t, CARRY_CENTRE_Z_M) },
        // Lowered to just above the walls and lined up again there: going down, the arms' sag
        // changes and moved the stick 6 mm across (measured, seed 500003: onto a wall).
        Stage { duration_s: 1.0, attention: SLOT, plan: |env, t| over_slot(env, t, ABOVE_WALLS_CENTRE_Z_M) },
        Stage { duration_s: 0.4, attention: SLOT, plan: |_, t| Ok((t.left, t.right)) },
        Stage { duration_s: 0.4, attention: SLOT, plan: |env, t| over_slot(env, t, ABOVE_WALLS_CENTRE_Z_M) },
        Stage { duration_s: 0.3, attention: SLOT, plan: |_, t| Ok((t.left, t.right)) },
        Stage { duration_s: 0.3, attention: SLOT, plan: |env, t| over_slot(env, t, ABOVE_WALLS_CENTRE_Z_M) },
        Stage { duration_s: 1.0, attention: SLOT, plan: |env, t| over_slot(env, t, IN_SLOT_CENTRE_Z_M) },
    ]
}

/// A gripper's target `above` over its grasp point on a stick centred at `c`, `x` along it.
fn hover(c: Vec3, x: f64, above_m: f64, arm: Arm) -> ArmTarget {
    ArmTarget {
        pos: [c[0] + x, c[1], c[2] + GRASP_TCP_ABOVE_CENTRE_M + above_m],
        quat: top_down(arm),
        gripper: 1.0,
    }
}

/// `t` turned about the vertical by `turn_rad` (in place).
fn turned(t: ArmTarget, turn_rad: f64) -> ArmTarget {
    ArmTarget { quat: geometry::quat_mul(geometry::yaw_quat(turn_rad), t.quat), ..t }
}
