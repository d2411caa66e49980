//! Tasks and their variants: what is on the table, how reset randomises it, how progress is
//! rewarded, and how the scripted expert does it.
//!
//! A task is its data, a [`TaskDescriptor`] (name, MJCF file, prompts, variants, maximum
//! reward, episode length, state bodies, optional objects, sensor pairs), plus its logic, a
//! [`TaskDef`] (layouts, geom groups, rewards, the expert's [`plan::ExpertPlan`]). One module
//! per task holds both and owns its objects — nothing outside the module names them. The
//! environment, the datasets and the expert machinery only see what these two describe, and a
//! task's logic sees the scene only through [`SceneView`]. Adding a task is one folder here, its
//! MJCF under `assets/tasks/`, and one line in [`REGISTRY`] (docs/sim.md).

pub mod color_cubes;
pub mod cube_transfer;
pub mod hook_package;
pub mod peg_insertion;
pub mod placement;
pub mod plan;
pub mod pour_test_tube;
pub mod reward;
pub mod slot_insertion;
pub mod thread_needle;

use crate::geometry::{Mat3, Quat, Vec3};
use crate::SimError;
use plan::ExpertPlan;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::str::FromStr;

/// Every task fovea simulates, by name. Adding a task: one line here.
pub const REGISTRY: &[&dyn TaskDef] = &[
    &thread_needle::ThreadNeedle,
    &peg_insertion::PegInsertion,
    &slot_insertion::SlotInsertion,
    &hook_package::HookPackage,
    &pour_test_tube::PourTestTube,
    &cube_transfer::CubeTransfer,
    &color_cubes::ColorCubes,
];

/// A task as data: everything the rest of fovea reads of it without running its logic. One
/// `const` per task module, returned by its [`TaskDef::descriptor`].
#[derive(Debug)]
pub struct TaskDescriptor {
    /// CLI and dataset name (`thread-needle`).
    pub name: &'static str,
    /// The task's MJCF under `assets/` (objects, sensors, optional objects).
    pub mjcf_file: &'static str,
    /// The task's prompts, the original's `PROMPTS` (one for most tasks). Each reset chooses
    /// one ([`Task::prompt`]); it is stored as the dataset episode's task, and a task with
    /// several rewards the one its prompt names.
    pub prompts: &'static [&'static str],
    /// The variants the task has (the original's: color-cubes has no adverse object).
    pub variants: &'static [TaskVariant],
    /// The reward that means success (`reward == max_reward`).
    pub max_reward: u8,
    /// Episode duration, seconds.
    pub episode_duration_s: f64,
    /// Bodies whose free-joint qpos (position, quaternion w-x-y-z; joint `<body>_joint`), in
    /// this order, make the `environment_state` observation.
    pub state_bodies: &'static [&'static str],
    /// Bodies the variants switch on (distractors, adverse object); every reset parks them
    /// first (docs/av-aloha.md §6.1).
    pub optional_bodies: &'static [&'static str],
    /// Pairs of sensor geoms (by name) whose overlap [`Contacts::overlap`] reports, by index.
    pub sensor_pairs: &'static [(&'static str, &'static str)],
    /// The reward's geom groups by name, as the original's rules give them (the grippers'
    /// are every task's: [`reward::geom_groups`]).
    pub geom_rules: &'static [reward::GeomRule],
}

/// What a task does: the logic that differs from task to task. Implemented once per task
/// module; its data is its [`TaskDescriptor`].
pub trait TaskDef: Sync + 'static {
    /// The task's data.
    fn descriptor(&self) -> &'static TaskDescriptor;
    /// The layout of a reset: a pure function of `(variant, seed)`, `variant` one of the
    /// descriptor's variants.
    fn sample_layout(&self, variant: TaskVariant, seed: u64) -> Layout;
    /// The groups (bits of the returned mask, at most 64) a geom called `name` belongs to, for
    /// [`Contacts::touch`]: by the descriptor's rules.
    fn geom_groups(&self, name: &str) -> u64 {
        reward::geom_groups(self.descriptor().geom_rules, name)
    }
    /// The reward of one state of the episode reset to `layout`. `latches` holds the task's
    /// latched conditions (cleared at reset); the reward may set them.
    fn reward(&self, layout: &Layout, contacts: &Contacts, latches: &mut u64) -> u8;
    /// The scripted expert's plan, made from the scene right after reset.
    fn expert_plan(&self, scene: &dyn SceneView) -> Result<ExpertPlan, SimError>;
}

/// What a task's logic reads from the live scene: poses of named bodies and sites (world
/// frame) and the reset's layout. [`crate::Env`] implements it; tasks never see the
/// environment itself.
pub trait SceneView {
    /// Position and orientation (w, x, y, z) of the body called `name`.
    fn body_pose(&self, name: &str) -> Result<(Vec3, Quat), SimError>;
    /// Position and orientation (row-major 3×3) of the site called `name`.
    fn site_pose(&self, name: &str) -> Result<(Vec3, Mat3), SimError>;
    /// The layout of the current episode (`None` before the first reset).
    fn layout(&self) -> Option<&Layout>;
}

