//! One training request: a policy variant, a size preset and the overrides a user gives,
//! resolved into the policy's and the trainer's configurations, and the dataset loaded into
//! the frame cache. What `fovea train` and the ablation grid both run.

use crate::config::{DenoiserHead, Numerics, PolicyConfig, PolicyVariant, TrainConfig};
use crate::model::NormStats;
use crate::run::{DatasetInfo, Summary, TrainError};
use crate::train::{self, Event, TrainData, TrainOptions};
use fovea_data::reader::Dataset;
use fovea_data::windows::{default_cache_dir, FrameCache};
use fovea_sim::Camera;
use fovea_sim::Task;
use std::path::PathBuf;
use std::time::Instant;
use tch::Device;

/// What to train, on what, with which overrides of the preset (`None`: the preset's, or with
/// `resume` the run's recorded value where the run records one).
#[derive(Clone, Debug)]
pub struct TrainRequest {
    /// The LeRobot dataset.
    pub dataset: PathBuf,
    /// The paper's ablation variant.
    pub policy_variant: PolicyVariant,
    /// Size preset: `paper`, `cpu` or `tiny`.
    pub preset: String,
    /// Run folder.
    pub out: PathBuf,
    /// Optimiser steps.
    pub steps: Option<u64>,
    /// Windows per batch.
    pub batch_size: Option<usize>,
    /// Peak learning rate.
    pub lr: Option<f64>,
    /// Checkpoint interval, steps.
    pub checkpoint_every: Option<u64>,
    /// Linear warm-up steps of the learning rate.
    pub warmup_steps: Option<u64>,
    /// Seed of initialisation, sampling, crops, noise and dropout.
    pub seed: u64,
    /// Train on the first N episodes only.
    pub episodes: Option<usize>,
    /// Continue the run in `out` from its latest checkpoint.
    pub resume: bool,
    /// Stop (with a checkpoint) after this many steps of this invocation.
    pub stop_after: Option<u64>,
    /// Keep only the checkpoints at multiples of this many steps, and the newest.
    pub keep_every: Option<u64>,
    /// torchvision ResNet18 ImageNet weights (safetensors) for a new run.
    pub resnet18_weights: Option<PathBuf>,
    /// Let the action loss's gradient reach the crop position.
    pub crop_gradient: bool,
    /// With `strip_length` > 1: the gaze UNet once per distinct frame.
    pub unet_batch_over_frames: bool,
    /// The denoiser's head.
    pub head: Option<DenoiserHead>,
    /// The flow time's factor before the sinusoidal embedding.
    pub time_scale: Option<f64>,
    /// Whose arithmetic the model follows (fovea's, or the original implementation's).
    pub numerics: Option<Numerics>,
    /// Frames from the newest observation to the first action label.
    pub action_offset: usize,
    /// Windows per strip of consecutive windows that share frames.
    pub strip_length: usize,
    /// Fraction of the episodes (the last ones) held out for a validation loss.
    pub validation_fraction: f64,
    /// Validation loss every N steps.
    pub validate_every: u64,
    /// Where to train.
    pub device: Device,
}

/// The dataset loaded for a run.
pub struct LoadedData {
    /// The frames at the policy's image size.
    pub cache: FrameCache,
    /// What run.json records of the dataset.
    pub dataset: DatasetInfo,
    /// The normalisation's statistics.
    pub stats: NormStats,
    /// The camera the frames are of.
    pub camera: Camera,
    /// True when the cache was read from disk rather than decoded.
    pub from_cache: bool,
    /// Seconds it took.
    pub load_s: f64,
    /// What the user should know (a dataset of another scene version).
    pub warnings: Vec<String>,
}

impl LoadedData {
    /// The borrowed view [`train::train`] takes.
    pub fn train_data(&self) -> TrainData<'_> {
        TrainData { cache: &self.cache, dataset: self.dataset.clone(), stats: self.stats.clone() }
    }
}

impl TrainRequest {
    /// A run of `policy_variant` at `preset` with every other setting at its default.
    pub fn new(dataset: PathBuf, policy_variant: PolicyVariant, preset: &str, out: PathBuf) -> Self {
        TrainRequest {
            dataset,
            policy_variant,
            preset: preset.into(),
            out,
            steps: None,
            batch_size: None,
            lr: None,
            checkpoint_every: None,
            warmup_steps: None,
            seed: 0,
            episodes: None,
            resume: false,
            stop_after: None,
            keep_every: None,
            resnet18_weights: None,
            crop_gradient: false,
            unet_batch_over_frames: false,
            head: None,
            time_scale: None,
            numerics: None,
            action_offset: 0,
            strip_length: 1,
            validation_fraction: 0.0,
            validate_every: 1000,
            device: Device::cuda_if_available(),
        }
    }

