//! A task's scripted expert as data: its stages, each a duration, what the operator looks at
//! and a function of the scene that gives both gripper arms' end targets. The machinery that
//! executes a plan (IK, feed-forward, gaze) is [`crate::expert`]; a plan reads the scene only
//! through [`SceneView`], so tasks never see the environment.

use super::SceneView;
use crate::geometry::{self, Mat3, Quat, Vec3};
use crate::robot::Arm;
use crate::SimError;

/// Where a gripper arm's tool site goes, and its gripper opening (0 closed, 1 open).
#[derive(Clone, Copy, Debug)]
pub struct ArmTarget {
    /// Tool-site position, world frame, metres.
    pub pos: Vec3,
    /// Tool-site orientation, world frame.
    pub quat: Quat,
    /// Gripper command, 0..=1.
    pub gripper: f64,
}

/// Computes a stage's end targets (left, right) from the simulation at stage start.
pub type PlanFn = fn(&dyn SceneView, &Targets) -> Result<(ArmTarget, ArmTarget), SimError>;

/// Where an attention label of a plan points in the current scene, world frame.
pub type AttentionFn = fn(&dyn SceneView, &str) -> Result<Vec3, SimError>;

/// A point of the scene a plan measures (e.g. the held object's centre), world frame.
pub type PointFn = fn(&dyn SceneView) -> Result<Vec3, SimError>;

/// One stage: a duration, where each gripper arm's tool site goes, and what to look at.
pub struct Stage {
    /// Duration, seconds (the motion follows a minimum-jerk profile over it).
    pub duration_s: f64,
    /// What the operator would look at: a label of the plan's [`ExpertPlan::attention_point`].
    pub attention: &'static str,
    /// The stage's end targets.
    pub plan: PlanFn,
}

/// The commanded targets at the end of the previous stage.
#[derive(Clone, Copy, Debug)]
pub struct Targets {
    /// Left gripper arm.
    pub left: ArmTarget,
    /// Right gripper arm.
    pub right: ArmTarget,
    /// Tool site minus the held point of the left and the right arm, measured when each grasp
    /// closed (world frame; zero before).
    pub held_offsets: [Vec3; 2],
}

impl Targets {
    /// Both arms' targets that put the point both hold (the one measured by
    /// [`ExpertPlan::measure_holds`]) at `point`, keeping the grasps, orientations and grippers.
    pub fn both_holding_at(&self, point: Vec3) -> (ArmTarget, ArmTarget) {
        (
            ArmTarget { pos: geometry::add(point, self.held_offsets[0]), ..self.left },
            ArmTarget { pos: geometry::add(point, self.held_offsets[1]), ..self.right },
        )
    }

    /// Both arms' targets moved by `by` (world frame): e.g. what a held object still misses of
    /// where it should be, which keeps the arms' sag.
    pub fn both_moved(&self, by: Vec3) -> (ArmTarget, ArmTarget) {
        (
            ArmTarget { pos: geometry::add(self.left.pos, by), ..self.left },
            ArmTarget { pos: geometry::add(self.right.pos, by), ..self.right },
        )
    }
}

/// A task's scripted expert: its stages and what its gaze looks at ([`super::TaskDef::expert_plan`]).
pub struct ExpertPlan {
    /// The stages, in order.
    pub stages: Vec<Stage>,
    /// Where each attention label points.
    pub attention_point: AttentionFn,
    /// After which stages to measure [`Targets::held_offsets`]: the stage index, the arm whose
    /// tool site holds, and the held point.
    pub measure_holds: Vec<(usize, Arm, PointFn)>,
    /// The task's main object: the synthetic gaze's glances go to the other objects.
    pub primary_body: &'static str,
    /// Whether a stalled IK solve is retried from the other wrist branch
    /// ([`crate::ik::IkSolver::solve_tcp_either_wrist`]). Thread-needle's plan does not: the retry changes
    /// its demonstrations (measured: the other branch wins in 208 solves over seeds 0..229,
    /// success 230/230 either way), and the CPU protocol's dataset must stay reproducible.
    pub retry_other_wrist: bool,
}

/// The gripper level, pointing along +x (left arm) or −x (right arm), fingers closing along
/// world y: the start orientation.
pub fn level(arm: Arm) -> Quat {
    match arm {
        Arm::Right => [0.0, 0.0, 0.0, 1.0],
        _ => [1.0, 0.0, 0.0, 0.0],
    }
}

/// The gripper pointing straight down, fingers closing along world y, its wrist camera toward
/// the table's centre.
pub fn top_down(arm: Arm) -> Quat {
    // Columns: gripper x straight down, gripper y along ∓world y, z completing the frame.
    let m: Mat3 = match arm {
        Arm::Right => [0.0, 0.0, -1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 0.0],
        _ => [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0],
    };
    geometry::mat_to_quat(&m)
}
