//! Training runs: the loop, writing checkpoints, and exact resumption (the run folder's
//! records and loading checkpoints are [`crate::run`]).
//!
//! ```text
//! RUN/
//!   run.json                      policy + trainer configuration, dataset, parameter count
//!   metrics.jsonl                 one line per `log_every` steps
//!   summary.json                  steps, wall time, peak memory, device, CPU models (rewritten at each checkpoint)
//!   checkpoints/002000/           model.safetensors (live weights + normalisation buffers),
//!                                 ema.safetensors (same names), optimizer.safetensors,
//!                                 checkpoint.json (step, configs, elapsed time)
//!   checkpoints/latest            the newest checkpoint's folder name
//! ```
//!
//! A checkpoint is written into `checkpoints/.tmp-STEP` and renamed: a run killed at any point
//! leaves whole checkpoints only. Randomness is re-seeded from `(seed, step)` at every step
//! (noise, flow times, dropout, the training crop) and the sampler is replayed, so a resumed
//! run continues bit for bit where an uninterrupted one would be (on the CPU).

use crate::config::{PolicyConfig, TrainConfig};
pub use crate::load::load_policy;
use crate::machine::CpuSegment;
use crate::memory;
use crate::model::{BatchTensors, NormStats, Policy};
use crate::optim::{clip_grad_norm, cosine_lr, AdamW, AdamWConfig, Ema};
use crate::run::{file_err, read_json, write_json};
pub use crate::run::{
    latest_checkpoint, list_checkpoints, read_run_info, run_dir_of, CheckpointInfo, DatasetInfo, RunInfo,
    StepMetrics, Summary, TrainError, Weights, RUN_VERSION,
};
use fovea_data::windows::{Batch, FrameCache, Sampler, WindowSpec};
use rand::{Rng, SeedableRng};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tch::{Device, Tensor};

/// Progress reported to the caller (the CLI draws a bar from it).
pub enum Event<'a> {
    /// Training starts or resumes at `step` of `total`.
    Start {
        /// First step to run (0 for a new run).
        step: u64,
        /// Steps the run will reach.
        total: u64,
        /// Trainable parameters.
        parameters: i64,
    },
    /// A step finished (every step; `metrics` is filled for every one).
    Step(&'a StepMetrics),
    /// A checkpoint landed.
    Checkpoint(&'a Path),
}

/// How to run.
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// Continue the run in the folder from its latest checkpoint.
    pub resume: bool,
    /// Stop (with a checkpoint) after this many steps of this invocation.
    pub stop_after: Option<u64>,
    /// torchvision ResNet18 ImageNet weights (safetensors) for both ResNets of a new run.
    pub resnet18_weights: Option<PathBuf>,
    /// Device; `None` = CUDA if available.
    pub device: Option<Device>,
    /// Keep only the checkpoints at multiples of this many steps, and the newest: each new
    /// checkpoint removes the older ones that are neither (`None`: keep every checkpoint).
    /// Not part of the run's configuration: a resumption may choose otherwise.
    pub keep_every: Option<u64>,
}

/// Min–max statistics of state and action from a dataset's `meta/stats.json`.
pub fn norm_stats_from(
    stats: &std::collections::BTreeMap<String, fovea_data::stats::FeatureStats>,
    with_env_state: bool,
) -> Result<NormStats, TrainError> {
    let get = |key: &str| {
        stats
            .get(key)
            .map(|s| (s.min.iter().map(|&x| x as f32).collect(), s.max.iter().map(|&x| x as f32).collect()))
            .ok_or_else(|| {
                TrainError::Config(format!("the dataset's meta/stats.json has no '{key}' statistics"))
            })
    };
    let (state_min, state_max) = get(fovea_data::features::STATE)?;
    let (action_min, action_max) = get(fovea_data::features::ACTION)?;
    let (env_state_min, env_state_max) =
        if with_env_state { get(fovea_data::features::ENVIRONMENT_STATE)? } else { (vec![], vec![]) };
    Ok(NormStats { state_min, state_max, action_min, action_max, env_state_min, env_state_max })
}

