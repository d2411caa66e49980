//! The color-cubes task of AV-ALOHA (docs/av-aloha.md §5.7, §6): three 3 cm cubes — red, blue,
//! yellow — lie turned at random on the table; the episode's prompt names one, and the reward
//! is cube-transfer's, on that cube: the right gripper picks it up and hands it to the left.
//! The reset chooses the prompt ([`crate::Task::prompt`]). No adverse variant (the original has
//! none); its distractors are placed together with the cubes, in their own colours.

use super::cube_transfer::expert::{self, HandedCube};
use super::cube_transfer::reward_from_contacts;
use super::placement::{self, paper_light, place_together, rng_for, PlacementBox, STREAM_OBJECTS};
use super::plan::ExpertPlan;
use super::reward::{GeomRule, GeomRule::*};
use super::{Contacts, Layout, LightSetting, Task, TaskDef, TaskVariant};
use super::{SceneView, TaskDescriptor};
use crate::SimError;

/// The cubes, in the order of [`PROMPTS`] and of the environment state (the original's).
pub const CUBES: [&str; 3] = ["red_cube", "blue_cube", "yellow_cube"];
/// The prompts (G's PROMPTS); prompt `k` names cube `k` of [`CUBES`].
pub const PROMPTS: [&str; 3] = ["pick red cube", "pick blue cube", "pick yellow cube"];
/// Reward stage of success.
pub const MAX_REWARD: u8 = 4;

/// Where the cubes and the distractors go: cube-transfer's cube box scaled ×2.5 about its
/// centre, 8 cm from each other (color_cubes_env.py's `scale = 2.5`).
pub const PLACEMENT_BOX: PlacementBox =
    PlacementBox { x_m: (-0.125, 0.125), y_m: (-0.025, 0.225), min_dist_m: 0.08 };

/// The variants: no adverse object.
const VARIANTS: [TaskVariant; 3] =
    [TaskVariant::InDistribution, TaskVariant::Distractors, TaskVariant::Lighting];

/// The task's data.
pub const DESCRIPTOR: TaskDescriptor = TaskDescriptor {
    name: "color-cubes",
    mjcf_file: "tasks/color_cubes.xml",
    prompts: &PROMPTS,
    variants: &VARIANTS,
    max_reward: MAX_REWARD,
    // The original records no evaluation length. Cube-transfer's 6 s, plus a second for
    // the cubes' 2.5× wider box (longer reaches): 58 steps at 8.333 Hz.
    episode_duration_s: 7.0,
    state_bodies: &CUBES,
    optional_bodies: &placement::DISTRACTORS,
    sensor_pairs: &[],
    geom_rules: &GEOM_RULES,
};

/// The task, as the registry holds it.
pub struct ColorCubes;

impl TaskDef for ColorCubes {
    fn descriptor(&self) -> &'static TaskDescriptor {
        &DESCRIPTOR
    }
    /// Samples a reset layout. Deterministic: a pure function of `(variant, seed)`. As the
    /// original: the cubes (and with distractors, the distractors after them) are placed together
    /// by one rejection loop, then each gets a random yaw; `adverse` is not a variant of this task
    /// (it samples as in-distribution, and [`crate::Env::reset`] refuses it).
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout {
        let mut rng = rng_for(seed, STREAM_OBJECTS);
        let mut names: Vec<&str> = CUBES.to_vec();
        if variant == TaskVariant::Distractors {
            names.extend(placement::DISTRACTORS);
        }
        let objects = place_together(&mut rng, &PLACEMENT_BOX, &names, &[]);
        let light = if variant == TaskVariant::Lighting { paper_light(seed) } else { LightSetting::DEFAULT };
        let prompt = Task::COLOR_CUBES.prompt(seed).into();
        Layout { task: Task::COLOR_CUBES, variant, seed, objects, light, prompt }
    }
    fn reward(&self, layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8 {
        reward_from_contacts(contacts, target(layout) as u32, TABLE, latches)
    }
    fn expert_plan(&self, scene: &dyn SceneView) -> Result<ExpertPlan, SimError> {
        expert::plan::<PromptedCube>(scene)
    }
}

/// The index (into [`CUBES`]) of the cube the episode's prompt names.
pub fn target(layout: &Layout) -> usize {
    placement::prompt_index(layout.seed, PROMPTS.len())
}

/// The cube the prompt names, for the hand-over expert.
struct PromptedCube;

impl HandedCube for PromptedCube {
    fn body(env: &dyn SceneView) -> Result<&'static str, SimError> {
        Ok(CUBES[target(env.layout().ok_or(SimError::NotReset)?)])
    }
    // Reaching 0.55 m across for a cube far left, the shoulder leads the elbow, which must
    // straighten by 2.4 rad: over cube-transfer's 0.8 s the gripper dips ~10 cm below its
    // path and knocks the cubes (measured, seed 500026). Slower and higher, it does not.
    const APPROACH_S: f64 = 1.2;
    const HOVER_M: f64 = 0.12;
}

/// Geom groups of the reward: one per cube (its index in [`CUBES`]), then the table's.
const TABLE: u32 = 3;
/// See [`TABLE`], by the original's name rules.
const GEOM_RULES: [GeomRule; 4] =
    [Named("table", TABLE), Named(CUBES[0], 0), Named(CUBES[1], 1), Named(CUBES[2], 2)];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::placement::dist;

    #[test]
    fn layouts_keep_the_originals_box_and_distances() {
        for seed in 0..300 {
            for variant in VARIANTS {
                let l = ColorCubes.sample_layout(variant, seed);
                let n = if variant == TaskVariant::Distractors { 6 } else { 3 };
                assert_eq!(l.objects.len(), n);
                for (i, o) in l.objects.iter().enumerate() {
                    assert!((-0.125..0.125).contains(&o.pos[0]) && (-0.025..0.225).contains(&o.pos[1]));
                    assert!(l.objects[i + 1..].iter().all(|p| dist(o.pos, p.pos) > 0.08));
                    // A yaw about z only.
                    assert!(o.quat[1] == 0.0 && o.quat[2] == 0.0);
                }
                assert_eq!(l.objects[..3].iter().map(|o| o.name.as_str()).collect::<Vec<_>>(), CUBES);
            }
        }
        assert_eq!(
            ColorCubes.sample_layout(TaskVariant::Distractors, 7),
            ColorCubes.sample_layout(TaskVariant::Distractors, 7)
        );
    }

    #[test]
    fn the_prompt_names_the_rewarded_cube_and_every_prompt_occurs() {
        let mut seen = [0usize; 3];
        for seed in 0..300 {
            let l = ColorCubes.sample_layout(TaskVariant::InDistribution, seed);
            let k = target(&l);
            seen[k] += 1;
            assert_eq!(l.prompt, PROMPTS[k]);
            assert!(PROMPTS[k].contains(CUBES[k].trim_end_matches("_cube")));
            // The same prompt in every variant of a seed.
            assert_eq!(ColorCubes.sample_layout(TaskVariant::Lighting, seed).prompt, l.prompt);
            // Holding the named cube up in the right gripper alone is reward 2; any other cube
            // is nothing.
            for (other, cube) in CUBES.iter().enumerate() {
                let mut c = Contacts::default();
                c.add(ColorCubes.geom_groups(cube), ColorCubes.geom_groups("right_left_finger"));
                let want = if other == k { 2 } else { 0 };
                assert_eq!(ColorCubes.reward(&l, &c, &mut 0), want, "seed {seed}, cube {other}");
            }
        }
        assert!(seen.iter().all(|&n| n > 70), "{seen:?}");
    }
}