/// Which geom groups touch, and which sensor pairs overlap, in one state of the scene.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Contacts {
    /// Bit `b` of entry `a`: a geom of group `a` touches a geom of group `b` (symmetric).
    touching: [u64; 64],
    /// Bit `k`: sensor pair `k` overlaps.
    overlaps: u64,
}

impl Default for Contacts {
    fn default() -> Self {
        Contacts { touching: [0; 64], overlaps: 0 }
    }
}

impl Contacts {
    /// Records a contact between a geom of groups `a` and one of groups `b` (bit masks).
    pub fn add(&mut self, a: u64, b: u64) {
        for (x, y) in [(a, b), (b, a)] {
            let mut bits = x;
            while bits != 0 {
                let g = bits.trailing_zeros() as usize;
                self.touching[g] |= y;
                bits &= bits - 1;
            }
        }
    }

    /// Records whether sensor pair `k` overlaps.
    pub fn set_overlap(&mut self, k: usize, overlapping: bool) {
        if overlapping {
            self.overlaps |= 1 << k;
        }
    }

    /// A geom of group `a` touches a geom of group `b`.
    pub fn touch(&self, a: u32, b: u32) -> bool {
        self.touching[a as usize] & (1 << b) != 0
    }

    /// Sensor pair `k` overlaps.
    pub fn overlap(&self, k: usize) -> bool {
        self.overlaps & (1 << k) != 0
    }
}

/// A task of the suite: a handle on its [`TaskDef`] in the [`REGISTRY`]. Compares, prints and
/// (de)serialises as its name.
#[derive(Clone, Copy)]
pub struct Task(&'static dyn TaskDef);

impl Task {
    /// Thread a needle through the hole of a wall and hand it over (docs/av-aloha.md §5.2).
    pub const THREAD_NEEDLE: Task = Task(&thread_needle::ThreadNeedle);
    /// Insert a peg into a socket, both held in the air (docs/av-aloha.md §5.3).
    pub const PEG_INSERTION: Task = Task(&peg_insertion::PegInsertion);
    /// Lower a stick held by both grippers into a slot (docs/av-aloha.md §5.4).
    pub const SLOT_INSERTION: Task = Task(&slot_insertion::SlotInsertion);
    /// Hang a package held by both grippers on a hook in a wall (docs/av-aloha.md §5.5).
    pub const HOOK_PACKAGE: Task = Task(&hook_package::HookPackage);
    /// Pour a ball from one test tube into another, both held in the air (docs/av-aloha.md §5.6).
    pub const POUR_TEST_TUBE: Task = Task(&pour_test_tube::PourTestTube);
    /// Pick a red cube up with the right gripper and hand it to the left (docs/av-aloha.md §5.7).
    pub const CUBE_TRANSFER: Task = Task(&cube_transfer::CubeTransfer);
    /// Cube transfer of the red, blue or yellow cube, as the reset's prompt names
    /// (docs/av-aloha.md §5.7).
    pub const COLOR_CUBES: Task = Task(&color_cubes::ColorCubes);

    /// The task of files that do not name one: datasets, runs and weights files written
    /// before fovea recorded the task, and data from elsewhere, were thread-needle's. The one
    /// place this rule lives.
    pub fn before_it_was_recorded() -> Task {
        Task::THREAD_NEEDLE
    }

    /// All tasks, in registry order.
    pub fn all() -> impl Iterator<Item = Task> {
        REGISTRY.iter().map(|d| Task(*d))
    }

    /// The task's definition.
    pub fn def(self) -> &'static dyn TaskDef {
        self.0
    }

    /// The task's data.
    pub fn descriptor(self) -> &'static TaskDescriptor {
        self.0.descriptor()
    }

    /// CLI and dataset name.
    pub fn name(self) -> &'static str {
        self.descriptor().name
    }

    /// The prompt of the episode reset with `seed`, stored as its dataset episode's task (the
    /// original's, docs/av-aloha.md §5.1). A task with several prompts draws one uniformly
    /// from the seed's own stream, the same in every variant: the original takes it as a reset
    /// option (the first by default); a seeded choice makes datasets cover every prompt and
    /// keeps resets reproducible.
    pub fn prompt(self, seed: u64) -> &'static str {
        let prompts = self.descriptor().prompts;
        prompts[placement::prompt_index(seed, prompts.len())]
    }

    /// The variants the task has.
    pub fn variants(self) -> &'static [TaskVariant] {
        self.descriptor().variants
    }

    /// Whether the task has `variant`.
    pub fn has_variant(self, variant: TaskVariant) -> bool {
        self.variants().contains(&variant)
    }

    /// The reward that means success (`reward == max`, docs/av-aloha.md §5).
    pub fn max_reward(self) -> u8 {
        self.descriptor().max_reward
    }

    /// Episode duration, seconds (11 s, 91 policy steps at 8.333 Hz, for thread-needle).
    pub fn episode_duration_s(self) -> f64 {
        self.descriptor().episode_duration_s
    }

    /// Names of the `environment_state` components (`needle_x`, …, `wall_qz`).
    pub fn env_state_names(self) -> Vec<String> {
        let parts = ["x", "y", "z", "qw", "qx", "qy", "qz"];
        self.descriptor()
            .state_bodies
            .iter()
            .flat_map(|b| parts.iter().map(move |p| format!("{b}_{p}")))
            .collect()
    }
}

