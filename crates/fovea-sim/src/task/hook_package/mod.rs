//! The hook-package task of AV-ALOHA (docs/av-aloha.md §5.5, §6): both grippers lift a package
//! and hang it by the loop on its top onto a hook that sticks out of a wall, until the loop's
//! sensor meets the hook's. Placement of the hook, the package, the distractors and the adverse
//! object; the paper's light randomisation; the four reward stages.
//!
//! Frames: world frame for placement. The wall's face is the plane y = 0.30; the hook's origin
//! is its centre, on that face; the package's origin lies on the table under its loop.

pub mod expert;

use super::placement::{layout_with_variant, rng_for, uniform, PlacementBox, STREAM_OBJECTS};
use super::plan::ExpertPlan;
use super::{Contacts, Layout, ObjectPose, Task, TaskDef, TaskVariant};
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

/// Bodies the variants switch on, in the task file's order.
pub const OPTIONAL_OBJECTS: [&str; 4] = ["distractor1", "distractor2", "distractor3", "adverse"];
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
    optional_bodies: &OPTIONAL_OBJECTS,
    sensor_pairs: &[("pin-package", "pin-hook")],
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
        let package = [uniform(&mut rng, PACKAGE_X_RANGE_M), uniform(&mut rng, PACKAGE_Y_RANGE_M), 0.0];
        let identity = [1.0, 0.0, 0.0, 0.0];
        let objects = vec![
            ObjectPose { name: "hook".into(), pos: hook, quat: identity },
            ObjectPose { name: "package".into(), pos: package, quat: identity },
        ];
        layout_with_variant(
            Task::HOOK_PACKAGE,
            variant,
            seed,
            objects,
            &[package],
            &DISTRACTOR_BOX,
            &DISTRACTOR_BOX,
        )
    }
    /// The groups of a geom called `name` (a bit mask).
    fn geom_groups(&self, name: &str) -> u64 {
        let group = match name {
            "hook" => HOOK,
            "table" => TABLE,
            n if n.starts_with("package-") => PACKAGE,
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
const PACKAGE: u32 = 0;
const HOOK: u32 = 1;
const TABLE: u32 = 2;
const RIGHT_GRIPPER: u32 = 3;
const LEFT_GRIPPER: u32 = 4;

/// What the reward reads from one state of the scene.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Touches {
    /// The right gripper touches the package.
    pub right: bool,
    /// The left gripper touches the package.
    pub left: bool,
    /// The package touches the table.
    pub table: bool,
    /// The package touches the hook.
    pub hook: bool,
    /// The loop's sensor overlaps the hook's.
    pub pins: bool,
}

impl Touches {
    /// What the reward reads from the scene's contacts and the pins' overlap.
    pub fn from_contacts(c: &Contacts) -> Touches {
        Touches {
            right: c.touch(PACKAGE, RIGHT_GRIPPER),
            left: c.touch(PACKAGE, LEFT_GRIPPER),
            table: c.touch(PACKAGE, TABLE),
            hook: c.touch(PACKAGE, HOOK),
            pins: c.overlap(0),
        }
    }
}

/// The reward, 0..=4, as the original computes it (later true conditions overwrite earlier
/// ones): 1 both grippers touch the package; 2 … and it is off the table; 3 the package
/// touches the hook, off the table; 4 the pins meet.
pub fn reward(t: &Touches) -> u8 {
    let mut reward = 0;
    if t.left && t.right {
        reward = 1;
    }
    if t.left && t.right && !t.table {
        reward = 2;
    }
    if t.hook && !t.table {
        reward = 3;
    }
    if t.pins {
        reward = 4;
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
        assert_eq!(reward(&Touches { left: true, ..none }), 0, "one gripper is not enough");
        assert_eq!(reward(&Touches { left: true, right: true, table: true, ..none }), 1);
        assert_eq!(reward(&Touches { left: true, right: true, ..none }), 2);
        assert_eq!(reward(&Touches { hook: true, ..none }), 3);
        assert_eq!(reward(&Touches { hook: true, table: true, left: true, right: true, ..none }), 1);
        assert_eq!(reward(&Touches { pins: true, table: true, ..none }), 4, "the pins alone decide");
        let mut c = Contacts::default();
        c.add(HookPackage.geom_groups("package-4"), HookPackage.geom_groups("hook"));
        c.add(HookPackage.geom_groups("right_left_finger"), HookPackage.geom_groups("package-1"));
        let t = Touches::from_contacts(&c);
        assert!(t.hook && t.right && !t.left && !t.pins, "{t:?}");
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
