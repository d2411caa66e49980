//! The thread-needle task of AV-ALOHA (docs/av-aloha.md §5.2, §6): placement of the needle,
//! the wall, the distractors and the adverse object; the paper's light randomisation; the five
//! reward stages on named contacts and sensor ("pin") overlaps.
//!
//! Frames: world frame for placement. The *wall frame* has its origin on the table at the wall's
//! centre, x across the 2 cm slab (the direction the needle travels through the hole), z up.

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
pub const PROMPT: &str = "thread needle through wall";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 5;

/// Half extents of the needle box (10 × 2 × 2 cm), metres; its body origin is its bottom
/// centre (the geom sits 1 cm above it).
pub const NEEDLE_HALF_SIZE_M: [f64; 3] = [0.05, 0.01, 0.01];
/// Height of the needle's centre above its body origin, metres.
pub const NEEDLE_CENTRE_Z_M: f64 = 0.01;
/// Needle placement range on the table, world x and y, metres (z 0, yaw 0).
pub const NEEDLE_X_RANGE_M: (f64, f64) = (0.15, 0.20);
/// See [`NEEDLE_X_RANGE_M`].
pub const NEEDLE_Y_RANGE_M: (f64, f64) = (-0.025, 0.10);
/// Wall placement range, world x and y, metres (z 0, yaw 0).
pub const WALL_X_RANGE_M: (f64, f64) = (-0.025, 0.025);
/// See [`WALL_X_RANGE_M`].
pub const WALL_Y_RANGE_M: (f64, f64) = (-0.025, 0.10);

/// The hole through the wall, in the wall frame: y within ± half width, z in the range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hole {
    /// Half width across the hole (wall y), metres.
    pub half_width_m: f64,
    /// Lower and upper edge (wall z), metres.
    pub z_range_m: (f64, f64),
    /// Half thickness of the wall (wall x), metres.
    pub half_depth_m: f64,
}

/// The hole of `assets/tasks/thread_needle.xml`: 3 × 3 cm, z 0.035..0.065, through 2 cm.
pub const HOLE: Hole = Hole { half_width_m: 0.015, z_range_m: (0.035, 0.065), half_depth_m: 0.01 };

/// Where the distractors go: right of the wall, at least 10 cm from the needle and each other.
pub const DISTRACTOR_BOX: PlacementBox =
    PlacementBox { x_m: (0.15, 0.30), y_m: (-0.075, 0.15), min_dist_m: 0.10 };
/// Where the adverse object goes: at least 8 cm from the needle.
pub const ADVERSE_BOX: PlacementBox =
    PlacementBox { x_m: (0.15, 0.25), y_m: (-0.075, 0.15), min_dist_m: 0.08 };

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "thread-needle",
    mjcf_file: "tasks/thread_needle.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // The paper's evaluation: 11 s, 91 policy steps at 8.333 Hz.
    episode_duration_s: 11.0,
    state_bodies: &["needle", "wall"],
    optional_bodies: &placement::OPTIONAL_OBJECTS,
    sensor_pairs: &SENSOR_PAIRS,
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct ThreadNeedle;

