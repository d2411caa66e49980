//! The slot-insertion task of AV-ALOHA (docs/av-aloha.md §5.4, §6): both grippers lift a
//! 34 cm stick and lower it into a slot, a 3.4 cm channel between two heavy walls, until the
//! stick's bottom-centre sensor meets the channel's. Placement of the stick, the slot, the
//! distractors and the adverse object; the paper's light randomisation; the four reward stages.
//!
//! Frames: world frame for placement. Both bodies' origins lie on the table: the stick's long
//! axis and the channel run along x.

pub mod expert;

use super::placement::{
    self, draw_xy, layout_with_variant_where, rng_for, upright, PlacementBox, VariantBoxes, STREAM_OBJECTS,
};
use super::plan::ExpertPlan;
use super::reward::{both_hands_to_target, GeomRule, GeomRule::*};
use super::{Contacts, Layout, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The prompt stored as each episode's task (G's PROMPTS).
pub const PROMPT: &str = "insert stick into slot";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 4;

/// Half extents of the stick (34 × 2.6 × 4 cm), metres; its geom sits 2 cm above its origin.
pub const STICK_HALF_SIZE_M: [f64; 3] = [0.17, 0.013, 0.02];
/// Height of the stick's centre above its body origin, metres.
pub const STICK_CENTRE_Z_M: f64 = 0.02;
/// Half length of the slot's walls along x, metres.
pub const SLOT_HALF_LENGTH_M: f64 = 0.1;
/// Height of the slot's walls, metres.
pub const SLOT_HEIGHT_M: f64 = 0.04;

/// Slot placement range, world x and y, metres (z 0, yaw 0).
pub const SLOT_X_RANGE_M: (f64, f64) = (-0.05, 0.05);
/// See [`SLOT_X_RANGE_M`].
pub const SLOT_Y_RANGE_M: (f64, f64) = (0.10, 0.15);
/// Stick placement range, world x and y, metres (z 0, yaw 0).
pub const STICK_X_RANGE_M: (f64, f64) = (-0.08, 0.08);
/// See [`STICK_X_RANGE_M`].
pub const STICK_Y_RANGE_M: (f64, f64) = (-0.10, 0.0);

/// Where the distractors and the adverse object go: 8 cm from the stick, the slot and each
/// other, and more than [`DISTRACTOR_MIN_DY_M`] from the stick in y.
pub const DISTRACTOR_BOX: PlacementBox =
    PlacementBox { x_m: (-0.2, 0.2), y_m: (-0.2, 0.05), min_dist_m: 0.08 };
/// See [`DISTRACTOR_BOX`]: clear of the 34 cm stick's length.
pub const DISTRACTOR_MIN_DY_M: f64 = 0.05;

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "slot-insertion",
    mjcf_file: "tasks/slot_insertion.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // F's evaluation: 100 steps at 8.333 Hz (75 in its multi-task configuration).
    episode_duration_s: 12.0,
    state_bodies: &["stick", "slot"],
    optional_bodies: &placement::OPTIONAL_OBJECTS,
    sensor_pairs: &[("pin-stick", "pin-slot")],
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct SlotInsertion;

impl TaskDef for SlotInsertion {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`. (H draws one
    /// unused sample between the slot and the stick; G, followed here, does not.)
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let slot = draw_xy(&mut rng, SLOT_X_RANGE_M, SLOT_Y_RANGE_M, 0.0);
        let stick = draw_xy(&mut rng, STICK_X_RANGE_M, STICK_Y_RANGE_M, 0.0);
        let objects = vec![upright("slot", slot), upright("stick", stick)];
        let clear_of_stick = move |p: [f64; 3]| (p[1] - stick[1]).abs() > DISTRACTOR_MIN_DY_M;
        let boxes = VariantBoxes::shared(DISTRACTOR_BOX);
        let (task, avoid) = (Task::SLOT_INSERTION, [stick, slot]);
        layout_with_variant_where(task, variant, seed, objects, &avoid, &boxes, &clear_of_stick)
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, _latches: &mut u64) -> u8 {
        both_hands_to_target(contacts, STICK, SLOT, TABLE)
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Geom groups of the reward (bits of [`Contacts`]), by the original's name rules.
const STICK: u32 = 0;
const SLOT: u32 = 1;
const TABLE: u32 = 2;
/// See [`STICK`]: the slot's two walls.
const GEOM_RULES: [GeomRule; 4] =
    [Named("stick", STICK), Named("table", TABLE), Named("slot-1", SLOT), Named("slot-2", SLOT)];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;
    use crate::task::reward::{reward_of, GRIPPERS};

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let r = |touching: &[(&str, &str)], pins: &[usize]| reward_of(&SlotInsertion, touching, pins, &mut 0);
        let (right, left) = (("stick", GRIPPERS.0), ("stick", GRIPPERS.1));
        let (table, slot) = (("stick", "table"), ("stick", "slot-2"));
        assert_eq!(r(&[], &[]), 0);
        assert_eq!(r(&[left], &[]), 0, "one gripper is not enough");
        assert_eq!(r(&[left, right, table], &[]), 1);
        assert_eq!(r(&[left, right], &[]), 2);
        assert_eq!(r(&[slot], &[]), 3);
        assert_eq!(r(&[("stick", "slot-1")], &[]), 3, "either wall of the slot");
        assert_eq!(r(&[slot, table, left, right], &[]), 1);
        assert_eq!(r(&[table], &[0]), 4, "in the slot, on the table");
    }

    #[test]
    fn layouts_respect_ranges_and_distances() {
        for seed in 0..300 {
            for variant in TaskVariant::ALL {
                let l = SlotInsertion.sample_layout(variant, seed);
                let slot = l.object("slot").unwrap().pos;
                let stick = l.object("stick").unwrap().pos;
                assert!((-0.05..0.05).contains(&slot[0]) && (0.10..0.15).contains(&slot[1]));
                assert!((-0.08..0.08).contains(&stick[0]) && (-0.10..0.0).contains(&stick[1]));
                for o in &l.objects[2..] {
                    assert!(dist(o.pos, stick) > 0.08 && dist(o.pos, slot) > 0.08, "{variant} {seed}");
                    assert!((o.pos[1] - stick[1]).abs() > 0.05, "{variant} {seed}: {:?}", o.pos);
                }
            }
        }
    }
}
