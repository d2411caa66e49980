//! `fovea policy`: sizes of the variants, the training-step / inference benchmark (the Rust
//! half of bench/run_policy_bench.sh; bench/policy_torch.py is the PyTorch half), and the
//! export of a checkpoint as one publishable weights file.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use fovea_policy::bench::{parameter_table, PolicyBench};
use fovea_policy::train::Weights;
use fovea_policy::weights_file;
use fovea_policy::weights_file::StorageDtype;
use fovea_policy::{DenoiserHead, PolicyVariant};
use std::path::PathBuf;
use tch::Device;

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
        #[arg(long, value_parser = super::common::named::<DenoiserHead>(), default_value = "linear")]
        head: DenoiserHead,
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
    #[arg(long, value_delimiter = ',', default_value = "2,3,10")]
    batches: Vec<i64>,
    /// Two torch thread counts to compare samples computed alone at, `A,B`.
    #[arg(long, value_delimiter = ',', default_value = "1,2")]
    threads: Vec<i32>,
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
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>())]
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
    #[arg(long, value_parser = super::common::named::<fovea_policy::train::Weights>(), default_value = "ema")]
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
    #[arg(long, value_parser = super::common::named::<StorageDtype>(), default_value = "f16")]
    dtype: StorageDtype,
    /// Which weights.
    #[arg(long, value_parser = super::common::named::<fovea_policy::train::Weights>(), default_value = "ema")]
    weights: Weights,
}

/// Arguments of `fovea policy bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Preset: paper, cpu or tiny.
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// Policy variant (the paper's ablation names).
    #[arg(long = "policy-variant", alias = "variant", value_parser = super::common::named::<fovea_policy::PolicyVariant>(), default_value = "crop+8obs")]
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
    #[arg(long, value_parser = super::common::named::<DenoiserHead>(), default_value = "linear")]
    head: DenoiserHead,
    /// The task whose environment state the `state+Nobs` variants see.
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>(), default_value = "thread-needle")]
    task: fovea_sim::Task,
}

/// Runs `fovea policy ...`.
pub fn run(c: PolicyCommand) -> Result<()> {
    match c {
        PolicyCommand::Info { preset, head } => {
            println!("{}", parameter_table(&preset, head)?);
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
    let (batches, threads) = (&a.batches, &a.threads);
    if batches.iter().any(|&b| b < 1) || threads.len() != 2 || threads.iter().any(|&n| n < 1) {
        bail!("--batches takes sizes ≥ 1 (e.g. 2,3,10), --threads two counts ≥ 1 (e.g. 1,2)");
    }
    let (policy, _) = fovea_policy::train::load_policy(&a.checkpoint, Weights::Ema, Device::Cpu)?;
    if !policy.config.variant.uses_images() {
        bail!("{} sees no images: the measurement covers the image variants", policy.config.variant);
    }
    let threads = (threads[0], threads[1]);
    println!("{}", fovea_policy::invariance::invariance_table(&policy, batches, threads, a.seed));
    Ok(())
}

fn import(a: &ImportArgs) -> Result<()> {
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
    let info = weights_file::export(&a.checkpoint, weights, a.dtype, &a.out)?;
    let bytes = std::fs::metadata(&a.out)?.len();
    println!(
        "{}: {} {} weights of {} (step {}, {} preset), {}, {:.1} MB",
        a.out.display(),
        info.checkpoint.policy.variant,
        info.weights,
        info.source,
        info.checkpoint.step,
        info.checkpoint.policy.preset,
        info.dtype.name(),
        bytes as f64 / 1e6
    );
    println!("evaluate it: fovea eval --checkpoint {}", a.out.display());
    Ok(())
}

fn bench(a: &BenchArgs) -> Result<()> {
    if let Some(n) = a.threads {
        tch::set_num_threads(n);
    }
    let bench = PolicyBench {
        preset: a.preset.clone(),
        variant: a.policy_variant,
        task: a.task,
        batch_size: a.batch_size,
        steps: a.steps,
        inference: a.inference,
        device: fovea_policy::parse_device(&a.device)?,
        share_frames: a.share_frames,
        unet_batch_over_frames: a.unet_batch_over_frames,
        head: a.head,
    };
    println!("{}", bench.run()?);
    Ok(())
}
