//! The hook-package task of AV-ALOHA (docs/av-aloha.md §5.5, §6): both grippers lift a package
//! and hang it by the loop on its top onto a hook that sticks out of a wall, until the loop's
//! sensor meets the hook's. Placement of the hook, the package, the distractors and the adverse
//! object; the paper's light randomisation; the four reward stages.
//!
//! Frames: world frame for placement. The wall's face is the plane y = 0.30; the hook's origin
//! is its centre, on that face; the package's origin lies on the table under its loop.

pub mod expert;

use super::placement::{
    self, draw_xy, layout_with_variant, rng_for, uniform, upright, PlacementBox, VariantBoxes, STREAM_OBJECTS,
};
use super::plan::ExpertPlan;
use super::reward::{both_hands_to_target, GeomRule, GeomRule::*};
use super::{Contacts, Layout, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The prompt stored as each episode's task (G's PROMPTS).
pub const PROMPT: &str = "hook package";
/// Reward stage of success.
pub const MAX_REWARD: u8 = 4;

/// The hook's tilt about world x, radians (its geoms' euler): its axis leaves the wall toward
/// −y, rising 15.5°.
pub const HOOK_TILT_RAD: f64 = 1.3;
/// Half length of the hook, metres: half of it sticks out of the wall.
pub const HOOK_HALF_LENGTH_M: f64 = 0.1;
/// The loop's centre (the opening the hook goes through) in the package's body frame, metres.
pub const LOOP_CENTRE_M: [f64; 3] = [0.0, 0.0, 0.11];
/// Half width of the package along x, metres.
pub const PACKAGE_HALF_WIDTH_M: f64 = 0.05;
/// The package box's centre in y from the package's origin (it sits 1 cm before the loop),
/// metres.
pub const PACKAGE_BOX_Y_M: f64 = -0.01;

/// Hook placement range, world x and z, metres (y [`HOOK_Y_M`], no rotation).
pub const HOOK_X_RANGE_M: (f64, f64) = (-0.1, 0.1);
/// See [`HOOK_X_RANGE_M`].
pub const HOOK_Z_RANGE_M: (f64, f64) = (0.2, 0.3);
/// The hook's y: on the wall's face.
pub const HOOK_Y_M: f64 = 0.3;
/// Package placement range, world x and y, metres (z 0, yaw 0).
pub const PACKAGE_X_RANGE_M: (f64, f64) = (-0.1, 0.1);
/// See [`PACKAGE_X_RANGE_M`].
pub const PACKAGE_Y_RANGE_M: (f64, f64) = (0.0, 0.15);

/// Where the distractors and the adverse object go: 8 cm from the package (and each other).
pub const DISTRACTOR_BOX: PlacementBox =
    PlacementBox { x_m: (-0.15, 0.15), y_m: (-0.05, 0.2), min_dist_m: 0.08 };

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "hook-package",
    mjcf_file: "tasks/hook_package.xml",
    prompts: &[PROMPT],
    variants: &TaskVariant::ALL,
    max_reward: MAX_REWARD,
    // F's evaluation: 100 steps at 8.333 Hz.
    episode_duration_s: 12.0,
    state_bodies: &["package", "hook"],
    optional_bodies: &placement::OPTIONAL_OBJECTS,
    sensor_pairs: &[("pin-package", "pin-hook")],
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct HookPackage;

impl TaskDef for HookPackage {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`. The hook is
    /// drawn first, then the package; the distractors keep clear of the package only (the hook
    /// is high on the wall), as the original's.
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let hook = [uniform(&mut rng, HOOK_X_RANGE_M), HOOK_Y_M, uniform(&mut rng, HOOK_Z_RANGE_M)];
        let package = draw_xy(&mut rng, PACKAGE_X_RANGE_M, PACKAGE_Y_RANGE_M, 0.0);
        let objects = vec![upright("hook", hook), upright("package", package)];
        let boxes = VariantBoxes::shared(DISTRACTOR_BOX);
        layout_with_variant(Task::HOOK_PACKAGE, variant, seed, objects, &[package], &boxes)
    }
    fn reward(&self, _layout: &Layout, contacts: &Contacts, _latches: &mut u64) -> u8 {
        both_hands_to_target(contacts, PACKAGE, HOOK, TABLE)
    }
    fn expert_plan(&self, _scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        Ok(expert::plan())
    }
}

/// Geom groups of the reward (bits of [`Contacts`]), by the original's name rules.
const PACKAGE: u32 = 0;
const HOOK: u32 = 1;
const TABLE: u32 = 2;
/// See [`PACKAGE`]: the hook's one geom, the package's `package-*` boxes.
const GEOM_RULES: [GeomRule; 3] = [Named("hook", HOOK), Named("table", TABLE), Prefixed("package-", PACKAGE)];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;
    use crate::task::reward::{reward_of, GRIPPERS};

    #[test]
    fn reward_on_hand_made_touch_sets() {
        let r = |touching: &[(&str, &str)], pins: &[usize]| reward_of(&HookPackage, touching, pins, &mut 0);
        let (right, left) = (("package-1", GRIPPERS.0), ("package-2", GRIPPERS.1));
        let (table, hook) = (("package-3", "table"), ("package-4", "hook"));
        assert_eq!(r(&[], &[]), 0);
        assert_eq!(r(&[left], &[]), 0, "one gripper is not enough");
        assert_eq!(r(&[left, right, table], &[]), 1);
        assert_eq!(r(&[left, right], &[]), 2);
        assert_eq!(r(&[hook], &[]), 3);
        assert_eq!(r(&[hook, table, left, right], &[]), 1);
        assert_eq!(r(&[table], &[0]), 4, "the pins alone decide");
        assert_eq!(r(&[("hook", GRIPPERS.0), ("hook", GRIPPERS.1)], &[]), 0, "the package is held");
        assert_eq!(HookPackage.geom_groups("wall"), 0, "the wall takes no part in the reward");
    }

    #[test]
    fn layouts_respect_ranges_and_distances() {
        for seed in 0..300 {
            for variant in TaskVariant::ALL {
                let l = HookPackage.sample_layout(variant, seed);
                let hook = l.object("hook").unwrap().pos;
                let package = l.object("package").unwrap().pos;
                assert!((-0.1..0.1).contains(&hook[0]) && hook[1] == 0.3 && (0.2..0.3).contains(&hook[2]));
                assert!((-0.1..0.1).contains(&package[0]) && (0.0..0.15).contains(&package[1]));
                for o in &l.objects[2..] {
                    assert!((-0.15..0.15).contains(&o.pos[0]) && (-0.05..0.2).contains(&o.pos[1]));
                    assert!(dist(o.pos, package) > 0.08, "{variant} {seed}");
                }
            }
        }
        assert_eq!(
            HookPackage.sample_layout(TaskVariant::Adverse, 5),
            HookPackage.sample_layout(TaskVariant::Adverse, 5)
        );
    }
}
