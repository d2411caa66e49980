//! The run folder and its checkpoints, as files: `run.json`, `checkpoint.json`,
//! `metrics.jsonl` and `summary.json` records, finding and loading checkpoints, and the errors
//! of training (the loop that writes them is [`crate::train`]).

use crate::config::{PolicyConfig, TrainConfig};
use crate::machine::CpuSegment;
use crate::model::{NormStats, Policy};
use fovea_sim::Task;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use tch::Device;

/// Layout version of run folders and checkpoints.
pub const RUN_VERSION: u32 = 1;

/// Why training stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The configuration or the data cannot work together.
    #[error("{0}")]
    Config(String),
    /// The policy could not be built, saved or loaded.
    #[error(transparent)]
    Policy(#[from] crate::error::PolicyError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong, kept as the error it was (I/O, JSON, libtorch) so that the cause
        /// chain is complete; shown in the message too.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The training dataset could not be opened or read.
    #[error("the training dataset {root}")]
    Dataset {
        /// Dataset root.
        root: PathBuf,
        /// The reader's reason.
        #[source]
        source: fovea_data::format::DatasetError,
    },
    /// The loss or the gradient became NaN or infinite; nothing was saved from this step.
    #[error("the loss became {value} at step {step}; the last checkpoint is intact (lower --lr, or check the dataset for NaN)")]
    NonFinite {
        /// The step.
        step: u64,
        /// The value.
        value: f64,
    },
}

pub(crate) fn file_err(path: &Path, e: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> TrainError {
    TrainError::File { path: path.to_path_buf(), source: e.into() }
}

/// What the run was trained on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DatasetInfo {
    /// Dataset root as given.
    pub path: String,
    /// Episodes used.
    pub episodes: usize,
    /// Frames used.
    pub frames: usize,
    /// Whether it has gaze labels (`left_eye`).
    pub has_gaze: bool,
    /// The simulation scene that recorded it (`None`: not recorded).
    #[serde(default)]
    pub scene_version: Option<String>,
    /// The simulated task that recorded it ([`Task::before_it_was_recorded`] where the file
    /// or the dataset does not say).
    #[serde(default = "Task::before_it_was_recorded", deserialize_with = "fovea_sim::task::recorded_task")]
    pub task: Task,
    /// Recorded image size (width, height): evaluation renders at it and resizes as training
    /// did.
    #[serde(default = "recorded_image_size")]
    pub image_size: (u32, u32),
}

fn recorded_image_size() -> (u32, u32) {
    (320, 240)
}

/// The run folder a checkpoint folder belongs to (`RUN/checkpoints/STEP` → `RUN`), or the path
/// itself when it is a run folder.
pub fn run_dir_of(path: &Path) -> Option<PathBuf> {
    if path.join("run.json").is_file() {
        return Some(path.to_path_buf());
    }
    let run = path.parent()?.parent()?;
    run.join("run.json").is_file().then(|| run.to_path_buf())
}

/// `run.json` of a run folder.
pub fn read_run_info(run: &Path) -> Result<RunInfo, TrainError> {
    read_json(&run.join("run.json"))
}

/// `run.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunInfo {
    /// [`RUN_VERSION`].
    pub version: u32,
    /// Model configuration.
    pub policy: PolicyConfig,
    /// Trainer configuration.
    pub train: TrainConfig,
    /// Training data.
    pub dataset: DatasetInfo,
    /// Trainable parameters.
    pub parameters: i64,
}

/// `checkpoint.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CheckpointInfo {
    /// [`RUN_VERSION`].
    pub version: u32,
    /// Optimiser steps done.
    pub step: u64,
    /// Model configuration (a checkpoint folder is a complete policy on its own).
    pub policy: PolicyConfig,
    /// Trainer configuration.
    pub train: TrainConfig,
    /// Training time up to this checkpoint, over all resumptions, seconds.
    pub elapsed_s: f64,
    /// Of `elapsed_s`, the time the process stood stopped by `SIGTSTP` ([`crate::pause`];
    /// 0 in checkpoints written before it was counted).
    #[serde(default)]
    pub paused_s: f64,
    /// The CPU models the run trained on so far, from which step each ([`crate::machine`];
    /// empty in checkpoints written before it was recorded).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cpus: Vec<CpuSegment>,
    /// Peak memory so far (see [`Summary::peak_memory_bytes`]).
    pub peak_memory_bytes: u64,
}

/// One logged step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Step just completed (1-based).
    pub step: u64,
    /// Total loss of this step.
    pub loss: f64,
    /// Flow-matching term.
    pub flow_loss: f64,
    /// Gaze term (0 without gaze).
    pub gaze_loss: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
    /// Learning rate used.
    pub lr: f64,
    /// Steps per second over the last logging window.
    pub steps_per_s: f64,
    /// Training time so far, seconds.
    pub elapsed_s: f64,
    /// Total loss on the held-out episodes (evaluation mode, fixed noise), at validation steps.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_loss: Option<f64>,
    /// Its flow-matching term.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_flow_loss: Option<f64>,
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    /// Steps done.
    pub steps: u64,
    /// Training wall time over all resumptions, seconds.
    pub wall_time_s: f64,
    /// Of it, the time the process stood stopped by `SIGTSTP` (Ctrl-Z, `kill -TSTP`:
    /// docs/results/cpu-protocol/hold.sh), over all resumptions ([`crate::pause`]). Absent in
    /// older summaries, whose stops (by `SIGSTOP`) were not counted: 0.
    #[serde(default)]
    pub paused_s: f64,
    /// `wall_time_s − paused_s`: the training time without the pauses (Table 1's figure).
    #[serde(default)]
    pub training_time_s: f64,
    /// The CPU models it trained on, from which step each: a CPU training is reproducible bit
    /// for bit on one model only ([`crate::machine`]). Empty in older summaries.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cpus: Vec<CpuSegment>,
    /// Mean steps per second of training time (`training_time_s`; of wall time in summaries
    /// written before pauses were counted).
    pub steps_per_s: f64,
    /// Peak memory: the CUDA process's device memory (nvidia-smi) on a GPU, else the peak
    /// resident set of the process (frame cache included).
    pub peak_memory_bytes: u64,
    /// `cuda-process` or `cpu-rss`.
    pub memory_kind: String,
    /// The process's resident set before the model was built (frame cache, libraries).
    pub baseline_rss_bytes: u64,
    /// `cpu` or `cuda:N`.
    pub device: String,
    /// Trainable parameters.
    pub parameters: i64,
    /// Whether glibc kept freed memory for reuse ([`memory::keep_freed_memory`]): faster
    /// steps, a larger resident set at paper size (absent in older summaries: false).
    #[serde(default)]
    pub keeps_freed_memory: bool,
}

