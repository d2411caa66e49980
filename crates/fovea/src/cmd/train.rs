//! `fovea train`: trains one policy variant on a dataset into a run folder (SPEC §5).

use anyhow::{bail, Context, Result};
use clap::Args;
use fovea_data::reader::Dataset;
use fovea_data::windows::{default_cache_dir, FrameCache};
use fovea_policy::train::{self, DatasetInfo, Event, TrainData, TrainOptions};
use fovea_policy::{PolicyConfig, TrainConfig, Variant};
use fovea_sim::Camera;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `fovea train`.
#[derive(Args, Clone, Debug)]
pub struct TrainArgs {
    /// The LeRobot dataset (zed_cam_left images; gaze for crop variants).
    #[arg(long)]
    pub dataset: PathBuf,
    /// Ablation variant: 1obs, 8obs, crop+1obs, crop+8obs, downscaled+1obs, downscaled+8obs.
    #[arg(long, default_value = "crop+8obs")]
    pub variant: String,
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
    #[arg(long)]
    pub head: Option<String>,
    /// The flow time's factor before the sinusoidal embedding (1: the reference's raw t;
    /// fovea's first model used 1000). Default: 1 for a new run, the recorded one with
    /// --resume.
    #[arg(long)]
    pub time_scale: Option<f64>,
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
    #[arg(long, default_value = "in-distribution,distractors,adverse")]
    pub eval_variants: String,
}

impl TrainArgs {
    /// A `cpu`-preset run of `variant` on `dataset` (used by the demo and the ablation).
    pub fn new(dataset: PathBuf, variant: &str, preset: &str, out: PathBuf) -> Self {
        TrainArgs {
            dataset,
            variant: variant.into(),
            preset: preset.into(),
            out,
            steps: None,
            batch_size: None,
            lr: None,
            checkpoint_every: None,
            seed: 0,
            episodes: None,
            resume: false,
            stop_after: None,
            resnet18_weights: None,
            crop_gradient: false,
            unet_batch_over_frames: false,
            head: None,
            time_scale: None,
            action_offset: 0,
            strip_length: 1,
            validation_fraction: 0.0,
            validate_every: 1000,
            warmup_steps: None,
            device: "auto".into(),
            threads: None,
            quiet: false,
            eval_every: None,
            eval_episodes: 10,
            eval_variants: "in-distribution,distractors,adverse".into(),
        }
    }
}

