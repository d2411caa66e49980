//! The policy's benchmark (`fovea policy bench`): training steps (and with `inference`, action
//! chunks) of a preset's model on random inputs, timed as medians; its JSON has the keys of
//! `bench/policy_torch.py`, the PyTorch baseline measured beside it. Sizes come from the robot
//! (state and action length) and the task (the environment state of `state+Nobs`).

use crate::config::{DenoiserHead, PolicyConfig, PolicyVariant, TrainConfig};
use crate::model::{BatchTensors, FrameEncoding, NormStats, Policy};
use crate::optim::{AdamW, AdamWConfig};
use crate::run::TrainError;
use crate::train::optimisation_step;
use crate::PolicyError;
use fovea_sim::bench::median;
use fovea_sim::robot::ACTION_DIM;
use fovea_sim::Task;
use serde_json::{json, Value};
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// The `observation.state` length: the robot's joint positions, one per actuator.
const STATE_DIM: i64 = ACTION_DIM as i64;

/// What one benchmark measures.
#[derive(Clone, Debug)]
pub struct PolicyBench {
    /// Preset: paper, cpu or tiny.
    pub preset: String,
    /// Policy variant.
    pub variant: PolicyVariant,
    /// The task whose environment state the `state+Nobs` variants see.
    pub task: Task,
    /// Batch size (default: the preset's).
    pub batch_size: Option<usize>,
    /// Measured steps, after one warm-up step.
    pub steps: usize,
    /// Also time `act` (one action chunk) at batch 1 and 10.
    pub inference: bool,
    /// Where to run.
    pub device: Device,
    /// Strips of N consecutive windows that share frames (`fovea train --strip-length N`).
    pub share_frames: usize,
    /// With `share_frames`: the gaze UNet once per distinct frame too.
    pub unet_batch_over_frames: bool,
    /// Denoiser head.
    pub head: DenoiserHead,
}

/// The (B, T) frame index of a batch of `strips` strips of `length` windows with `history`
/// observations, windows one observation apart: strip `s`, window `j`, slot `k` sees distinct
/// frame `s·(length + history − 1) + j + k`.
fn strip_frame_index(strips: i64, length: i64, history: i64) -> Vec<i64> {
    let per_strip = length + history - 1;
    (0..strips)
        .flat_map(|s| (0..length).flat_map(move |j| (0..history).map(move |k| s * per_strip + j + k)))
        .collect()
}

/// `fovea policy info`: the parameters of each of the paper's variants at `preset` with
/// `head`, a row per module (in data-flow order, those some variant has) and the total.
pub fn parameter_table(preset: &str, head: DenoiserHead) -> Result<String, PolicyError> {
    let mut columns = Vec::new();
    for name in PolicyVariant::PAPER {
        let cfg = PolicyConfig { head, ..PolicyConfig::preset(preset, PolicyVariant::parse(name)?)? };
        let p = Policy::new(cfg, &unit_stats(0), Device::Cpu)?;
        columns.push((name, p.parameter_breakdown(), p.parameter_count()));
    }
    let has = |m: &str| columns.iter().any(|c| c.1.iter().any(|(n, count)| *n == m && *count > 0));
    let modules: Vec<&str> = columns[0].1.iter().map(|(m, _)| *m).filter(|m| has(m)).collect();
    let mut table = format!("{:<22}", format!("{preset} preset"));
    for (name, _, _) in &columns {
        table += &format!(" {name:>16}");
    }
    for m in &modules {
        table += &format!("\n{m:<22}");
        for (_, breakdown, _) in &columns {
            match breakdown.iter().find(|(n, _)| n == m) {
                Some((_, count)) if *count > 0 => table += &format!(" {count:>16}"),
                _ => table += &format!(" {:>16}", "—"),
            }
        }
    }
    table += &format!("\n{:<22}", "total");
    for (_, _, total) in &columns {
        table += &format!(" {total:>16}");
    }
    Ok(table)
}

/// Statistics that leave inputs in [−1, 1] as they are: what a benchmark or a probe of an
/// untrained policy normalises with.
pub fn unit_stats(env_state_dim: usize) -> NormStats {
    NormStats {
        state_min: vec![-1.0; ACTION_DIM],
        state_max: vec![1.0; ACTION_DIM],
        action_min: vec![-1.0; ACTION_DIM],
        action_max: vec![1.0; ACTION_DIM],
        env_state_min: vec![-1.0; env_state_dim],
        env_state_max: vec![1.0; env_state_dim],
    }
}

fn sync(device: Device) {
    if let Device::Cuda(i) = device {
        tch::Cuda::synchronize(i as i64);
    }
}

fn median_ms(v: Vec<f64>) -> f64 {
    1000.0 * median(v)
}

impl PolicyBench {
    /// Runs the benchmark; its numbers as one JSON object (the keys `bench/policy_torch.py`
    /// prints too).
    pub fn run(&self) -> Result<Value, TrainError> {
        bench(self)
    }
}