/// The newest checkpoint folder of a run, if any.
pub fn latest_checkpoint(run: &Path) -> Option<PathBuf> {
    let dir = run.join("checkpoints");
    if let Ok(name) = std::fs::read_to_string(dir.join("latest")) {
        let p = dir.join(name.trim());
        if p.join("checkpoint.json").is_file() {
            return Some(p);
        }
    }
    list_checkpoints(run).pop()
}

/// Every complete checkpoint folder of a run, oldest first.
pub fn list_checkpoints(run: &Path) -> Vec<PathBuf> {
    let mut found: Vec<(u64, PathBuf)> = std::fs::read_dir(run.join("checkpoints"))
        .map(|r| {
            r.flatten()
                .filter_map(|e| {
                    let step = e.file_name().to_str()?.parse::<u64>().ok()?;
                    e.path().join("checkpoint.json").is_file().then(|| (step, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    found.sort();
    found.into_iter().map(|(_, p)| p).collect()
}

pub(crate) fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, TrainError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e))?;
    serde_json::from_str(&text).map_err(|e| file_err(path, format!("unreadable ({e})")))
}

pub(crate) fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), TrainError> {
    let text = serde_json::to_string_pretty(value).expect("serialisable");
    fovea_sim::image::write_atomic(path, text.as_bytes()).map_err(|e| file_err(path, e))
}

/// Which weights of a checkpoint to load. Named `ema` or `live` on the command line and in
/// every file (eval.json, weights files).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Weights {
    /// The EMA (what evaluation uses by default).
    #[default]
    Ema,
    /// The live training weights.
    Live,
}

impl Weights {
    /// `ema` or `live`, as the CLI, eval.json and weights files name them.
    pub fn name(self) -> &'static str {
        match self {
            Weights::Ema => "ema",
            Weights::Live => "live",
        }
    }

    /// Both, for help texts and parsers.
    pub const ALL: [Weights; 2] = [Weights::Ema, Weights::Live];

    /// Parses [`Weights::name`].
    pub fn parse(name: &str) -> Result<Self, crate::PolicyError> {
        Weights::ALL
            .into_iter()
            .find(|w| w.name() == name)
            .ok_or_else(|| crate::PolicyError::Config(format!("unknown --weights '{name}': use ema or live")))
    }

    /// The file of these weights in a checkpoint folder.
    pub fn checkpoint_file(self) -> &'static str {
        match self {
            Weights::Ema => "ema.safetensors",
            Weights::Live => "model.safetensors",
        }
    }
}

impl std::str::FromStr for Weights {
    type Err = crate::PolicyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Weights::parse(s)
    }
}

impl Serialize for Weights {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Weights {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        Weights::parse(&String::deserialize(d)?).map_err(serde::de::Error::custom)
    }
}

impl std::fmt::Display for Weights {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Zero statistics of the right sizes: a model's buffers before its weights are loaded.
pub(crate) fn placeholder_stats(config: &PolicyConfig) -> NormStats {
    let zeros = |n: i64| vec![0.0; n as usize];
    NormStats {
        state_min: zeros(config.state_dim),
        state_max: zeros(config.state_dim),
        action_min: zeros(config.action_dim),
        action_max: zeros(config.action_dim),
        env_state_min: zeros(config.env_state_dim),
        env_state_max: zeros(config.env_state_dim),
    }
}

/// Loads the `weights` of a checkpoint folder or of a run folder's latest checkpoint
/// ([`crate::load::load_policy`] also takes weights files).
pub fn load_checkpoint(
    path: &Path,
    weights: Weights,
    device: Device,
) -> Result<(Policy, CheckpointInfo), TrainError> {
    let dir = if path.join("checkpoint.json").is_file() {
        path.to_path_buf()
    } else if path.join("run.json").is_file() {
        latest_checkpoint(path).ok_or_else(|| {
            TrainError::Config(format!("{} is a run without checkpoints yet: train it first", path.display()))
        })?
    } else {
        return Err(TrainError::Config(format!(
            "{} is neither a checkpoint (checkpoint.json), a run folder (run.json) nor a weights file (.safetensors)",
            path.display()
        )));
    };
    let info: CheckpointInfo = read_json(&dir.join("checkpoint.json"))?;
    if info.version != RUN_VERSION {
        return Err(TrainError::Config(format!(
            "{} has checkpoint layout {} but this fovea reads {RUN_VERSION}",
            dir.display(),
            info.version
        )));
    }
    let mut policy = Policy::new(info.policy.clone(), &placeholder_stats(&info.policy), device)?;
    let file = dir.join(weights.checkpoint_file());
    policy
        .vs
        .load(&file)
        .map_err(|e| file_err(&file, format!("{e} (is it a checkpoint of this fovea version?)")))?;
    Ok((policy, info))
}
