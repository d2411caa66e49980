//! `fovea policy`: sizes of the variants, the training-step / inference benchmark (the Rust
//! half of bench/run_policy_bench.sh; bench/policy_torch.py is the PyTorch half), and the
//! export of a checkpoint as one publishable weights file.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use fovea_policy::model::{BatchTensors, FrameEncoding, NormStats, Policy};
use fovea_policy::optim::{AdamW, AdamWConfig};
use fovea_policy::train::{optimisation_step, Weights};
use fovea_policy::weights_file;
use fovea_policy::{PolicyConfig, PolicyVariant, TrainConfig};
use std::path::PathBuf;
use std::time::Instant;
use tch::{Device, Kind, Tensor};

/// `fovea policy ...`
#[derive(Subcommand)]
pub enum PolicyCommand {
    /// Parameters of every variant at a preset, per module (gaze UNet, image encoder, state
    /// MLP, condition projection, time embedding, DiT blocks, head) and in total.
    Info {
        /// Preset: paper, cpu or tiny.
        #[arg(long, default_value = "paper")]
        preset: String,
        /// Denoiser head: linear (the paper's) or final-adaln.
        #[arg(long, default_value = "linear")]
        head: String,
    },
    /// Times training steps (forward, backward, clip, AdamW) on random data; prints one JSON line.
    Bench(BenchArgs),
    /// One checkpoint's weights as a single safetensors file with its configuration in the
    /// metadata, for publishing: `fovea eval --checkpoint FILE` runs it. With `--format
    /// human-vision`: as the original implementation's `pretrained_model` folder instead.
    Export(ExportArgs),
    /// The original implementation's policy (human-vision's LeRobot fork, type `flare`: a
    /// `pretrained_model` folder of config.json and model.safetensors) as a fovea weights file
    /// with human-vision numerics: `fovea eval --checkpoint FILE` runs it.
    Import(ImportArgs),
    /// One network call on inputs from a safetensors file named as LeRobot names them
    /// (`observation.images.CAMERA` (B, T, 3, H, W) in [0, 1], `observation.state` (B, T, S)
    /// raw, `noise` (B, K, A)), writing `action` (B, K, A) and, for gaze variants, `gaze`
    /// (B, T, 1, 2): how fovea is compared with another implementation number for number.
    Predict(PredictArgs),
    /// Whether a sample's numbers depend on the batch it is computed in, stage by stage of
    /// inference (gaze UNet, crop, encoder, transformer): samples alone against the same
    /// samples in larger batches, and alone at two torch thread counts. What `fovea eval
    /// --batching per-rollout` rests on (docs/eval.md § Reproducibility).
    Invariance(InvarianceArgs),
}

/// Arguments of `fovea policy invariance`.
#[derive(Args)]
pub struct InvarianceArgs {
    /// A checkpoint folder, a run folder (its latest checkpoint) or a weights file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// Batch sizes (observation histories) to compare with batch 1, comma-separated.
    #[arg(long, default_value = "2,3,10")]
    batches: String,
    /// Two torch thread counts to compare samples computed alone at, `A,B`.
    #[arg(long, default_value = "1,2")]
    threads: String,
    /// Seed of the probe inputs.
    #[arg(long, default_value_t = 0)]
    seed: i64,
}

/// Arguments of `fovea policy import`.
#[derive(Args)]
pub struct ImportArgs {
    /// The original's `pretrained_model` folder (config.json, model.safetensors).
    dir: PathBuf,
    /// The weights file to write (NAME.safetensors).
    #[arg(long)]
    out: PathBuf,
    /// The task `fovea eval` runs it on (default: the folder's train_config.json's, else
    /// thread-needle).
    #[arg(long, value_parser = super::common::task_parser())]
    task: Option<fovea_sim::Task>,
}

/// Arguments of `fovea policy predict`.
#[derive(Args)]
pub struct PredictArgs {
    /// A checkpoint folder, a run folder (its latest checkpoint) or a weights file.
    #[arg(long)]
    checkpoint: PathBuf,
    /// The inputs (safetensors).
    #[arg(long)]
    inputs: PathBuf,
    /// The outputs to write (safetensors).
    #[arg(long)]
    out: PathBuf,
    /// Which weights of a checkpoint folder.
    #[arg(long, value_parser = super::common::weights_parser(), default_value = "ema")]
    weights: Weights,
}