fn bench(a: &PolicyBench) -> Result<Value, TrainError> {
    let device = a.device;
    let variant = a.variant;
    let mut cfg = PolicyConfig::preset(&a.preset, variant)?;
    cfg.unet_batch_over_frames = a.unet_batch_over_frames;
    cfg.head = a.head;
    if !variant.uses_images() {
        cfg.env_state_dim = a.task.env_state_names().len() as i64;
    }
    let train = TrainConfig::preset(&a.preset)?;
    let b = a.batch_size.unwrap_or(train.batch_size) as i64;
    tch::manual_seed(0);
    let policy = Policy::new(cfg.clone(), &unit_stats(cfg.env_state_dim as usize), device)?;
    let (h, w) = cfg.image_size;
    let t = cfg.variant.history as i64;
    let length = a.share_frames.max(1) as i64;
    if b % length != 0 {
        return Err(TrainError::Config(format!(
            "--batch-size {b} is not a whole number of strips of --share-frames {length}"
        )));
    }
    let index = strip_frame_index(b / length, length, t);
    let frames = index.iter().max().map_or(0, |m| m + 1);
    let batch = BatchTensors {
        frames: Tensor::randint(256, [frames, h, w, 3], (Kind::Uint8, device)),
        frame_index: Tensor::from_slice(&index).view([b, t]).to_device(device),
        states: Tensor::rand([b, t, STATE_DIM], (Kind::Float, device)) * 2.0 - 1.0,
        env_states: Tensor::rand([b, t, cfg.env_state_dim], (Kind::Float, device)) * 2.0 - 1.0,
        gaze: Some(Tensor::rand([b, t, 2], (Kind::Float, device)) * 2.0 - 1.0),
        actions: Tensor::rand([b, cfg.chunk, ACTION_DIM as i64], (Kind::Float, device)) * 2.0 - 1.0,
        action_pad: Tensor::zeros([b, cfg.chunk], (Kind::Bool, device)),
    };
    let mut opt = AdamW::new(&policy.vs, AdamWConfig::from(&train));
    let mut times = Vec::new();
    for i in 0..=a.steps {
        sync(device);
        let t0 = Instant::now();
        optimisation_step(&policy, &mut opt, &batch, None, 1e-4, &train)
            .map_err(|v| TrainError::Config(format!("non-finite loss {v}")))?;
        sync(device);
        if i > 0 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let step_ms = median_ms(times);
    let mut out = json!({
        "impl": "fovea",
        "preset": a.preset,
        "variant": variant.to_string(),
        "batch": b,
        "parameters": policy.parameter_count(),
        "device": format!("{device:?}").to_lowercase(),
        "threads": tch::get_num_threads(),
        "share_frames": length,
        "frames_encoded": frames,
        "step_ms": step_ms,
        "ms_per_step": step_ms,
        "ms_per_sample": step_ms / b as f64,
        "samples_per_s": 1000.0 * b as f64 / step_ms,
        "peak_rss_bytes": crate::memory::peak_rss_bytes(),
        "peak_rss_mib": crate::memory::peak_rss_bytes() as f64 / (1u64 << 20) as f64,
        "keeps_freed_memory": crate::memory::keeps_freed_memory(),
    });
    if device.is_cuda() {
        out["cuda_process_bytes"] = crate::memory::cuda_process_bytes().into();
    }
    if a.inference {
        for nb in [1i64, 10] {
            let images =
                batch.window_images().narrow(0, 0, 1).expand([nb, -1, -1, -1, -1], false).contiguous();
            let states = batch.states.narrow(0, 0, 1).expand([nb, -1, -1], false).contiguous();
            let env_states = batch.env_states.narrow(0, 0, 1).expand([nb, -1, -1], false).contiguous();
            let mut lat = Vec::new();
            for i in 0..6 {
                sync(device);
                let t0 = Instant::now();
                let _ = policy.act(&images, &states, Some(&env_states));
                sync(device);
                if i > 0 {
                    lat.push(t0.elapsed().as_secs_f64());
                }
            }
            out[format!("act_b{nb}_ms")] = median_ms(lat).into();
            if !cfg.variant.uses_images() {
                continue;
            }
            // A rollout's chunk with the frames' encodings kept: the newest frame of each
            // history encoded, the older T − 1 reused (what `fovea eval` does).
            let flat = images.view([nb * t, h, w, 3]);
            let cached = policy.encode_frames(&flat);
            let newest = Tensor::arange_start_step(t - 1, nb * t, t, (Kind::Int64, device));
            let noise = Tensor::randn([nb, cfg.chunk, cfg.action_dim], (Kind::Float, device));
            let mut lat = Vec::new();
            for i in 0..6 {
                sync(device);
                let t0 = Instant::now();
                let fresh = policy.encode_frames(&flat.index_select(0, &newest)); // (B) new frames
                let older: Vec<i64> = (0..nb).flat_map(|k| (0..t - 1).map(move |j| k * t + j)).collect();
                let older = cached.select(&Tensor::from_slice(&older));
                // Each history: its T − 1 cached rows, then the fresh one.
                let rows: Vec<FrameEncoding> = (0..nb)
                    .flat_map(|k| {
                        let old = older.select(&Tensor::arange_start(
                            k * (t - 1),
                            (k + 1) * (t - 1),
                            (Kind::Int64, device),
                        ));
                        let new = fresh.select(&Tensor::from_slice(&[k]));
                        [old, new]
                    })
                    .collect();
                let frames = FrameEncoding::cat(&rows.iter().collect::<Vec<_>>());
                let _ = policy.act_from_encoding(Some(&frames), &states, None, &noise);
                sync(device);
                if i > 0 {
                    lat.push(t0.elapsed().as_secs_f64());
                }
            }
            out[format!("act_cached_b{nb}_ms")] = median_ms(lat).into();
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    #[test]
    fn strip_frame_index_by_hand() {
        // 2 strips of 2 windows of 3 observations: 4 distinct frames per strip.
        assert_eq!(super::strip_frame_index(2, 2, 3), vec![0, 1, 2, 1, 2, 3, 4, 5, 6, 5, 6, 7]);
        assert_eq!(super::strip_frame_index(1, 3, 1), vec![0, 1, 2], "one frame per window");
    }
}