impl TaskDef for ThreadNeedle {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`.
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let needle = draw_xy(&mut rng, NEEDLE_X_RANGE_M, NEEDLE_Y_RANGE_M, 0.0);
        let wall = draw_xy(&mut rng, WALL_X_RANGE_M, WALL_Y_RANGE_M, 0.0);
        let objects = vec![upright("wall", wall), upright("needle", needle)];
        let boxes = VariantBoxes { distractors: DISTRACTOR_BOX, adverse: ADVERSE_BOX };
        layout_with_variant(Task::THREAD_NEEDLE, variant, seed, objects, &[needle], &boxes)
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8 {
        if contacts.overlap(0) {
            *latches |= THREADED;
        }
        staged_reward(&STAGES, contacts, *latches)
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Latch bit: the needle has been threaded (stage 4, until reset): its centre slice met the
/// hole's sensor cube (sensor pair 0).
const THREADED: u64 = 1;

/// Geom groups of the reward (bits of [`Contacts`]), decided once per compiled scene from the
/// geom names by the original's rules.
const NEEDLE: u32 = 0;
const TABLE: u32 = 1;
const WALL: u32 = 2;
/// See [`NEEDLE`]: the wall's `wall-*` parts.
const GEOM_RULES: [GeomRule; 3] = [Named("needle", NEEDLE), Named("table", TABLE), Prefixed("wall-", WALL)];

/// The sensor geoms: the needle's centre slice and the cube in the wall's hole.
pub const PIN_NEEDLE: &str = "pin-needle";
/// See [`PIN_NEEDLE`].
pub const PIN_WALL: &str = "pin-wall";

/// The sensor pairs: the latch (centre slice in the hole's cube), and the needle box in it.
const SENSOR_PAIRS: [(&str, &str); 2] = [(PIN_NEEDLE, PIN_WALL), ("needle", PIN_WALL)];

/// The reward, 0..=5, as the original computes it: 1 the right gripper touches the needle;
/// 2 … and the needle is off the table; 3 the needle touches the wall, off the table;
/// 4 threaded; 5 threaded, the left gripper alone touches it, off the table and clear of the
/// hole's sensor (the needle box out of pair 1).
const STAGES: [&[Fact]; 5] = [
    &[Touch(NEEDLE, RIGHT_GRIPPER)],
    &[Touch(NEEDLE, RIGHT_GRIPPER), Apart(NEEDLE, TABLE)],
    &[Touch(NEEDLE, WALL), Apart(NEEDLE, TABLE)],
    &[Latched(THREADED)],
    &[
        Touch(NEEDLE, LEFT_GRIPPER),
        Apart(NEEDLE, RIGHT_GRIPPER),
        Apart(NEEDLE, TABLE),
        Clear(1),
        Latched(THREADED),
    ],
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::{dist, DISTRACTORS};
    use crate::task::reward::{reward_of, GRIPPERS};
    use crate::task::LightSetting;

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let r = |touching: &[(&str, &str)], overlapping: &[usize], threaded: bool| {
            reward_of(&ThreadNeedle, touching, overlapping, &mut if threaded { THREADED } else { 0 })
        };
        let (right, left) = (("needle", GRIPPERS.0), ("needle", GRIPPERS.1));
        let (table, wall) = (("needle", "table"), ("needle", "wall-2"));
        assert_eq!(r(&[], &[], false), 0);
        assert_eq!(r(&[right, table], &[], false), 1);
        assert_eq!(r(&[right], &[], false), 2);
        // Touching the wall off the table is stage 3 whoever holds the needle ...
        assert_eq!(r(&[wall], &[], false), 3);
        // ... and not while the needle touches the table.
        assert_eq!(r(&[wall, table, right], &[], false), 1);
        // The latch overwrites everything before it, even a needle lying on the table; the
        // centre slice in the hole's sensor sets it.
        assert_eq!(r(&[table], &[], true), 4);
        let mut latches = 0;
        assert_eq!(reward_of(&ThreadNeedle, &[table], &[0], &mut latches), 4);
        assert_eq!(latches, THREADED, "threading latches");
        assert_eq!(r(&[left], &[], true), 5);
        // Without the latch a left-hand hold is worth nothing.
        assert_eq!(r(&[left], &[], false), 0);
        // Both hands on it, or the needle still in the hole's sensor: not yet handed over.
        assert_eq!(r(&[left, right], &[], true), 4);
        assert_eq!(r(&[left], &[1], true), 4);
        // Touching the wall does not stop the hand-over (the original does not test it).
        assert_eq!(r(&[left, wall], &[], true), 5);
    }

    #[test]
    fn groups_follow_the_name_rules() {
        assert_eq!(ThreadNeedle.geom_groups("needle"), 1 << NEEDLE);
        assert_eq!(ThreadNeedle.geom_groups("right_left_g0"), 1 << RIGHT_GRIPPER);
        assert_eq!(ThreadNeedle.geom_groups("left_right_finger"), 1 << LEFT_GRIPPER);
        assert_eq!(ThreadNeedle.geom_groups("wall-4"), 1 << WALL);
        assert_eq!(ThreadNeedle.geom_groups("pin-wall"), 0);
        assert_eq!(ThreadNeedle.geom_groups(""), 0);
        let mut c = Contacts::default();
        c.add(ThreadNeedle.geom_groups("wall-2"), ThreadNeedle.geom_groups("right_right_finger"));
        let layout = ThreadNeedle.sample_layout(TaskVariant::InDistribution, 0);
        assert_eq!(ThreadNeedle.reward(&layout, &c, &mut 0), 0, "contacts without the needle do not count");
        c.add(ThreadNeedle.geom_groups("right_left_g1"), ThreadNeedle.geom_groups("needle"));
        c.add(ThreadNeedle.geom_groups("needle"), ThreadNeedle.geom_groups("table"));
        assert_eq!(ThreadNeedle.reward(&layout, &c, &mut 0), 1, "held by the right, on the table");
    }

    #[test]
    fn the_latch_is_set_by_the_pins_and_kept() {
        let layout = ThreadNeedle.sample_layout(TaskVariant::InDistribution, 0);
        let mut latches = 0;
        let mut c = Contacts::default();
        c.set_overlap(0, true);
        assert_eq!(ThreadNeedle.reward(&layout, &c, &mut latches), 4);
        assert_eq!(ThreadNeedle.reward(&layout, &Contacts::default(), &mut latches), 4, "latched");
        let mut handed = Contacts::default();
        handed.add(ThreadNeedle.geom_groups("needle"), ThreadNeedle.geom_groups("left_left_finger"));
        assert_eq!(ThreadNeedle.reward(&layout, &handed, &mut latches), 5);
        assert_eq!(ThreadNeedle.reward(&layout, &handed, &mut 0), 0, "no latch, no hand-over");
    }

    #[test]
    fn layouts_respect_ranges_and_distances_over_many_seeds() {
        let within = |v: f64, (lo, hi): (f64, f64)| (lo..hi).contains(&v);
        for seed in 0..500 {
            for variant in TaskVariant::ALL {
                let l = ThreadNeedle.sample_layout(variant, seed);
                let needle = l.object("needle").unwrap().pos;
                let wall = l.object("wall").unwrap().pos;
                assert!(within(needle[0], NEEDLE_X_RANGE_M) && within(needle[1], NEEDLE_Y_RANGE_M));
                assert!(within(wall[0], WALL_X_RANGE_M) && within(wall[1], WALL_Y_RANGE_M));
                assert_eq!((needle[2], wall[2]), (0.0, 0.0));
                let extra: Vec<_> = l
                    .objects
                    .iter()
                    .filter(|o| placement::OPTIONAL_OBJECTS.contains(&o.name.as_str()))
                    .collect();
                match variant {
                    TaskVariant::Distractors => {
                        assert_eq!(extra.len(), 3);
                        for (i, o) in extra.iter().enumerate() {
                            assert_eq!(o.name, DISTRACTORS[i]);
                            assert!(
                                within(o.pos[0], DISTRACTOR_BOX.x_m) && within(o.pos[1], DISTRACTOR_BOX.y_m)
                            );
                            assert!(dist(o.pos, needle) > DISTRACTOR_BOX.min_dist_m);
                            for other in &extra[i + 1..] {
                                assert!(dist(o.pos, other.pos) > DISTRACTOR_BOX.min_dist_m);
                            }
                        }
                    }
                    TaskVariant::Adverse => {
                        assert_eq!(extra.len(), 1);
                        let o = extra[0];
                        assert!(within(o.pos[0], ADVERSE_BOX.x_m) && within(o.pos[1], ADVERSE_BOX.y_m));
                        assert!(dist(o.pos, needle) > ADVERSE_BOX.min_dist_m);
                    }
                    _ => assert!(extra.is_empty()),
                }
                if variant == TaskVariant::Lighting {
                    let light = l.light;
                    assert!(!light.directional);
                    assert!(within(light.pos[0], (-0.3, 0.3)) && within(light.pos[1], (-0.3, 0.3)));
                    assert!(light.ambient.iter().all(|c| (0.0..1.0).contains(c)));
                    assert!(light.diffuse.iter().all(|c| (0.1..1.0).contains(c)));
                } else {
                    assert_eq!(l.light, LightSetting::DEFAULT);
                }
            }
        }
    }

    #[test]
    fn layouts_are_deterministic_and_seed_dependent() {
        for variant in TaskVariant::ALL {
            assert_eq!(ThreadNeedle.sample_layout(variant, 11), ThreadNeedle.sample_layout(variant, 11));
            assert_ne!(ThreadNeedle.sample_layout(variant, 11), ThreadNeedle.sample_layout(variant, 12));
        }
        // The needle and wall of a seed do not depend on the variant.
        let a = ThreadNeedle.sample_layout(TaskVariant::InDistribution, 5);
        let b = ThreadNeedle.sample_layout(TaskVariant::Distractors, 5);
        assert_eq!(a.objects[..2], b.objects[..2]);
    }
}