impl BatchTensors {
    /// Moves a loader batch to `device`.
    pub fn from_batch(batch: &Batch, history: i64, chunk: i64, (h, w): (i64, i64), device: Device) -> Self {
        let b = batch.size as i64;
        BatchTensors {
            frames: Tensor::from_slice(&batch.images).view([batch.frames as i64, h, w, 3]).to_device(device),
            frame_index: Tensor::from_slice(&batch.frame_index).view([b, history]).to_device(device),
            states: Tensor::from_slice(&batch.states).view([b, history, -1]).to_device(device),
            env_states: Tensor::from_slice(&batch.env_states)
                .view([b, history, (batch.env_states.len() as i64) / (b * history).max(1)])
                .to_device(device),
            gaze: (!batch.gaze.is_empty())
                .then(|| Tensor::from_slice(&batch.gaze).view([b, history, 2]).to_device(device)),
            actions: Tensor::from_slice(&batch.actions).view([b, chunk, -1]).to_device(device),
            action_pad: Tensor::from_slice(&batch.action_pad).view([b, chunk]).to_device(device),
        }
    }
}

/// The seed of everything random at `step`.
fn step_seed(seed: u64, step: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(step.wrapping_mul(0xD1B5_4A32_D192_ED03)) >> 1
}

/// The windows a policy of `config` trains on.
pub fn window_spec(config: &PolicyConfig) -> WindowSpec {
    WindowSpec {
        history: config.variant.history,
        history_stride: config.frame_stride,
        chunk: config.chunk as usize,
        action_stride: config.frame_stride,
        action_offset: config.action_offset,
    }
}

/// What a run trains on.
pub struct TrainData<'a> {
    /// The frames, at the policy's `image_size`.
    pub cache: &'a FrameCache,
    /// Where they came from (recorded in `run.json`).
    pub dataset: DatasetInfo,
    /// State and action statistics for the min–max normalisation.
    pub stats: NormStats,
}

/// The fields in which two configurations differ, as `name: recorded → asked`.
fn differing_fields<T: Serialize>(recorded: &T, asked: &T) -> Vec<String> {
    let (serde_json::Value::Object(a), serde_json::Value::Object(b)) =
        (serde_json::to_value(recorded).unwrap_or_default(), serde_json::to_value(asked).unwrap_or_default())
    else {
        return vec![];
    };
    a.iter().filter(|(k, v)| b.get(*k) != Some(v)).map(|(k, v)| format!("{k}: {v} → {}", b[k])).collect()
}