/// Arguments of `fovea policy export`.
#[derive(Args)]
pub struct ExportArgs {
    /// A checkpoint folder (RUN/checkpoints/STEP) or a run folder (its latest checkpoint); with
    /// `--format human-vision` also a weights file.
    checkpoint: PathBuf,
    /// The file to write (NAME.safetensors), or with `--format human-vision` the folder.
    #[arg(long)]
    out: PathBuf,
    /// `fovea` (one weights file) or `human-vision` (the original's `pretrained_model`
    /// folder, which its `FlarePolicy.from_pretrained` loads strictly; only for policies with
    /// human-vision numerics and the paper's ResNet18s).
    #[arg(long, default_value = "fovea")]
    format: String,
    /// With `--format human-vision`: actions the original executes per chunk.
    #[arg(long, default_value_t = 8)]
    n_action_steps: usize,
    /// Storage of the trainable parameters: f16 (half the size) or f32 (lossless); the
    /// normalisation buffers stay f32.
    #[arg(long, default_value = "f16")]
    dtype: String,
    /// Which weights.
    #[arg(long, value_parser = super::common::weights_parser(), default_value = "ema")]
    weights: Weights,
}

/// Arguments of `fovea policy bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Preset: paper, cpu or tiny.
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// Policy variant (the paper's ablation names).
    #[arg(long = "policy-variant", alias = "variant", value_parser = super::common::policy_variant_parser(), default_value = "crop+8obs")]
    policy_variant: PolicyVariant,
    /// Batch size (default: the preset's).
    #[arg(long)]
    batch_size: Option<usize>,
    /// Measured steps, after one warm-up step.
    #[arg(long, default_value_t = 5)]
    steps: usize,
    /// Also time `act` (one action chunk, 6 Euler steps) at batch 1 and 10.
    #[arg(long)]
    inference: bool,
    /// auto, cpu or cuda.
    #[arg(long, default_value = "auto")]
    device: String,
    /// CPU threads for torch.
    #[arg(long)]
    threads: Option<i32>,
    /// Build the batch from strips of N consecutive windows that share frames (as
    /// `fovea train --strip-length N`): each distinct frame is encoded once.
    #[arg(long, default_value_t = 1)]
    share_frames: usize,
    /// With --share-frames: the gaze UNet once per distinct frame too.
    #[arg(long)]
    unet_batch_over_frames: bool,
    /// Denoiser head: linear (the paper's) or final-adaln (bench/policy_torch.py --head too).
    #[arg(long, default_value = "linear")]
    head: String,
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

fn unit_stats(env_state_dim: usize) -> NormStats {
    NormStats {
        state_min: vec![-1.0; 21],
        state_max: vec![1.0; 21],
        action_min: vec![-1.0; 21],
        action_max: vec![1.0; 21],
        env_state_min: vec![-1.0; env_state_dim],
        env_state_max: vec![1.0; env_state_dim],
    }
}

/// Runs `fovea policy ...`.
pub fn run(c: PolicyCommand) -> Result<()> {
    match c {
        PolicyCommand::Info { preset, head } => {
            let head = fovea_policy::DenoiserHead::parse(&head)?;
            let mut columns = Vec::new();
            for name in PolicyVariant::PAPER {
                let cfg =
                    PolicyConfig { head, ..PolicyConfig::preset(&preset, PolicyVariant::parse(name)?)? };
                let p = Policy::new(cfg, &unit_stats(0), Device::Cpu)?;
                columns.push((name, p.parameter_breakdown(), p.parameter_count()));
            }
            // Rows: the modules in data-flow order that some variant has.
            let modules: Vec<&str> = columns[0]
                .1
                .iter()
                .map(|(m, _)| *m)
                .filter(|m| columns.iter().any(|c| c.1.iter().any(|(n, count)| n == m && *count > 0)))
                .collect();
            print!("{:<22}", format!("{preset} preset"));
            for (name, _, _) in &columns {
                print!(" {name:>16}");
            }
            println!();
            for m in &modules {
                print!("{m:<22}");
                for (_, breakdown, _) in &columns {
                    match breakdown.iter().find(|(n, _)| n == m) {
                        Some((_, count)) if *count > 0 => print!(" {count:>16}"),
                        _ => print!(" {:>16}", "—"),
                    }
                }
                println!();
            }
            print!("{:<22}", "total");
            for (_, _, total) in &columns {
                print!(" {total:>16}");
            }
            println!();
            Ok(())
        }
        PolicyCommand::Bench(a) => bench(&a),
        PolicyCommand::Export(a) => export(&a),
        PolicyCommand::Import(a) => import(&a),
        PolicyCommand::Predict(a) => predict(&a),
        PolicyCommand::Invariance(a) => invariance(&a),
    }
}

