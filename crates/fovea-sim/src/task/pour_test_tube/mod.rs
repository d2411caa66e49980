//! The pour-test-tube task of AV-ALOHA (docs/av-aloha.md §5.6, §6): the right gripper lifts the
//! test tube with the ball in it ("tube1"), the left the empty one ("tube2"), and the ball is
//! poured from the first into the second until it reaches the sensor "pin" that fills the
//! second's inside. Placement of the tubes, the ball, the distractors and the adverse object;
//! the paper's light randomisation; the three reward stages.
//!
//! Frames: world frame for placement. The tubes' and the ball's body origins lie on the table;
//! a tube's axis is its body z, its mouth 10 cm above its origin.

pub mod expert;

use super::placement::{
    self, draw_xy, layout_with_variant, rng_for, upright, PlacementBox, VariantBoxes, STREAM_OBJECTS,
};
use super::plan::ExpertPlan;
use super::reward::{staged_reward, Fact, Fact::*, GeomRule, GeomRule::*, LEFT_GRIPPER, RIGHT_GRIPPER};
use super::{Contacts, Layout, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The prompt stored as each episode's task (G's PROMPTS).
pub const PROMPT: &str = "pour ball into test tube";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 3;

/// Height of a tube's mouth above its body origin, metres.
pub const TUBE_MOUTH_Z_M: f64 = 0.10;
/// Half width of a tube's inside, metres (its walls 7 mm thick around it).
pub const TUBE_INNER_HALF_WIDTH_M: f64 = 0.0115;
/// Half width of a tube's outside, metres.
pub const TUBE_OUTER_HALF_WIDTH_M: f64 = 0.0185;

/// Placement range of the source tube (and the ball in it), world x and y, metres (z 0, yaw 0).
pub const TUBE1_X_RANGE_M: (f64, f64) = (0.05, 0.10);
/// See [`TUBE1_X_RANGE_M`].
pub const TUBE1_Y_RANGE_M: (f64, f64) = (-0.05, 0.05);
/// Placement range of the target tube, world x and y, metres (z 0, yaw 0).
pub const TUBE2_X_RANGE_M: (f64, f64) = (-0.10, -0.05);
/// See [`TUBE2_X_RANGE_M`].
pub const TUBE2_Y_RANGE_M: (f64, f64) = (-0.05, 0.05);

/// Where the distractors and the adverse object go: 8 cm from both tubes (and each other).
pub const DISTRACTOR_BOX: PlacementBox =
    PlacementBox { x_m: (-0.15, 0.15), y_m: (-0.1, 0.1), min_dist_m: 0.08 };

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "pour-test-tube",
    mjcf_file: "tasks/pour_test_tube.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // F's evaluation: 125 steps at 8.333 Hz.
    episode_duration_s: 15.0,
    state_bodies: &["ball", "tube1", "tube2"],
    optional_bodies: &placement::OPTIONAL_OBJECTS,
    sensor_pairs: &[("ball", "pin")],
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct PourTestTube;

impl TaskDef for PourTestTube {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`. The ball starts
    /// in the source tube: its body gets the tube's place (its geom sits 4 cm up, and it drops to
    /// the tube's floor as the episode starts).
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let tube1 = draw_xy(&mut rng, TUBE1_X_RANGE_M, TUBE1_Y_RANGE_M, 0.0);
        let tube2 = draw_xy(&mut rng, TUBE2_X_RANGE_M, TUBE2_Y_RANGE_M, 0.0);
        let objects = vec![upright("ball", tube1), upright("tube1", tube1), upright("tube2", tube2)];
        let boxes = VariantBoxes::shared(DISTRACTOR_BOX);
        layout_with_variant(Task::POUR_TEST_TUBE, variant, seed, objects, &[tube1, tube2], &boxes)
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8 {
        staged_reward(&STAGES, contacts, *latches)
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Geom groups of the reward (bits of [`Contacts`]), by the original's name rules; the ball
/// counts only through the pin.
const TUBE1: u32 = 0;
const TUBE2: u32 = 1;
const TABLE: u32 = 2;
/// See [`TUBE1`]: each tube's `tube1-*` / `tube2-*` walls.
const GEOM_RULES: [GeomRule; 3] =
    [Named("table", TABLE), Prefixed("tube1-", TUBE1), Prefixed("tube2-", TUBE2)];

/// The reward, 0..=3, as the original computes it: 1 the right gripper touches the source tube
/// and the left the target; 2 … with both off the table; 3 the ball touches the pin.
const STAGES: [&[Fact]; 3] = [
    &[Touch(TUBE2, LEFT_GRIPPER), Touch(TUBE1, RIGHT_GRIPPER)],
    &[Touch(TUBE2, LEFT_GRIPPER), Touch(TUBE1, RIGHT_GRIPPER), Apart(TUBE1, TABLE), Apart(TUBE2, TABLE)],
    &[Overlap(0)],
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;
    use crate::task::reward::{reward_of, GRIPPERS};

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let r = |touching: &[(&str, &str)], pin: &[usize]| reward_of(&PourTestTube, touching, pin, &mut 0);
        let (right_tube1, left_tube2) = (("tube1-3", GRIPPERS.0), ("tube2-1", GRIPPERS.1));
        let (tube1_table, tube2_table) = (("tube1-2", "table"), ("tube2-5", "table"));
        assert_eq!(r(&[], &[]), 0);
        assert_eq!(r(&[right_tube1], &[]), 0, "one gripper is not enough");
        assert_eq!(r(&[right_tube1, left_tube2, tube1_table], &[]), 1);
        assert_eq!(r(&[right_tube1, left_tube2], &[]), 2);
        assert_eq!(r(&[right_tube1, left_tube2, tube2_table], &[]), 1);
        assert_eq!(r(&[("tube1-2", GRIPPERS.1), ("tube2-1", GRIPPERS.0)], &[]), 0, "the hands swapped");
        assert_eq!(r(&[tube2_table], &[0]), 3, "the pin alone decides");
        assert_eq!(PourTestTube.geom_groups("ball"), 0, "the ball counts only through the pin");
    }

    #[test]
    fn layouts_respect_ranges_and_distances() {
        for seed in 0..300 {
            for variant in TaskVariant::ALL {
                let l = PourTestTube.sample_layout(variant, seed);
                let ball = l.object("ball").unwrap().pos;
                let tube1 = l.object("tube1").unwrap().pos;
                let tube2 = l.object("tube2").unwrap().pos;
                assert_eq!(ball, tube1, "the ball starts in the source tube");
                assert!((0.05..0.10).contains(&tube1[0]) && (-0.05..0.05).contains(&tube1[1]));
                assert!((-0.10..-0.05).contains(&tube2[0]) && (-0.05..0.05).contains(&tube2[1]));
                for o in &l.objects[3..] {
                    assert!((-0.15..0.15).contains(&o.pos[0]) && (-0.1..0.1).contains(&o.pos[1]));
                    assert!(dist(o.pos, tube1) > 0.08 && dist(o.pos, tube2) > 0.08, "{variant} {seed}");
                }
            }
        }
        assert_eq!(
            PourTestTube.sample_layout(TaskVariant::Adverse, 5),
            PourTestTube.sample_layout(TaskVariant::Adverse, 5)
        );
    }
}
