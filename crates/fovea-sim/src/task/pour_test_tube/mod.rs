//! The pour-test-tube task of AV-ALOHA (docs/av-aloha.md §5.6, §6): the right gripper lifts the
//! test tube with the ball in it ("tube1"), the left the empty one ("tube2"), and the ball is
//! poured from the first into the second until it reaches the sensor "pin" that fills the
//! second's inside. Placement of the tubes, the ball, the distractors and the adverse object;
//! the paper's light randomisation; the three reward stages.
//!
//! Frames: world frame for placement. The tubes' and the ball's body origins lie on the table;
//! a tube's axis is its body z, its mouth 10 cm above its origin.

pub mod expert;

use super::placement::{layout_with_variant, rng_for, uniform, PlacementBox, STREAM_OBJECTS};
use super::plan::ExpertPlan;
use super::{Contacts, Layout, ObjectPose, Task, TaskDef, TaskVariant};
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

/// Bodies the variants switch on, in the task file's order.
pub const OPTIONAL_OBJECTS: [&str; 4] = ["distractor1", "distractor2", "distractor3", "adverse"];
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
    optional_bodies: &OPTIONAL_OBJECTS,
    sensor_pairs: &[("ball", "pin")],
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
        let tube1 = [uniform(&mut rng, TUBE1_X_RANGE_M), uniform(&mut rng, TUBE1_Y_RANGE_M), 0.0];
        let tube2 = [uniform(&mut rng, TUBE2_X_RANGE_M), uniform(&mut rng, TUBE2_Y_RANGE_M), 0.0];
        let identity = [1.0, 0.0, 0.0, 0.0];
        let objects = vec![
            ObjectPose { name: "ball".into(), pos: tube1, quat: identity },
            ObjectPose { name: "tube1".into(), pos: tube1, quat: identity },
            ObjectPose { name: "tube2".into(), pos: tube2, quat: identity },
        ];
        layout_with_variant(
            Task::POUR_TEST_TUBE,
            variant,
            seed,
            objects,
            &[tube1, tube2],
            &DISTRACTOR_BOX,
            &DISTRACTOR_BOX,
        )
    }
    /// The groups of a geom called `name` (a bit mask).
    fn geom_groups(&self, name: &str) -> u64 {
        let group = match name {
            "table" => TABLE,
            n if n.starts_with("tube1-") => TUBE1,
            n if n.starts_with("tube2-") => TUBE2,
            n if n.starts_with("right") => RIGHT_GRIPPER,
            n if n.starts_with("left") => LEFT_GRIPPER,
            _ => return 0,
        };
        1 << group
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, _latches: &mut u64) -> u8 {
        reward(&Touches::from_contacts(contacts))
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Geom groups of the reward (bits of [`geom_groups`]), by the original's name rules.
const TUBE1: u32 = 0;
const TUBE2: u32 = 1;
const TABLE: u32 = 2;
const RIGHT_GRIPPER: u32 = 3;
const LEFT_GRIPPER: u32 = 4;

/// What the reward reads from one state of the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Touches {
    /// The right gripper touches the source tube.
    pub right_tube1: bool,
    /// The left gripper touches the target tube.
    pub left_tube2: bool,
    /// The source tube touches the table.
    pub tube1_table: bool,
    /// The target tube touches the table.
    pub tube2_table: bool,
    /// The ball overlaps the pin.
    pub ball_pin: bool,
}

impl Touches {
    /// What the reward reads from the scene's contacts and the pin's overlap.
    pub fn from_contacts(c: &Contacts) -> Touches {
        Touches {
            right_tube1: c.touch(TUBE1, RIGHT_GRIPPER),
            left_tube2: c.touch(TUBE2, LEFT_GRIPPER),
            tube1_table: c.touch(TUBE1, TABLE),
            tube2_table: c.touch(TUBE2, TABLE),
            ball_pin: c.overlap(0),
        }
    }
}

/// The reward, 0..=3, as the original computes it (later true conditions overwrite earlier
/// ones): 1 the right gripper touches the source tube and the left the target; 2 … with both
/// off the table; 3 the ball touches the pin.
pub fn reward(t: &Touches) -> u8 {
    let mut reward = 0;
    if t.left_tube2 && t.right_tube1 {
        reward = 1;
    }
    if t.left_tube2 && t.right_tube1 && !t.tube1_table && !t.tube2_table {
        reward = 2;
    }
    if t.ball_pin {
        reward = 3;
    }
    reward
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let none = Touches::default();
        assert_eq!(reward(&none), 0);
        assert_eq!(reward(&Touches { right_tube1: true, ..none }), 0, "one gripper is not enough");
        let held = Touches { right_tube1: true, left_tube2: true, tube1_table: true, ..none };
        assert_eq!(reward(&held), 1);
        assert_eq!(reward(&Touches { tube1_table: false, ..held }), 2);
        assert_eq!(reward(&Touches { tube1_table: false, tube2_table: true, ..held }), 1);
        assert_eq!(
            reward(&Touches { ball_pin: true, tube2_table: true, ..none }),
            3,
            "the pin alone decides"
        );
        let mut c = Contacts::default();
        c.add(PourTestTube.geom_groups("right_left_finger"), PourTestTube.geom_groups("tube1-3"));
        c.add(PourTestTube.geom_groups("tube2-5"), PourTestTube.geom_groups("table"));
        c.add(PourTestTube.geom_groups("left_right_finger"), PourTestTube.geom_groups("tube1-2"));
        let t = Touches::from_contacts(&c);
        assert!(t.right_tube1 && t.tube2_table && !t.left_tube2 && !t.tube1_table, "{t:?}");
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