/// Trains (or resumes) the run in `run_dir`.
pub fn train(
    run_dir: &Path,
    data: &TrainData<'_>,
    policy_cfg: PolicyConfig,
    mut train_cfg: TrainConfig,
    options: &TrainOptions,
    mut on_event: impl FnMut(Event<'_>),
) -> Result<Summary, TrainError> {
    let TrainData { cache, dataset, stats } = data;
    let device = options.device.unwrap_or_else(Device::cuda_if_available);
    policy_cfg.validate()?;
    let (h, w) = policy_cfg.image_size;
    if cache.image_size != (w as u32, h as u32) {
        return Err(TrainError::Config(format!(
            "frames are cached at {}×{} but the policy wants {h}×{w}",
            cache.image_size.1, cache.image_size.0
        )));
    }
    if cache.is_empty() {
        return Err(TrainError::Config("the dataset has no frames: collect episodes first".into()));
    }
    if policy_cfg.env_state_dim != cache.env_state_dim as i64 && !policy_cfg.variant.uses_images() {
        return Err(TrainError::Config(format!(
            "variant {} sees {} environment-state values but the dataset has {}",
            policy_cfg.variant, policy_cfg.env_state_dim, cache.env_state_dim
        )));
    }
    if policy_cfg.variant.uses_gaze() && (!dataset.has_gaze || cache.gaze.is_none()) {
        return Err(TrainError::Config(format!(
            "variant {} learns gaze but the dataset has no left_eye feature: collect with gaze, or train 1obs/8obs",
            policy_cfg.variant
        )));
    }
    if train_cfg.batch_size == 0 || train_cfg.steps == 0 {
        return Err(TrainError::Config("batch size and steps must be at least 1".into()));
    }
    let strip = train_cfg.strip_length.max(1);
    if !train_cfg.batch_size.is_multiple_of(strip) {
        return Err(TrainError::Config(format!(
            "batch size {} is not a whole number of strips of {strip} windows: choose a batch size divisible by --strip-length",
            train_cfg.batch_size
        )));
    }

    // The run folder: new, or resumed with the same model.
    let run_json = run_dir.join("run.json");
    let mut resume_from = None;
    if run_json.is_file() {
        let existing: RunInfo = read_json(&run_json)?;
        if !options.resume {
            return Err(TrainError::Config(format!(
                "{} already holds a run: pass --resume to continue it, or choose another --out",
                run_dir.display()
            )));
        }
        if existing.policy != policy_cfg {
            return Err(TrainError::Config(format!(
                "{} was trained as {} with preset {}; resume it with the same model (asked: {} / {}; differing: {})",
                run_dir.display(),
                existing.policy.variant,
                existing.policy.preset,
                policy_cfg.variant,
                policy_cfg.preset,
                differing_fields(&existing.policy, &policy_cfg).join(", ")
            )));
        }
        let requested_steps = train_cfg.steps;
        train_cfg = TrainConfig { steps: requested_steps, ..existing.train };
        resume_from = latest_checkpoint(run_dir);
    } else if options.resume {
        return Err(TrainError::Config(format!("--resume: {} holds no run to resume", run_dir.display())));
    }
    std::fs::create_dir_all(run_dir.join("checkpoints")).map_err(|e| file_err(run_dir, e))?;
    // Leftovers of a checkpoint interrupted mid-write.
    if let Ok(entries) = std::fs::read_dir(run_dir.join("checkpoints")) {
        for e in entries.flatten() {
            if e.file_name().to_string_lossy().starts_with(".tmp-") {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }

    let baseline_rss = memory::current_rss_bytes();
    tch::manual_seed(train_cfg.seed as i64);
    let mut policy = Policy::new(policy_cfg.clone(), stats, device)?;
    if resume_from.is_none() {
        if let Some(file) = &options.resnet18_weights {
            for prefix in ["encoder", "gaze_unet.encoder"] {
                if prefix == "encoder" || policy_cfg.variant.uses_gaze() {
                    crate::resnet::load_torchvision_weights(&policy.vs, prefix, file)?;
                }
            }
        }
    }
    let mut opt = AdamW::new(&policy.vs, AdamWConfig::from(&train_cfg));
    let mut ema = Ema::new(&policy.vs, train_cfg.ema_decay);
    let mut step = 0;
    let mut elapsed_before = 0.0;
    let mut paused_before = 0.0;
    let mut cpus_before = vec![];
    let mut peak_before = 0;
    if let Some(dir) = &resume_from {
        let info: CheckpointInfo = read_json(&dir.join("checkpoint.json"))?;
        let model = dir.join("model.safetensors");
        policy.vs.load(&model).map_err(|e| file_err(&model, e))?;
        opt.load(&dir.join("optimizer.safetensors"))?;
        ema.load(&dir.join("ema.safetensors"))?;
        step = info.step;
        elapsed_before = info.elapsed_s;
        paused_before = info.paused_s;
        cpus_before = info.cpus;
        peak_before = info.peak_memory_bytes;
        truncate_metrics(&run_dir.join("metrics.jsonl"), step)?;
    } else {
        let _ = std::fs::remove_file(run_dir.join("metrics.jsonl"));
    }
    let parameters = policy.parameter_count();
    write_json(
        &run_json,
        &RunInfo {
            version: RUN_VERSION,
            policy: policy_cfg.clone(),
            train: train_cfg.clone(),
            dataset: (*dataset).clone(),
            parameters,
        },
    )?;
    if step >= train_cfg.steps {
        on_event(Event::Start { step, total: train_cfg.steps, parameters });
        let time = RunTime { wall_s: elapsed_before, paused_s: paused_before, cpus: &cpus_before };
        return summary_of(run_dir, &policy, step, time, peak_before, baseline_rss);
    }

    let spec = window_spec(&policy_cfg);
    let (train_episodes, validation_episodes) =
        fovea_data::windows::split_episodes(cache.episodes.len(), train_cfg.validation_fraction);
    let validation = validation_batches(cache, &spec, &validation_episodes, &train_cfg, (h, w), device);
    let mut sampler = Sampler::over(cache, &train_episodes, train_cfg.seed);
    for _ in 0..step {
        step_picks(&mut sampler, cache, &train_cfg, spec.history_stride);
    }
    let mut batch = Batch::default();
    let mut metrics_file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(run_dir.join("metrics.jsonl"))
        .map_err(|e| file_err(&run_dir.join("metrics.jsonl"), e))?;
    let (ch, cw) = policy_cfg.train_crop;
    // Stops by SIGTSTP (a build paused beside the run) are counted and left out of the
    // training time.
    crate::pause::count_stops();
    let stopped_at_start = crate::pause::stopped_s();
    let start = Instant::now();
    let cpus = crate::machine::with_segment(
        cpus_before,
        step,
        crate::machine::cpu_model(),
        crate::machine::kernel_isa(),
    );
    let run_time = || RunTime {
        cpus: &cpus,
        wall_s: elapsed_before + start.elapsed().as_secs_f64(),
        paused_s: paused_before + crate::pause::stopped_s() - stopped_at_start,
    };
    let mut window_start = (Instant::now(), step);
    let stop_at = options.stop_after.map_or(train_cfg.steps, |n| (step + n).min(train_cfg.steps));
    let mut peak = peak_before;
    let profile_steps = std::env::var_os("FOVEA_PROFILE_STEPS").is_some();
    on_event(Event::Start { step, total: train_cfg.steps, parameters });
    while step < stop_at {
        let seed = step_seed(train_cfg.seed, step);
        tch::manual_seed(seed as i64);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let offset = (rng.gen_range(0..=h - ch), rng.gen_range(0..=w - cw));
        let t_data = Instant::now();
        let picks = step_picks(&mut sampler, cache, &train_cfg, spec.history_stride);
        cache.fill_batch(&spec, &picks, &mut batch);
        let tensors =
            BatchTensors::from_batch(&batch, spec.history as i64, spec.chunk as i64, (h, w), device);
        let data_s = t_data.elapsed().as_secs_f64();
        let t_step = Instant::now();

        let lr = cosine_lr(step, train_cfg.lr, train_cfg.warmup_steps, train_cfg.steps);
        let done = optimisation_step(&policy, &mut opt, &tensors, Some(offset), lr, &train_cfg)
            .map_err(|value| TrainError::NonFinite { step: step + 1, value })?;
        step += 1;
        let step_s = t_step.elapsed().as_secs_f64();
        let t_ema = Instant::now();
        ema.update(step);
        // A per-step breakdown on stderr for diagnosing throughput (docs/policy.md).
        if profile_steps {
            eprintln!(
                "step {step}: data {:.1} ms, optimisation {:.1} ms, ema {:.1} ms",
                data_s * 1e3,
                step_s * 1e3,
                t_ema.elapsed().as_secs_f64() * 1e3
            );
        }

        let time = run_time();
        let elapsed_s = time.wall_s;
        let window_s = window_start.0.elapsed().as_secs_f64();
        let mut m = StepMetrics {
            step,
            loss: done.loss,
            flow_loss: done.flow_loss,
            gaze_loss: done.gaze_loss,
            grad_norm: done.grad_norm,
            lr,
            steps_per_s: (step - window_start.1) as f64 / window_s.max(1e-9),
            elapsed_s,
            val_loss: None,
            val_flow_loss: None,
        };
        let logged = step.is_multiple_of(train_cfg.log_every.max(1)) || step == stop_at;
        if logged
            && !validation.is_empty()
            && (step.is_multiple_of(train_cfg.validate_every.max(1)) || step == stop_at)
        {
            let (total, flow) = mean_validation_loss(&policy, &validation, train_cfg.mask_padded_actions);
            (m.val_loss, m.val_flow_loss) = (Some(total), Some(flow));
        }
        if logged {
            use std::io::Write;
            let line = serde_json::to_string(&m).expect("serialisable") + "\n";
            metrics_file
                .write_all(line.as_bytes())
                .map_err(|e| file_err(&run_dir.join("metrics.jsonl"), e))?;
            peak = peak.max(memory::peak_bytes(device));
            window_start = (Instant::now(), step);
        }
        on_event(Event::Step(&m));
        if step.is_multiple_of(train_cfg.checkpoint_every.max(1)) || step == stop_at {
            peak = peak.max(memory::peak_bytes(device));
            let dir = save_checkpoint(run_dir, step, &policy, &opt, &ema, &train_cfg, time, peak)?;
            if let Some(every) = options.keep_every {
                keep_every_checkpoint(run_dir, step, every)?;
            }
            summary_of(run_dir, &policy, step, time, peak, baseline_rss)?;
            on_event(Event::Checkpoint(&dir));
        }
    }
    summary_of(run_dir, &policy, step, run_time(), peak, baseline_rss)
}

/// A run's time so far, over all resumptions, and the CPU models it ran on.
#[derive(Clone, Copy, Debug)]
struct RunTime<'a> {
    /// Wall time, seconds.
    wall_s: f64,
    /// Of it, stopped by `SIGTSTP`, seconds.
    paused_s: f64,
    /// From which step on which CPU model.
    cpus: &'a [CpuSegment],
}

/// The anchors of one step's batch: `batch_size / strip_length` sampled anchors, each
/// extended to a strip of windows `stride` frames apart.
fn step_picks(
    sampler: &mut Sampler,
    cache: &FrameCache,
    cfg: &TrainConfig,
    stride: usize,
) -> Vec<(usize, usize)> {
    let length = cfg.strip_length.max(1);
    sampler
        .next_batch(cfg.batch_size / length)
        .into_iter()
        .flat_map(|(episode, anchor)| cache.strip(episode, anchor, length, stride))
        .collect()
}

/// Windows of the validation episodes evaluated at each validation: at most 128 anchors evenly
/// spaced over them, in batches of the training batch size.
fn validation_batches(
    cache: &FrameCache,
    spec: &WindowSpec,
    episodes: &[usize],
    cfg: &TrainConfig,
    size: (i64, i64),
    device: Device,
) -> Vec<BatchTensors> {
    let anchors = cache.anchors_of(episodes);
    if anchors.is_empty() {
        return vec![];
    }
    let every = anchors.len().div_ceil(128);
    let picked: Vec<(usize, usize)> = anchors.into_iter().step_by(every).collect();
    let mut batch = Batch::default();
    picked
        .chunks(cfg.batch_size.max(1))
        .map(|picks| {
            cache.fill_batch(spec, picks, &mut batch);
            BatchTensors::from_batch(&batch, spec.history as i64, spec.chunk as i64, size, device)
        })
        .collect()
}

/// (total, flow) loss over the validation batches, weighted by windows; the noise and flow
/// times are the same at every validation (seeded per batch), so the curve shows the model.
fn mean_validation_loss(policy: &Policy, batches: &[BatchTensors], mask_padded_actions: bool) -> (f64, f64) {
    let (mut total, mut flow, mut n) = (0.0, 0.0, 0.0);
    for (i, b) in batches.iter().enumerate() {
        tch::manual_seed(0x5EED_0000 + i as i64);
        let l = policy.validation_loss(b, mask_padded_actions);
        let k = b.states.size()[0] as f64;
        total += l.total.double_value(&[]) * k;
        flow += l.flow.double_value(&[]) * k;
        n += k;
    }
    (total / n, flow / n)
}

/// What one optimisation step measured.
#[derive(Clone, Copy, Debug)]
pub struct StepDone {
    /// Total loss.
    pub loss: f64,
    /// Flow term.
    pub flow_loss: f64,
    /// Gaze term.
    pub gaze_loss: f64,
    /// Gradient norm before clipping.
    pub grad_norm: f64,
}

/// One optimisation step: loss, backward, gradient clip, AdamW at `lr`. A non-finite loss or
/// gradient norm returns it as the error, before any weight changes.
pub fn optimisation_step(
    policy: &Policy,
    opt: &mut AdamW,
    batch: &BatchTensors,
    offset: crate::model::CropOffset,
    lr: f64,
    cfg: &TrainConfig,
) -> Result<StepDone, f64> {
    let losses = policy.loss(batch, offset, cfg.mask_padded_actions);
    let loss = losses.total.double_value(&[]);
    if !loss.is_finite() {
        return Err(loss);
    }
    let mut grads = opt.gradients(&losses.total);
    let grad_norm = clip_grad_norm(&mut grads, cfg.grad_clip);
    if !grad_norm.is_finite() {
        return Err(grad_norm);
    }
    opt.step(&grads, lr);
    Ok(StepDone {
        loss,
        flow_loss: losses.flow.double_value(&[]),
        gaze_loss: losses.gaze.double_value(&[]),
        grad_norm,
    })
}

fn summary_of(
    run_dir: &Path,
    policy: &Policy,
    steps: u64,
    time: RunTime<'_>,
    peak: u64,
    baseline_rss: u64,
) -> Result<Summary, TrainError> {
    let device = policy.device();
    let s = Summary {
        steps,
        wall_time_s: time.wall_s,
        paused_s: time.paused_s,
        training_time_s: time.wall_s - time.paused_s,
        steps_per_s: steps as f64 / (time.wall_s - time.paused_s).max(1e-9),
        cpus: time.cpus.to_vec(),
        peak_memory_bytes: peak.max(memory::peak_bytes(device)),
        memory_kind: if device.is_cuda() { "cuda-process".into() } else { "cpu-rss".into() },
        baseline_rss_bytes: baseline_rss,
        device: match device {
            Device::Cuda(i) => format!("cuda:{i}"),
            _ => "cpu".into(),
        },
        parameters: policy.parameter_count(),
        keeps_freed_memory: memory::keeps_freed_memory(),
    };
    write_json(&run_dir.join("summary.json"), &s)?;
    Ok(s)
}

/// Keeps only the metric lines up to `step` (a resumed run rewrites what came after).
fn truncate_metrics(path: &Path, step: u64) -> Result<(), TrainError> {
    let Ok(text) = std::fs::read_to_string(path) else { return Ok(()) };
    let kept: String = text
        .lines()
        .filter(|l| serde_json::from_str::<StepMetrics>(l).is_ok_and(|m| m.step <= step))
        .map(|l| format!("{l}\n"))
        .collect();
    fovea_sim::image::write_atomic(path, kept.as_bytes()).map_err(|e| file_err(path, e))
}

/// A run's whole checkpoints with their steps, ascending.
fn checkpoints_by_step(run_dir: &Path) -> Vec<(u64, PathBuf)> {
    list_checkpoints(run_dir)
        .into_iter()
        .filter_map(|p| Some((p.file_name()?.to_str()?.parse().ok()?, p)))
        .collect()
}

/// Of the checkpoints at `steps`, those that `keep_every` lets go once the checkpoint of
/// `newest` has landed: every older one not at a multiple of `keep_every` (0 keeps all).
/// Newer ones (of an earlier invocation that went further) are never removed.
fn checkpoints_to_remove(steps: &[u64], newest: u64, keep_every: u64) -> Vec<u64> {
    if keep_every == 0 {
        return vec![];
    }
    steps.iter().copied().filter(|&s| s < newest && !s.is_multiple_of(keep_every)).collect()
}

/// Removes the checkpoints that `--keep-every` lets go once `newest` has landed, each by a
/// rename first, so that a checkpoint is either whole or gone (a `.tmp-` leftover is cleared
/// at the next start).
fn keep_every_checkpoint(run_dir: &Path, newest: u64, keep_every: u64) -> Result<(), TrainError> {
    let found = checkpoints_by_step(run_dir);
    let steps: Vec<u64> = found.iter().map(|(s, _)| *s).collect();
    let remove = checkpoints_to_remove(&steps, newest, keep_every);
    for (step, from) in found.iter().filter(|(s, _)| remove.contains(s)) {
        let to = run_dir.join("checkpoints").join(format!(".tmp-removed-{step}"));
        std::fs::rename(from, &to).map_err(|e| file_err(from, e))?;
        std::fs::remove_dir_all(&to).map_err(|e| file_err(&to, e))?;
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn save_checkpoint(
    run_dir: &Path,
    step: u64,
    policy: &Policy,
    opt: &AdamW,
    ema: &Ema,
    train_cfg: &TrainConfig,
    time: RunTime<'_>,
    peak: u64,
) -> Result<PathBuf, TrainError> {
    let dir = run_dir.join("checkpoints");
    let name = format!("{step:06}");
    let tmp = dir.join(format!(".tmp-{name}"));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| file_err(&tmp, e))?;
    let model = tmp.join("model.safetensors");
    policy.vs.save(&model).map_err(|e| file_err(&model, e))?;
    ema.save(&tmp.join("ema.safetensors"))?;
    opt.save(&tmp.join("optimizer.safetensors"))?;
    let info = CheckpointInfo {
        version: RUN_VERSION,
        step,
        policy: policy.config.clone(),
        train: train_cfg.clone(),
        elapsed_s: time.wall_s,
        paused_s: time.paused_s,
        cpus: time.cpus.to_vec(),
        peak_memory_bytes: peak,
    };
    write_json(&tmp.join("checkpoint.json"), &info)?;
    let target = dir.join(&name);
    let _ = std::fs::remove_dir_all(&target);
    std::fs::rename(&tmp, &target).map_err(|e| file_err(&target, e))?;
    fovea_sim::image::write_atomic(&dir.join("latest"), name.as_bytes()).map_err(|e| file_err(&dir, e))?;
    Ok(target)
}

/// Mean of a loss over `repeats` draws of noise and flow time, evaluation mode off (as in
/// training) but with fixed seeds: a low-variance probe for tests and diagnostics.
pub fn probe_loss(policy: &Policy, batch: &BatchTensors, repeats: usize, seed: i64) -> f64 {
    tch::no_grad(|| {
        (0..repeats)
            .map(|i| {
                tch::manual_seed(seed + i as i64);
                policy.loss(batch, None, false).total.double_value(&[])
            })
            .sum::<f64>()
            / repeats as f64
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keep_every_lets_go_of_all_but_its_multiples_and_the_newest() {
        let steps = [1000, 2000, 5000, 6000, 7000];
        assert_eq!(checkpoints_to_remove(&steps, 7000, 5000), [1000, 2000, 6000]);
        assert_eq!(checkpoints_to_remove(&steps, 7000, 1000), Vec::<u64>::new());
        assert_eq!(
            checkpoints_to_remove(&[4000, 7500], 7500, 5000),
            [4000],
            "a stop-after checkpoint stays newest"
        );
        assert_eq!(checkpoints_to_remove(&steps, 7000, 0), Vec::<u64>::new(), "0 keeps all");
        assert_eq!(checkpoints_to_remove(&steps, 5000, 5000), [1000, 2000], "newer ones stay");
    }
}