impl Default for Task {
    fn default() -> Self {
        Task::THREAD_NEEDLE
    }
}

impl PartialEq for Task {
    fn eq(&self, other: &Self) -> bool {
        self.name() == other.name()
    }
}

impl Eq for Task {}

impl std::hash::Hash for Task {
    fn hash<H: std::hash::Hasher>(&self, state: &mut H) {
        self.name().hash(state);
    }
}

impl std::fmt::Debug for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Task({})", self.name())
    }
}

impl Serialize for Task {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Task {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        name.parse().map_err(serde::de::Error::custom)
    }
}

/// Deserialises a file's task field, absent or `null` in files that predate it: then
/// [`Task::before_it_was_recorded`]. For `#[serde(default = "Task::before_it_was_recorded",
/// deserialize_with = "fovea_sim::task::recorded_task")]`.
pub fn recorded_task<'de, D: Deserializer<'de>>(d: D) -> Result<Task, D::Error> {
    Ok(Option::<Task>::deserialize(d)?.unwrap_or_else(Task::before_it_was_recorded))
}

impl FromStr for Task {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Task::all().find(|t| t.name() == s).ok_or_else(|| SimError::UnknownTask {
            given: s.to_string(),
            known: Task::all().map(Task::name).collect::<Vec<_>>().join(", "),
        })
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A variant of the scene, chosen at reset (docs/av-aloha.md §6; the paper's four evaluation modes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskVariant {
    /// The task's objects only.
    #[default]
    InDistribution,
    /// Three collidable distractors of other colours and shapes (`distractors`).
    Distractors,
    /// One small object of the task object's colour (`adverse`).
    Adverse,
    /// One spot light at a random place with random ambient and diffuse colour
    /// (`randomize_light`, the paper's ranges).
    Lighting,
}

impl TaskVariant {
    /// All variants.
    pub const ALL: [TaskVariant; 4] =
        [TaskVariant::InDistribution, TaskVariant::Distractors, TaskVariant::Adverse, TaskVariant::Lighting];

    /// CLI and report name.
    pub fn name(self) -> &'static str {
        match self {
            TaskVariant::InDistribution => "in-distribution",
            TaskVariant::Distractors => "distractors",
            TaskVariant::Adverse => "adverse",
            TaskVariant::Lighting => "lighting",
        }
    }
}

impl FromStr for TaskVariant {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        TaskVariant::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| SimError::UnknownVariant {
            given: s.to_string(),
            known: TaskVariant::ALL.map(TaskVariant::name).join(", "),
        })
    }
}

impl std::fmt::Display for TaskVariant {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Pose of a free object at reset, world frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectPose {
    /// MJCF body name; its free joint is `<name>_joint`, as in the original.
    pub name: String,
    /// Position, metres.
    pub pos: [f64; 3],
    /// Orientation, quaternion (w, x, y, z).
    pub quat: [f64; 4],
}

/// The scene light's setting at reset (the original's one light, `light`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightSetting {
    /// Directional (true) or spot light.
    pub directional: bool,
    /// Position, world frame, metres.
    pub pos: [f64; 3],
    /// Direction the light shines in, world frame, unit length.
    pub dir: [f64; 3],
    /// Ambient colour, linear RGB.
    pub ambient: [f32; 3],
    /// Diffuse colour, linear RGB.
    pub diffuse: [f32; 3],
}

impl LightSetting {
    /// The state every reset without light randomisation restores (docs/av-aloha.md §1.4):
    /// directional from (0, 1, 1.5) straight down, ambient 0, diffuse 0.7.
    pub const DEFAULT: LightSetting = LightSetting {
        directional: true,
        pos: [0.0, 1.0, 1.5],
        dir: [0.0, 0.0, -1.0],
        ambient: [0.0; 3],
        diffuse: [0.7; 3],
    };
}

/// The MJCF name of the scene's light.
pub const LIGHT_NAME: &str = "light";

/// Everything reset decides: a pure function of (task, variant, seed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// The task.
    pub task: Task,
    /// The variant.
    pub variant: TaskVariant,
    /// The reset seed.
    pub seed: u64,
    /// Poses of the free objects in play (the task's, then the enabled distractors or the
    /// adverse object). Optional objects not listed stay parked under the table, without
    /// collisions.
    pub objects: Vec<ObjectPose>,
    /// The scene light.
    pub light: LightSetting,
    /// The episode's prompt (see [`Task::prompt`]).
    pub prompt: String,
}

impl Layout {
    /// Samples the layout of `task` in `variant` for `seed`.
    pub fn sample(task: Task, variant: TaskVariant, seed: u64) -> Layout {
        task.def().sample_layout(variant, seed)
    }

    /// The pose of the object called `name`.
    pub fn object(&self, name: &str) -> Option<&ObjectPose> {
        self.objects.iter().find(|o| o.name == name)
    }
}
