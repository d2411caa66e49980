//! `fovea train`: trains one policy variant on a dataset into a run folder (SPEC §5).

use anyhow::Result;
use clap::Args;
use fovea_eval::evaluate::EvalOptions;
use fovea_eval::progress::{run_plan, TrainProgress};
use fovea_eval::request::CheckpointEvaluations;
use fovea_policy::request::TrainRequest;
use fovea_policy::train::{self, Event};
use fovea_policy::{DenoiserHead, PolicyVariant};
use std::path::PathBuf;

/// Arguments of `fovea train`.
#[derive(Args, Clone, Debug)]
pub struct TrainArgs {
    /// The LeRobot dataset (zed_cam_left images; gaze for crop variants).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Policy variant (the paper's ablations; any history N as `Nobs`, `state+Nobs` for the
    /// state-only bound).
    #[arg(long = "policy-variant", alias = "variant", value_parser = super::common::named::<fovea_policy::PolicyVariant>(), default_value = "crop+8obs")]
    pub policy_variant: PolicyVariant,
    /// Size preset: `paper` (SPEC §5 exactly, for a GPU), `cpu` (trains on 2 cores in hours),
    /// `tiny` (smoke tests).
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Run folder (created; with --resume, continued).
    #[arg(long)]
    pub out: PathBuf,
    /// Optimiser steps (default: the preset's; 100 000 for `paper`).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Windows per batch (default: the preset's; 64 for `paper`).
    #[arg(long)]
    pub batch_size: Option<usize>,
    /// Peak learning rate (default 1e-4).
    #[arg(long)]
    pub lr: Option<f64>,
    /// Checkpoint every N steps (default: the preset's).
    #[arg(long)]
    pub checkpoint_every: Option<u64>,
    /// Seed of initialisation, sampling, crops, noise and dropout.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Train on the first N episodes only (the paper used the first 100 of 200).
    #[arg(long)]
    pub episodes: Option<usize>,
    /// Continue the run in --out from its latest checkpoint, exactly.
    #[arg(long)]
    pub resume: bool,
    /// Stop after N steps of this invocation (with a checkpoint); --resume continues.
    #[arg(long)]
    pub stop_after: Option<u64>,
    /// Keep only the checkpoints at multiples of N steps, and the newest (default, or 0: keep
    /// every checkpoint); a long run's disk stays bounded.
    #[arg(long, value_name = "N")]
    pub keep_every: Option<u64>,
    /// torchvision ResNet18 ImageNet weights as safetensors (scripts/convert-resnet18.py);
    /// random initialisation without it. Fits the `paper` preset's widths only.
    #[arg(long)]
    pub resnet18_weights: Option<PathBuf>,
    /// Let the action loss's gradient reach the crop position (the reference cannot).
    #[arg(long)]
    pub crop_gradient: bool,
    /// With --strip-length: run the gaze UNet once per distinct frame (BatchNorm statistics
    /// over frames, not window slots; faster, not identical to per-window training).
    #[arg(long)]
    pub unet_batch_over_frames: bool,
    /// Denoiser head: `linear` (the paper's output Linear) or `final-adaln` (DiT's final
    /// layer, fovea's first head). Default: the paper's for a new run, the recorded one with
    /// --resume.
    #[arg(long, value_parser = super::common::named::<DenoiserHead>())]
    pub head: Option<DenoiserHead>,
    /// The flow time's factor before the sinusoidal embedding (1: the reference's raw t;
    /// fovea's first model used 1000). Default: 1 for a new run, the recorded one with
    /// --resume.
    #[arg(long)]
    pub time_scale: Option<f64>,
    /// Whose arithmetic the model follows: `fovea` (its own) or `human-vision` (the original
    /// implementation's, so that `fovea policy export --format human-vision` gives a folder
    /// that computes what fovea computes). Default: fovea's for a new run, the recorded one
    /// with --resume.
    #[arg(long, value_parser = super::common::named::<fovea_policy::Numerics>())]
    pub numerics: Option<fovea_policy::Numerics>,
    /// Frames from the newest observation to the first action label (0: the reference's;
    /// 2 compensates the environment's 3-tick target ramp at the policy rate).
    #[arg(long, default_value_t = 0)]
    pub action_offset: usize,
    /// Windows per strip: batches of consecutive windows of one episode that share frames,
    /// each distinct frame encoded once (1: independent windows, the reference's sampling).
    #[arg(long, default_value_t = 1)]
    pub strip_length: usize,
    /// Fraction of the episodes (the last ones) held out for a validation loss (0: none).
    #[arg(long, default_value_t = 0.0)]
    pub validation_fraction: f64,
    /// Validation loss every N steps.
    #[arg(long, default_value_t = 1000)]
    pub validate_every: u64,
    /// Linear warm-up steps of the learning rate (default: the preset's, 500).
    #[arg(long)]
    pub warmup_steps: Option<u64>,
    /// `auto` (CUDA when present), `cpu` or `cuda`.
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// CPU threads for torch (default: all cores).
    #[arg(long)]
    pub threads: Option<i32>,
    /// No progress bar (logs a line per checkpoint instead).
    #[arg(long)]
    pub quiet: bool,
    /// Evaluate the checkpoints whose step is a multiple of N while training (into
    /// RUN/eval/STEP, as `fovea eval` does).
    #[arg(long)]
    pub eval_every: Option<u64>,
    /// Rollouts per task variant of those evaluations.
    #[arg(long, default_value_t = 10)]
    pub eval_episodes: usize,
    /// Task variants of those evaluations.
    #[arg(
        long = "eval-task-variants",
        alias = "eval-variants",
        value_delimiter = ',',
        value_parser = super::common::named::<fovea_sim::TaskVariant>(),
        default_value = "in-distribution,distractors,adverse"
    )]
    pub eval_task_variants: Vec<fovea_sim::TaskVariant>,
}

