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
    /// Thread a needle through a slot and hand it over (SPEC §2).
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

    /// Natural-language instruction stored with each dataset episode.
    pub fn instruction(self) -> &'static str {
        match self {
            Task::ThreadNeedle => {
                "Pick up the needle with the right arm, thread it through the slot and take it with the left arm."
            }
        }
    }

    /// Episode duration: 11 s, i.e. 91 policy steps at 8.333 Hz (SPEC §2).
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

/// A variant of the scene, chosen at reset (SPEC §2).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Variant {
    /// Needle and block only.
    #[default]
    InDistribution,
    /// Three collidable distractor objects of other colours and shapes.
    Distractors,
    /// One distractor of the needle's own green, of a different shape.
    Adverse,
    /// Random light directions and colours (in the reference code, not in the paper).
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

    /// Extra MJCF files the variant adds to the task's scene.
    pub(crate) fn extra_mjcf_files(self) -> &'static [&'static str] {
        match self {
            Variant::Distractors => &["tasks/distractors.xml"],
            Variant::Adverse => &["tasks/adverse.xml"],
            Variant::InDistribution | Variant::Lighting => &[],
        }
    }

    /// Variants that share one compiled model (they differ only in layout or lights).
    pub(crate) fn scene_key(self) -> &'static [&'static str] {
        self.extra_mjcf_files()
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
    /// MJCF body name (its free joint has the same name).
    pub name: String,
    /// Position, metres.
    pub pos: [f64; 3],
    /// Orientation, quaternion (w, x, y, z).
    pub quat: [f64; 4],
}

/// A light's setting at reset (the `lighting` variant changes them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightSetting {
    /// MJCF light name.
    pub name: String,
    /// Direction the light shines in, world frame, unit length.
    pub dir: [f64; 3],
    /// Diffuse colour, linear RGB.
    pub diffuse: [f32; 3],
}

/// The camera-attached headlight's intensities (grey), set by the `lighting` variant.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Headlight {
    /// Ambient intensity.
    pub ambient: f32,
    /// Diffuse intensity.
    pub diffuse: f32,
}

/// Everything reset decides: a pure function of (task, variant, seed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// The task.
    pub task: Task,
    /// The variant.
    pub variant: Variant,
    /// The reset seed.
    pub seed: u64,
    /// Poses of the free objects.
    pub objects: Vec<ObjectPose>,
    /// Light settings; empty means the scene's own lights.
    pub lights: Vec<LightSetting>,
    /// Headlight setting; `None` means the scene's own.
    pub headlight: Option<Headlight>,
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
