//! Tasks and their variants: what is on the table, how reset randomises it, and how progress is
//! rewarded. Only the thread-needle task exists so far; the reference suite's other tasks would
//! be siblings of [`thread_needle`].

pub mod thread_needle;

use crate::SimError;
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// A task of the suite.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// Thread a needle through the hole of a wall and hand it over (AV-ALOHA.md §5.2).
    #[default]
    ThreadNeedle,
}

impl Task {
    /// All tasks.
    pub const ALL: [Task; 1] = [Task::ThreadNeedle];

    /// CLI and dataset name.
    pub fn name(self) -> &'static str {
        match self {
            Task::ThreadNeedle => "thread-needle",
        }
    }

    /// The prompt stored as each dataset episode's task (the original's, AV-ALOHA.md §5.1).
    pub fn instruction(self) -> &'static str {
        match self {
            Task::ThreadNeedle => thread_needle::PROMPT,
        }
    }

    /// The reward that means success (`reward == max`, AV-ALOHA.md §5).
    pub fn max_reward(self) -> u8 {
        match self {
            Task::ThreadNeedle => thread_needle::MAX_REWARD,
        }
    }

    /// Episode duration: 11 s, i.e. 91 policy steps at 8.333 Hz (the paper's evaluation).
    pub fn episode_duration_s(self) -> f64 {
        match self {
            Task::ThreadNeedle => 11.0,
        }
    }

    /// MJCF files of the task under `assets/`.
    pub(crate) fn mjcf_files(self) -> &'static [&'static str] {
        match self {
            Task::ThreadNeedle => &["tasks/thread_needle.xml"],
        }
    }
}

impl FromStr for Task {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Task::ALL.into_iter().find(|t| t.name() == s).ok_or_else(|| SimError::UnknownTask {
            given: s.to_string(),
            known: Task::ALL.map(Task::name).join(", "),
        })
    }
}

impl std::fmt::Display for Task {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A variant of the scene, chosen at reset (AV-ALOHA.md §6; the paper's four evaluation modes).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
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

impl Variant {
    /// All variants.
    pub const ALL: [Variant; 4] =
        [Variant::InDistribution, Variant::Distractors, Variant::Adverse, Variant::Lighting];

    /// CLI and report name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::InDistribution => "in-distribution",
            Variant::Distractors => "distractors",
            Variant::Adverse => "adverse",
            Variant::Lighting => "lighting",
        }
    }
}

impl FromStr for Variant {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Variant::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| SimError::UnknownVariant {
            given: s.to_string(),
            known: Variant::ALL.map(Variant::name).join(", "),
        })
    }
}

impl std::fmt::Display for Variant {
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
    /// The state every reset without light randomisation restores (AV-ALOHA.md §1.4):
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
    pub variant: Variant,
    /// The reset seed.
    pub seed: u64,
    /// Poses of the free objects in play (the task's, then the enabled distractors or the
    /// adverse object). Optional objects not listed stay parked under the table, without
    /// collisions.
    pub objects: Vec<ObjectPose>,
    /// The scene light.
    pub light: LightSetting,
}

impl Layout {
    /// Samples the layout of `task` in `variant` for `seed`.
    pub fn sample(task: Task, variant: Variant, seed: u64) -> Layout {
        match task {
            Task::ThreadNeedle => thread_needle::sample_layout(variant, seed),
        }
    }

    /// The pose of the object called `name`.
    pub fn object(&self, name: &str) -> Option<&ObjectPose> {
        self.objects.iter().find(|o| o.name == name)
    }
}

impl Task {
    /// Bodies of the task's file that variants switch on (distractors, adverse object); every
    /// reset parks them first (AV-ALOHA.md §6.1).
    pub fn optional_objects(self) -> &'static [&'static str] {
        match self {
            Task::ThreadNeedle => &thread_needle::OPTIONAL_OBJECTS,
        }
    }
}