impl TrainArgs {
    /// The library's request these arguments describe.
    pub fn request(&self) -> Result<TrainRequest> {
        let mut r =
            TrainRequest::new(self.dataset.clone(), self.policy_variant, &self.preset, self.out.clone());
        r.steps = self.steps;
        r.batch_size = self.batch_size;
        r.lr = self.lr;
        r.checkpoint_every = self.checkpoint_every;
        r.warmup_steps = self.warmup_steps;
        r.seed = self.seed;
        r.episodes = self.episodes;
        r.resume = self.resume;
        r.stop_after = self.stop_after;
        r.keep_every = self.keep_every;
        r.resnet18_weights = self.resnet18_weights.clone();
        r.crop_gradient = self.crop_gradient;
        r.unet_batch_over_frames = self.unet_batch_over_frames;
        r.head = self.head;
        r.time_scale = self.time_scale;
        r.numerics = self.numerics;
        r.action_offset = self.action_offset;
        r.strip_length = self.strip_length;
        r.validation_fraction = self.validation_fraction;
        r.validate_every = self.validate_every;
        r.device = fovea_policy::parse_device(&self.device)?;
        Ok(r)
    }
}

/// Runs `fovea train`.
pub fn run(a: TrainArgs) -> Result<()> {
    let request = a.request()?;
    let variant = request.policy_variant;
    let device = request.device;
    let (mut policy, cfg) = request.configs()?;
    super::common::set_torch_threads(a.threads);
    let data = request.load_data(&mut policy)?;
    for warning in &data.warnings {
        eprintln!("warning: {warning}");
    }
    let (h, w) = policy.image_size;
    eprintln!(
        "frames: {} episodes, {} frames of {} at {w}×{h} ({} in {:.1} s)",
        data.dataset.episodes,
        data.dataset.frames,
        data.camera,
        if data.from_cache { "cache loaded" } else { "decoded" },
        data.load_s
    );

    let options = EvalOptions {
        task_variants: a.eval_task_variants.clone(),
        episodes: a.eval_episodes,
        device,
        ..Default::default()
    };
    let evaluations = a.eval_every.map(|every| CheckpointEvaluations::new(every, options)).transpose()?;
    let progress = TrainProgress::new(&variant.to_string(), &a.preset, device, &a.out, a.quiet);
    let mut eval_error = None;
    let summary = train::train(&a.out, &data.train_data(), policy, cfg, &request.options(), |e| {
        progress.event(&e);
        let (Event::Checkpoint(path), Some(evaluations), None) = (&e, &evaluations, &eval_error) else {
            return;
        };
        if let Some(plan) = evaluations.plan_for(path) {
            eval_error = progress.suspend(|| run_plan(&plan?)).err();
        }
    })?;
    progress.finish();
    if let Some(err) = eval_error {
        let why = "evaluating a checkpoint during training (the training itself finished)";
        return Err(anyhow::Error::new(err).context(why));
    }
    super::common::print_trained(&summary, &a.out);
    Ok(())
}
