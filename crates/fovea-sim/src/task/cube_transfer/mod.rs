//! The cube-transfer task of AV-ALOHA (docs/av-aloha.md §5.7, §6): the right gripper picks
//! a red 3 cm cube up and hands it to the left gripper in the air. Placement of the cube, the
//! distractors and the adverse object; the paper's light randomisation; the four reward stages
//! on named contacts with the original's grasp latch.

pub mod expert;

use super::placement::{
    self, draw_xy, layout_with_variant, rng_for, upright, PlacementBox, VariantBoxes, STREAM_OBJECTS,
};
use super::plan::ExpertPlan;
use super::reward::{stage_reached, GeomRule, GeomRule::*, LEFT_GRIPPER, RIGHT_GRIPPER};
use super::{Contacts, Layout, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The prompt stored as each episode's task (G's PROMPTS; "pick cube" before 2025-05-29).
pub const PROMPT: &str = "pick red cube";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 4;

/// Half edge of the cube, metres.
pub const CUBE_HALF_M: f64 = 0.015;
/// Height of the cube's centre above its body origin, metres (the original's geom offset).
pub const CUBE_CENTRE_Z_M: f64 = 0.02;
/// Cube placement range, world x and y, metres (z 0, yaw 0).
pub const CUBE_X_RANGE_M: (f64, f64) = (-0.05, 0.05);
/// See [`CUBE_X_RANGE_M`].
pub const CUBE_Y_RANGE_M: (f64, f64) = (0.05, 0.15);

/// Where distractors and the adverse object go: the cube's box scaled ×2, 8 cm from the cube
/// and from each other.
pub const DISTRACTOR_BOX: PlacementBox = PlacementBox { x_m: (-0.1, 0.1), y_m: (0.0, 0.2), min_dist_m: 0.08 };

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "cube-transfer",
    mjcf_file: "tasks/cube_transfer.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // The follow-up's evaluation: 50 steps at 8.333 Hz.
    episode_duration_s: 6.0,
    state_bodies: &["cube"],
    optional_bodies: &placement::OPTIONAL_OBJECTS,
    sensor_pairs: &[],
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct CubeTransfer;

impl TaskDef for CubeTransfer {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`.
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let cube = draw_xy(&mut rng, CUBE_X_RANGE_M, CUBE_Y_RANGE_M, 0.0);
        // The original places the adverse object in the distractors' box.
        let boxes = VariantBoxes::shared(DISTRACTOR_BOX);
        layout_with_variant(Task::CUBE_TRANSFER, variant, seed, vec![upright("cube", cube)], &[cube], &boxes)
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8 {
        reward_from_contacts(contacts, CUBE, TABLE, latches)
    }
    fn expert_plan(&self, scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        expert::plan::<expert::OneCube>(scene)
    }
}

/// Latch bit: the right gripper has held the cube up alone (`_grasp_right`, until reset).
const GRASPED_RIGHT: u64 = 1;

/// The hand-over reward of one state from the contacts of the groups `cube` and `table`
/// (cube-transfer's, and color-cubes' on the named cube) with the grippers', the grasp latch
/// kept in `latches`.
pub fn reward_from_contacts(contacts: &Contacts, cube: u32, table: u32, latches: &mut u64) -> u8 {
    let t = Touches {
        right: contacts.touch(cube, RIGHT_GRIPPER),
        left: contacts.touch(cube, LEFT_GRIPPER),
        table: contacts.touch(cube, table),
    };
    let mut grasped = *latches & GRASPED_RIGHT != 0;
    let r = reward(&t, &mut grasped);
    if grasped {
        *latches |= GRASPED_RIGHT;
    }
    r
}

/// Geom groups of the reward (bits of [`Contacts`]), by the original's name rules.
const CUBE: u32 = 0;
const TABLE: u32 = 1;
/// See [`CUBE`].
const GEOM_RULES: [GeomRule; 2] = [Named("cube", CUBE), Named("table", TABLE)];

/// What the reward reads from one state of the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Touches {
    /// The cube touches a right-gripper geom.
    pub right: bool,
    /// The cube touches a left-gripper geom.
    pub left: bool,
    /// The cube touches the table.
    pub table: bool,
}

/// The reward, 0..=4, as the original computes it (later true conditions overwrite earlier
/// ones): 1 the right gripper touches the cube; 2 the right alone holds it off the table (sets
/// the latch `grasped`); 3 both hold it off the table, after the latch; 4 the left alone holds
/// it off the table, after the latch.
pub fn reward(t: &Touches, grasped: &mut bool) -> u8 {
    let right_alone = t.right && !t.table && !t.left;
    // The latch is set by the check of stage 2, before stages 3 and 4 read it.
    *grasped |= right_alone;
    let both = t.right && t.left && !t.table && *grasped;
    stage_reached(&[t.right, right_alone, both, t.left && !t.table && !t.right && *grasped])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let mut g = false;
        let none = Touches::default();
        assert_eq!(reward(&none, &mut g), 0);
        assert_eq!(reward(&Touches { right: true, table: true, ..none }, &mut g), 1);
        assert!(!g, "a touch on the table does not latch");
        // The left alone before the right ever held it: nothing.
        assert_eq!(reward(&Touches { left: true, ..none }, &mut g), 0);
        assert_eq!(reward(&Touches { right: true, ..none }, &mut g), 2);
        assert!(g, "the right's lift latches");
        assert_eq!(reward(&Touches { right: true, left: true, ..none }, &mut g), 3);
        assert_eq!(reward(&Touches { left: true, ..none }, &mut g), 4);
        assert_eq!(reward(&Touches { left: true, table: true, ..none }, &mut g), 0, "dropped");
    }

    #[test]
    fn layouts_respect_ranges_and_distances() {
        for seed in 0..300 {
            for variant in TaskVariant::ALL {
                let l = CubeTransfer.sample_layout(variant, seed);
                let cube = l.object("cube").unwrap().pos;
                assert!((CUBE_X_RANGE_M.0..CUBE_X_RANGE_M.1).contains(&cube[0]));
                assert!((CUBE_Y_RANGE_M.0..CUBE_Y_RANGE_M.1).contains(&cube[1]));
                let extra = l.objects.len() - 1;
                assert_eq!(
                    extra,
                    match variant {
                        TaskVariant::Distractors => 3,
                        TaskVariant::Adverse => 1,
                        _ => 0,
                    }
                );
                assert!(l.objects[1..].iter().all(|o| dist(o.pos, cube) > 0.08));
            }
        }
        assert_eq!(
            CubeTransfer.sample_layout(TaskVariant::Distractors, 4),
            CubeTransfer.sample_layout(TaskVariant::Distractors, 4)
        );
    }
}