    /// The policy's and the trainer's configurations: the preset, then the run's recorded head
    /// and time scale when resuming, then the overrides.
    pub fn configs(&self) -> Result<(PolicyConfig, TrainConfig), TrainError> {
        let mut policy = PolicyConfig::preset(&self.preset, self.policy_variant)?;
        policy.crop_gradient = self.crop_gradient;
        policy.action_offset = self.action_offset;
        policy.unet_batch_over_frames = self.unet_batch_over_frames;
        // A resumed run keeps its recorded head unless asked otherwise (runs written before the
        // head was recorded have fovea's first one).
        if self.resume {
            if let Ok(recorded) = train::read_run_info(&self.out) {
                policy.head = recorded.policy.head;
                policy.time_scale = recorded.policy.time_scale;
                policy.numerics = recorded.policy.numerics;
            }
        }
        if let Some(numerics) = self.numerics {
            policy.numerics = numerics;
        }
        if let Some(head) = self.head {
            policy.head = head;
        }
        if let Some(t) = self.time_scale {
            policy.time_scale = t;
        }
        let preset = TrainConfig::preset(&self.preset)?;
        let mut cfg = TrainConfig {
            steps: self.steps.unwrap_or(preset.steps),
            batch_size: self.batch_size.unwrap_or(preset.batch_size),
            lr: self.lr.unwrap_or(preset.lr),
            checkpoint_every: self.checkpoint_every.unwrap_or(preset.checkpoint_every),
            seed: self.seed,
            strip_length: self.strip_length,
            validation_fraction: self.validation_fraction,
            validate_every: self.validate_every,
            warmup_steps: self.warmup_steps.unwrap_or(preset.warmup_steps),
            ..preset
        };
        cfg.log_every = cfg.log_every.min(cfg.checkpoint_every).max(1);
        Ok((policy, cfg))
    }

    /// Opens the dataset and loads its frames at `policy`'s image size (decoded once into the
    /// shared frame cache); sets the environment state's width of a state-only policy.
    pub fn load_data(&self, policy: &mut PolicyConfig) -> Result<LoadedData, TrainError> {
        let started = Instant::now();
        let dataset_err = |source| TrainError::Dataset { root: self.dataset.clone(), source };
        let dataset = Dataset::open(&self.dataset).map_err(dataset_err)?;
        let warnings: Vec<String> =
            fovea_sim::scene_version_mismatch("the dataset", dataset.scene_version()).into_iter().collect();
        let camera: Camera = policy
            .camera
            .parse()
            .map_err(|e| TrainError::Config(format!("the policy's camera '{}': {e}", policy.camera)))?;
        let (h, w) = policy.image_size;
        let (mut cache, from_cache) =
            FrameCache::load_or_build(&dataset, camera, (w as u32, h as u32), &default_cache_dir())
                .map_err(dataset_err)?;
        if let Some(n) = self.episodes {
            if n == 0 || n > cache.episodes.len() {
                return Err(TrainError::Config(format!(
                    "--episodes {n}: the dataset has {} episodes",
                    cache.episodes.len()
                )));
            }
            cache.episodes.truncate(n);
        }
        let state_only = !self.policy_variant.uses_images();
        if state_only {
            policy.env_state_dim = cache.env_state_dim as i64;
        }
        let stats = train::norm_stats_from(&dataset.stats().map_err(dataset_err)?, state_only)?;
        let info = DatasetInfo {
            path: self.dataset.display().to_string(),
            episodes: cache.episodes.len(),
            frames: cache.episodes.iter().map(|e| e.1).sum(),
            has_gaze: dataset.has_feature(fovea_data::features::LEFT_EYE),
            scene_version: dataset.scene_version().map(String::from),
            task: dataset.task().unwrap_or_else(Task::before_it_was_recorded),
            image_size: dataset.spec().image_size,
        };
        Ok(LoadedData {
            cache,
            dataset: info,
            stats,
            camera,
            from_cache,
            load_s: started.elapsed().as_secs_f64(),
            warnings,
        })
    }

    /// How [`train::train`] runs this request.
    pub fn options(&self) -> TrainOptions {
        TrainOptions {
            resume: self.resume,
            stop_after: self.stop_after,
            resnet18_weights: self.resnet18_weights.clone(),
            device: Some(self.device),
            keep_every: self.keep_every,
        }
    }

    /// Resolves, loads and trains (or resumes) in one call, reporting progress to `on_event`.
    pub fn run(&self, on_event: impl FnMut(Event<'_>)) -> Result<Summary, TrainError> {
        let (mut policy, cfg) = self.configs()?;
        let data = self.load_data(&mut policy)?;
        train::train(&self.out, &data.train_data(), policy, cfg, &self.options(), on_event)
    }
}