/// Runs `fovea train`.
pub fn run(a: TrainArgs) -> Result<()> {
    let variant = Variant::parse(&a.variant)?;
    let mut policy = PolicyConfig::preset(&a.preset, variant)?;
    policy.crop_gradient = a.crop_gradient;
    policy.action_offset = a.action_offset;
    policy.unet_batch_over_frames = a.unet_batch_over_frames;
    // A resumed run keeps its recorded head unless asked otherwise (runs written before the
    // head was recorded have fovea's first one).
    let recorded =
        if a.resume { fovea_policy::train::read_run_info(&a.out).ok().map(|i| i.policy) } else { None };
    if let Some(r) = &recorded {
        policy.head = r.head;
        policy.time_scale = r.time_scale;
    }
    if let Some(h) = &a.head {
        policy.head = fovea_policy::DenoiserHead::parse(h)?;
    }
    if let Some(t) = a.time_scale {
        policy.time_scale = t;
    }
    let preset_train = TrainConfig::preset(&a.preset)?;
    let mut cfg = TrainConfig {
        steps: a.steps.unwrap_or(preset_train.steps),
        batch_size: a.batch_size.unwrap_or(preset_train.batch_size),
        lr: a.lr.unwrap_or(preset_train.lr),
        checkpoint_every: a.checkpoint_every.unwrap_or(preset_train.checkpoint_every),
        seed: a.seed,
        strip_length: a.strip_length,
        validation_fraction: a.validation_fraction,
        validate_every: a.validate_every,
        warmup_steps: a.warmup_steps.unwrap_or(preset_train.warmup_steps),
        ..preset_train
    };
    cfg.log_every = cfg.log_every.min(cfg.checkpoint_every).max(1);
    let device = fovea_policy::parse_device(&a.device)?;
    if let Some(n) = a.threads {
        tch::set_num_threads(n);
    }

    let dataset = Dataset::open(&a.dataset)
        .with_context(|| format!("opening the training dataset {}", a.dataset.display()))?;
    if let Some(warning) = fovea_sim::scene_version_mismatch("the dataset", dataset.scene_version()) {
        eprintln!("warning: {warning}");
    }
    let camera: Camera = policy.camera.parse()?;
    let (h, w) = policy.image_size;
    let t = std::time::Instant::now();
    let (mut cache, loaded) =
        FrameCache::load_or_build(&dataset, camera, (w as u32, h as u32), &default_cache_dir())?;
    if let Some(n) = a.episodes {
        if n == 0 || n > cache.episodes.len() {
            bail!("--episodes {n}: the dataset has {} episodes", cache.episodes.len());
        }
        cache.episodes.truncate(n);
    }
    let frames: usize = cache.episodes.iter().map(|e| e.1).sum();
    eprintln!(
        "frames: {} episodes, {frames} frames of {camera} at {w}×{h} ({} in {:.1} s)",
        cache.episodes.len(),
        if loaded { "cache loaded" } else { "decoded" },
        t.elapsed().as_secs_f64()
    );
    if !variant.uses_images() {
        policy.env_state_dim = cache.env_state_dim as i64;
    }
    let stats = train::norm_stats_from(&dataset.stats()?, !variant.uses_images())?;
    let data = TrainData {
        cache: &cache,
        dataset: DatasetInfo {
            path: a.dataset.display().to_string(),
            episodes: cache.episodes.len(),
            frames,
            has_gaze: dataset.has_feature("left_eye"),
            scene_version: dataset.scene_version().map(String::from),
            task: dataset.task().map(String::from),
            image_size: dataset.spec().image_size,
        },
        stats,
    };
    let options = TrainOptions {
        resume: a.resume,
        stop_after: a.stop_after,
        resnet18_weights: a.resnet18_weights.clone(),
        device: Some(device),
    };

    // Without a terminal (a log file, a batch job) the bar is replaced by a line every
    // `log_lines_every` steps with rate and ETA.
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let log_lines_every = (cfg.steps / 100).clamp(10, 500);
    let bar = if a.quiet || !tty { ProgressBar::hidden() } else { ProgressBar::new(cfg.steps) };
    bar.set_style(
        ProgressStyle::with_template("{prefix:>8} [{bar:30}] {pos}/{len} steps  {msg}  eta {eta}")?
            .progress_chars("=> "),
    );
    bar.set_prefix(variant.to_string());
    if a.eval_every == Some(0) {
        bail!("--eval-every must be at least 1 step");
    }
    let mut eval_error = None;
    let summary = train::train(&a.out, &data, policy, cfg, &options, |e| match e {
        Event::Start { step, total, parameters } => {
            bar.set_length(total);
            bar.set_position(step);
            bar.reset_eta();
            let line = format!(
                "{} {variant} ({}, {:.1} M parameters) on {device:?} at step {step} of {total} → {}",
                if step == 0 { "training" } else { "resuming" },
                a.preset,
                parameters as f64 / 1e6,
                a.out.display()
            );
            if a.quiet || !tty {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
        }
        Event::Step(m) => {
            if !tty && !a.quiet && (m.step.is_multiple_of(log_lines_every) || m.val_loss.is_some()) {
                let left = bar.length().unwrap_or(m.step).saturating_sub(m.step);
                eprintln!(
                    "step {}/{}  loss {:.4} (flow {:.4} gaze {:.4}){}  lr {:.1e}  {:.2} steps/s  eta {}",
                    m.step,
                    bar.length().unwrap_or(0),
                    m.loss,
                    m.flow_loss,
                    m.gaze_loss,
                    m.val_loss.map_or(String::new(), |v| format!("  val {v:.4}")),
                    m.lr,
                    m.steps_per_s,
                    indicatif::HumanDuration(std::time::Duration::from_secs_f64(
                        left as f64 / m.steps_per_s.max(1e-9)
                    ))
                );
            }
            bar.set_position(m.step);
            bar.set_message(format!(
                "loss {:.4} (flow {:.4} gaze {:.4})  lr {:.1e}  {:.2} steps/s",
                m.loss, m.flow_loss, m.gaze_loss, m.lr, m.steps_per_s
            ));
        }
        Event::Checkpoint(path) => {
            if a.quiet || !tty {
                eprintln!("checkpoint {}", path.display());
            }
            let step: u64 = path.file_name().and_then(|n| n.to_str()?.parse().ok()).unwrap_or(0);
            if let (Some(every), None) = (a.eval_every, &eval_error) {
                if step.is_multiple_of(every) {
                    let mut e =
                        super::eval::EvalArgs::new(path.to_path_buf(), &a.eval_variants, a.eval_episodes);
                    e.device = a.device.clone();
                    if let Err(err) = bar.suspend(|| super::eval::run(e)) {
                        eval_error = Some(err);
                    }
                }
            }
        }
    })?;
    bar.finish();
    if let Some(err) = eval_error {
        return Err(err.context("evaluating a checkpoint during training (the training itself finished)"));
    }
    println!(
        "trained {} steps in {:.0} s ({:.2} steps/s) on {}; peak memory {:.2} GiB ({}); run: {}",
        summary.steps,
        summary.wall_time_s,
        summary.steps_per_s,
        summary.device,
        summary.peak_memory_bytes as f64 / (1u64 << 30) as f64,
        summary.memory_kind,
        a.out.display()
    );
    Ok(())
}
