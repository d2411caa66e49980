//! The thread-needle task of AV-ALOHA (docs/av-aloha.md §5.2, §6): placement of the needle,
//! the wall, the distractors and the adverse object; the paper's light randomisation; the five
//! reward stages on named contacts and sensor ("pin") overlaps.
//!
//! Frames: world frame for placement. The *wall frame* has its origin on the table at the wall's
//! centre, x across the 2 cm slab (the direction the needle travels through the hole), z up.

pub mod expert;

use super::placement::{layout_with_variant, rng_for, uniform, PlacementBox, STREAM_OBJECTS};
use super::plan::ExpertPlan;
use super::{Contacts, Layout, ObjectPose, Task, TaskDef, TaskVariant};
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

/// Bodies the variants switch on, in the task file's order.
pub const OPTIONAL_OBJECTS: [&str; 4] = ["distractor1", "distractor2", "distractor3", "adverse"];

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
    optional_bodies: &OPTIONAL_OBJECTS,
    sensor_pairs: &SENSOR_PAIRS,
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
        let needle = [uniform(&mut rng, NEEDLE_X_RANGE_M), uniform(&mut rng, NEEDLE_Y_RANGE_M), 0.0];
        let wall = [uniform(&mut rng, WALL_X_RANGE_M), uniform(&mut rng, WALL_Y_RANGE_M), 0.0];
        let identity = [1.0, 0.0, 0.0, 0.0];
        let objects = vec![
            ObjectPose { name: "wall".into(), pos: wall, quat: identity },
            ObjectPose { name: "needle".into(), pos: needle, quat: identity },
        ];
        layout_with_variant(
            Task::THREAD_NEEDLE,
            variant,
            seed,
            objects,
            &[needle],
            &DISTRACTOR_BOX,
            &ADVERSE_BOX,
        )
    }
    /// The groups of a geom called `name` (a bit mask).
    fn geom_groups(&self, name: &str) -> u64 {
        let group = match name {
            "needle" => NEEDLE,
            "table" => TABLE,
            n if n.starts_with("wall-") => WALL,
            n if n.starts_with("right") => RIGHT_GRIPPER,
            n if n.starts_with("left") => LEFT_GRIPPER,
            _ => return 0,
        };
        1 << group
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8 {
        let t = Touches::from_contacts(contacts);
        if t.pins {
            *latches |= THREADED;
        }
        reward(&t, *latches & THREADED != 0)
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Latch bit: the needle has been threaded (stage 4, until reset).
const THREADED: u64 = 1;

/// Geom groups of the reward (bits of [`geom_groups`]), decided once per compiled scene from
/// the geom names by the original's rules: any geom whose name starts with "right"/"left" is
/// that gripper's (its finger meshes and fingertip spheres; other robot geoms are unnamed).
const NEEDLE: u32 = 0;
const TABLE: u32 = 1;
const WALL: u32 = 2;
const RIGHT_GRIPPER: u32 = 3;
const LEFT_GRIPPER: u32 = 4;

/// The sensor geoms: the needle's centre slice and the cube in the wall's hole.
pub const PIN_NEEDLE: &str = "pin-needle";
/// See [`PIN_NEEDLE`].
pub const PIN_WALL: &str = "pin-wall";

/// The sensor pairs: the latch (centre slice in the hole's cube), and the needle box in it.
const SENSOR_PAIRS: [(&str, &str); 2] = [(PIN_NEEDLE, PIN_WALL), ("needle", PIN_WALL)];

/// What the reward reads from one state of the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Touches {
    /// The needle touches a right-gripper geom.
    pub right: bool,
    /// The needle touches a left-gripper geom.
    pub left: bool,
    /// The needle touches the table.
    pub table: bool,
    /// The needle touches a part of the wall.
    pub wall: bool,
    /// The needle box overlaps the hole's sensor cube.
    pub needle_in_pin: bool,
    /// The needle's centre slice overlaps the hole's sensor cube (sets the latch).
    pub pins: bool,
}

impl Touches {
    /// What the reward reads from the scene's contacts (groups of [`geom_groups`], sensor
    /// pairs in [`SENSOR_PAIRS`] order).
    pub fn from_contacts(c: &Contacts) -> Touches {
        Touches {
            right: c.touch(NEEDLE, RIGHT_GRIPPER),
            left: c.touch(NEEDLE, LEFT_GRIPPER),
            table: c.touch(NEEDLE, TABLE),
            wall: c.touch(NEEDLE, WALL),
            pins: c.overlap(0),
            needle_in_pin: c.overlap(1),
        }
    }
}

/// The reward, 0..=5, as the original computes it: a sequence of checks where a later true
/// condition overwrites an earlier one. `threaded` is the latch, already updated with
/// `t.pins` by the caller.
/// 1 the right gripper touches the needle; 2 … and the needle is off the table; 3 the needle
/// touches the wall, off the table; 4 threaded; 5 threaded, the left gripper alone touches it,
/// off the table and clear of the hole's sensor.
pub fn reward(t: &Touches, threaded: bool) -> u8 {
    let mut reward = 0;
    if t.right {
        reward = 1;
    }
    if t.right && !t.table {
        reward = 2;
    }
    if t.wall && !t.table {
        reward = 3;
    }
    if threaded {
        reward = 4;
    }
    if t.left && !t.right && !t.table && !t.needle_in_pin && threaded {
        reward = 5;
    }
    reward
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::{dist, DISTRACTORS};
    use crate::task::LightSetting;

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let none = Touches::default();
        assert_eq!(reward(&none, false), 0);
        let touch = Touches { right: true, table: true, ..none };
        assert_eq!(reward(&touch, false), 1);
        let lifted = Touches { right: true, ..none };
        assert_eq!(reward(&lifted, false), 2);
        // Touching the wall off the table is stage 3 whoever holds the needle ...
        assert_eq!(reward(&Touches { wall: true, ..none }, false), 3);
        // ... and not while the needle touches the table.
        assert_eq!(reward(&Touches { wall: true, table: true, right: true, ..none }, false), 1);
        // The latch overwrites everything before it, even a needle lying on the table.
        assert_eq!(reward(&Touches { table: true, ..none }, true), 4);
        let handed = Touches { left: true, ..none };
        assert_eq!(reward(&handed, true), 5);
        // Without the latch a left-hand hold is worth nothing.
        assert_eq!(reward(&handed, false), 0);
        // Both hands on it, or the needle still in the hole's sensor: not yet handed over.
        assert_eq!(reward(&Touches { right: true, ..handed }, true), 4);
        assert_eq!(reward(&Touches { needle_in_pin: true, ..handed }, true), 4);
        // Touching the wall does not stop the hand-over (the original does not test it).
        assert_eq!(reward(&Touches { wall: true, ..handed }, true), 5);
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
        assert_eq!(
            Touches::from_contacts(&c),
            Touches::default(),
            "contacts without the needle do not count"
        );
        c.add(ThreadNeedle.geom_groups("right_left_g1"), ThreadNeedle.geom_groups("needle"));
        c.add(ThreadNeedle.geom_groups("needle"), ThreadNeedle.geom_groups("table"));
        c.set_overlap(1, true);
        let t = Touches::from_contacts(&c);
        assert!(t.right && t.table && !t.left && !t.wall && t.needle_in_pin && !t.pins, "{t:?}");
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
                let extra: Vec<_> =
                    l.objects.iter().filter(|o| OPTIONAL_OBJECTS.contains(&o.name.as_str())).collect();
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