fn invariance(a: &InvarianceArgs) -> Result<()> {
    use fovea_policy::invariance::{batch_deviations, probe_inputs, thread_deviations, StageDeviation};
    let list = |s: &str| -> Result<Vec<i64>> {
        s.split(',')
            .map(|x| x.trim().parse::<i64>().map_err(|_| anyhow::anyhow!("'{x}' is not a whole number")))
            .collect()
    };
    let batches = list(&a.batches)?;
    let threads = list(&a.threads)?;
    if batches.iter().any(|&b| b < 1) || threads.len() != 2 || threads.iter().any(|&n| n < 1) {
        bail!("--batches takes sizes ≥ 1 (e.g. 2,3,10), --threads two counts ≥ 1 (e.g. 1,2)");
    }
    let (policy, _) = fovea_policy::train::load_policy(&a.checkpoint, Weights::Ema, Device::Cpu)?;
    if !policy.config.variant.uses_images() {
        bail!("{} sees no images: the measurement covers the image variants", policy.config.variant);
    }
    let windows = batches.iter().copied().max().unwrap_or(1).max(2);
    let (frames, states, noise) = probe_inputs(&policy, windows, a.seed);
    let row = |what: String, d: &StageDeviation| {
        println!("| {what} | {} | {:.3e} | {} of {} |", d.stage, d.max_abs, d.differing, d.values)
    };
    println!(
        "{} ({} preset), torch threads {}; probe seed {}",
        policy.config.variant,
        policy.config.preset,
        tch::get_num_threads(),
        a.seed
    );
    println!("| compared | stage | max abs difference | values differing |");
    println!("|---|---|---|---|");
    for d in batch_deviations(&policy, &frames, &states, &noise, &batches) {
        let unit = if d.stage == "actions" { "histories" } else { "frames" };
        row(format!("alone vs {} {unit} together", d.batch), &d);
    }
    let (t0, t1) = (threads[0] as i32, threads[1] as i32);
    for d in thread_deviations(&policy, &frames, &states, &noise, windows, (t0, t1)) {
        row(format!("alone, {t0} vs {t1} threads"), &d);
    }
    Ok(())
}

fn import(a: &ImportArgs) -> Result<()> {
    if a.out.extension().is_none_or(|e| e != "safetensors") {
        bail!("--out {}: name the file NAME.safetensors", a.out.display());
    }
    let imported = fovea_policy::human_vision::import(&a.dir, a.task)?;
    weights_file::write(&imported.policy, &imported.info, &a.out)?;
    let c = &imported.policy.config;
    println!(
        "{}: the original's {} policy of {} ({} parameters, human-vision numerics, task {})",
        a.out.display(),
        c.variant,
        a.dir.display(),
        imported.policy.parameter_count(),
        imported.info.dataset.task,
    );
    println!(
        "evaluate it: fovea eval --checkpoint {} --execute {} (the original executes {} actions per chunk)",
        a.out.display(),
        imported.n_action_steps,
        imported.n_action_steps
    );
    Ok(())
}

fn predict(a: &PredictArgs) -> Result<()> {
    let (policy, _) = fovea_policy::train::load_policy(&a.checkpoint, a.weights, Device::Cpu)?;
    let p = fovea_policy::predict_io::predict_file(&policy, &a.inputs, &a.out)?;
    println!(
        "{}: action {:?}{}",
        a.out.display(),
        p.actions.size(),
        p.gaze.map_or(String::new(), |g| format!(", gaze {:?}", g.size()))
    );
    Ok(())
}

fn export(a: &ExportArgs) -> Result<()> {
    let weights = a.weights;
    match a.format.as_str() {
        "fovea" => {}
        "human-vision" => {
            let (policy, info) = fovea_policy::train::load_policy(&a.checkpoint, weights, Device::Cpu)?;
            fovea_policy::human_vision::export(&policy, a.n_action_steps, &a.out)?;
            println!(
                "{}: {} (step {}) as the original's pretrained_model folder: FlarePolicy.from_pretrained(\"{}\")",
                a.out.display(),
                policy.config.variant,
                info.step,
                a.out.display()
            );
            return Ok(());
        }
        other => bail!("unknown --format '{other}': use fovea or human-vision"),
    }
    if a.out.extension().is_none_or(|e| e != "safetensors") {
        bail!("--out {}: name the file NAME.safetensors", a.out.display());
    }
    let checkpoint = match fovea_policy::train::run_dir_of(&a.checkpoint) {
        Some(run) if run == a.checkpoint => fovea_policy::train::latest_checkpoint(&run)
            .ok_or_else(|| anyhow::anyhow!("{} has no checkpoints yet: train it first", run.display()))?,
        _ => a.checkpoint.clone(),
    };
    let dtype = weights_file::StorageDtype::parse(&a.dtype)?;
    let info = weights_file::export(&checkpoint, weights, dtype, &a.out)?;
    let bytes = std::fs::metadata(&a.out)?.len();
    println!(
        "{}: {} {} weights of {} (step {}, {} preset), {}, {:.1} MB",
        a.out.display(),
        info.checkpoint.policy.variant,
        info.weights,
        checkpoint.display(),
        info.checkpoint.step,
        info.checkpoint.policy.preset,
        info.dtype.name(),
        bytes as f64 / 1e6
    );
    println!("evaluate it: fovea eval --checkpoint {}", a.out.display());
    Ok(())
}

fn sync(device: Device) {
    if let Device::Cuda(i) = device {
        tch::Cuda::synchronize(i as i64);
    }
}

fn median_ms(v: Vec<f64>) -> f64 {
    1000.0 * super::common::median(v)
}

fn bench(a: &BenchArgs) -> Result<()> {
    if let Some(n) = a.threads {
        tch::set_num_threads(n);
    }
    let device = fovea_policy::parse_device(&a.device)?;
    let variant = a.policy_variant;
    let mut cfg = PolicyConfig::preset(&a.preset, variant)?;
    cfg.unet_batch_over_frames = a.unet_batch_over_frames;
    cfg.head = fovea_policy::DenoiserHead::parse(&a.head)?;
    if !variant.uses_images() {
        // Thread-needle's environment state: needle and wall poses.
        cfg.env_state_dim = 14;
    }
    let train = TrainConfig::preset(&a.preset)?;
    let b = a.batch_size.unwrap_or(train.batch_size) as i64;
    tch::manual_seed(0);
    let policy = Policy::new(cfg.clone(), &unit_stats(cfg.env_state_dim as usize), device)?;
    let (h, w) = cfg.image_size;
    let t = cfg.variant.history as i64;
    let length = a.share_frames.max(1) as i64;
    if b % length != 0 {
        bail!("--batch-size {b} is not a whole number of strips of --share-frames {length}");
    }
    let index = strip_frame_index(b / length, length, t);
    let frames = index.iter().max().map_or(0, |m| m + 1);
    let batch = BatchTensors {
        frames: Tensor::randint(256, [frames, h, w, 3], (Kind::Uint8, device)),
        frame_index: Tensor::from_slice(&index).view([b, t]).to_device(device),
        states: Tensor::rand([b, t, 21], (Kind::Float, device)) * 2.0 - 1.0,
        env_states: Tensor::rand([b, t, cfg.env_state_dim], (Kind::Float, device)) * 2.0 - 1.0,
        gaze: Tensor::rand([b, t, 2], (Kind::Float, device)) * 2.0 - 1.0,
        actions: Tensor::rand([b, cfg.chunk, 21], (Kind::Float, device)) * 2.0 - 1.0,
        action_pad: Tensor::zeros([b, cfg.chunk], (Kind::Bool, device)),
    };
    let mut opt = AdamW::new(&policy.vs, AdamWConfig::from(&train));
    let mut times = Vec::new();
    for i in 0..=a.steps {
        sync(device);
        let t0 = Instant::now();
        optimisation_step(&policy, &mut opt, &batch, None, 1e-4, &train)
            .map_err(|v| anyhow::anyhow!("non-finite loss {v}"))?;
        sync(device);
        if i > 0 {
            times.push(t0.elapsed().as_secs_f64());
        }
    }
    let step_ms = median_ms(times);
    let mut out = serde_json::json!({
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
        "peak_rss_bytes": fovea_policy::memory::peak_rss_bytes(),
        "peak_rss_mib": fovea_policy::memory::peak_rss_bytes() as f64 / (1u64 << 20) as f64,
        "keeps_freed_memory": fovea_policy::memory::keeps_freed_memory(),
    });
    if device.is_cuda() {
        out["cuda_process_bytes"] = fovea_policy::memory::cuda_process_bytes().into();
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
    println!("{out}");
    Ok(())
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
