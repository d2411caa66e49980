//! `fovea eval`: rollouts of a checkpoint (or of every checkpoint of a run, or of the scripted
//! expert) over task variants, with success rates and Wilson intervals (SPEC §6); `--shard K/N`
//! runs one part of the seed lists and `fovea eval merge` joins the parts.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use fovea_eval::evaluate::{
    default_eval_dir, evaluate_checkpoint, evaluate_expert, merge_evaluations, EvalOptions, EvalSummary,
};
use fovea_eval::rollout::RolloutConfig;
use fovea_eval::seeds::Shard;
use fovea_policy::train::{list_checkpoints, read_run_info, run_dir_of, Weights};
use fovea_policy::weights_file;
use fovea_sim::{Task, Variant};
use std::path::PathBuf;

/// Arguments of `fovea eval`.
#[derive(Args, Clone, Debug)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct EvalArgs {
    /// `merge`: join the folders of a sharded evaluation.
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    /// A checkpoint folder (RUN/checkpoints/STEP), a run folder (its latest checkpoint) or a
    /// weights file (`fovea policy export`, e.g. docs/results/cpu-protocol/weights/*.safetensors).
    #[arg(long, required_unless_present = "expert")]
    pub checkpoint: Option<PathBuf>,
    /// Evaluate the scripted expert through the same rollout path instead of a policy.
    #[arg(long, conflicts_with = "checkpoint")]
    pub expert: bool,
    /// Task (thread-needle, cube-transfer). Default: the task of the checkpoint's training
    /// data (thread-needle for the expert); another task than that is refused.
    #[arg(long)]
    pub task: Option<String>,
    /// Task variants, comma-separated (in-distribution, distractors, adverse, lighting).
    #[arg(long, default_value = "in-distribution,distractors,adverse")]
    pub variants: String,
    /// Rollouts per variant: the first N seeds of its published list (docs/eval.md).
    #[arg(long, default_value_t = 50)]
    pub episodes: usize,
    /// Evaluate the seeds START..END (inclusive) in every task variant instead of the
    /// published lists (tuning seeds: keep them apart from the published test seeds, e.g.
    /// 500000..500199). Default output folder RUN/eval/STEP-seeds-START-END.
    #[arg(long)]
    pub seeds: Option<String>,
    /// Run only part K of N of every seed list (K = 1..=N; seeds at positions K−1, K−1+N, …):
    /// what one element of a job array runs. Join the parts with `fovea eval merge`.
    /// Default output folder RUN/eval/STEP-shard-K-of-N.
    #[arg(long)]
    pub shard: Option<String>,
    /// Environments side by side (policy inference is batched across them).
    #[arg(long, default_value_t = 10)]
    pub envs: usize,
    /// Output folder (default RUN/eval/STEP; required with --expert).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Every checkpoint of the run, each into its default folder.
    #[arg(long)]
    pub all_checkpoints: bool,
    /// `ema` or `live` weights (default: ema; a weights file holds one of them, its own).
    #[arg(long)]
    pub weights: Option<String>,
    /// Episodes per variant saved as pictures (the first seeds of each list).
    #[arg(long, default_value_t = 2)]
    pub media: usize,
    /// Episodes per variant saved as MP4 videos (zed_cam_left with the predicted gaze, its
    /// heatmap and the fovea's box), MEDIA/VARIANT-SEED.mp4; listed in eval_info.json.
    #[arg(long, default_value_t = 0)]
    pub videos: usize,
    /// Actions executed per predicted chunk of 16.
    #[arg(long, default_value_t = 8)]
    pub execute: usize,
    /// Temporal ensembling of overlapping chunks (ACT): weights exp(−m·i), oldest
    /// prediction i = 0; ACT uses m = 0.01 (a negative m favours the newest). Combine with
    /// --execute 1 to predict every step.
    #[arg(long, allow_hyphen_values = true)]
    pub temporal_ensemble: Option<f64>,
    /// Euler steps of the flow at sampling (default: the policy's, 6).
    #[arg(long)]
    pub flow_steps: Option<usize>,
    /// Scale of the flow's initial noise (1: the trained distribution; 0: a deterministic
    /// sample).
    #[arg(long)]
    pub noise_scale: Option<f32>,
    /// Steps per episode (default: the task's 91).
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// auto, cpu or cuda.
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// CPU threads for torch.
    #[arg(long)]
    pub threads: Option<i32>,
}

/// Subcommands of `fovea eval`.
#[derive(Subcommand, Clone, Debug)]
pub enum EvalCommand {
    /// Joins the folders of a sharded evaluation (`--shard K/N`, every K once) into OUT: the
    /// folder the unsharded evaluation writes.
    Merge {
        /// Output folder.
        out: PathBuf,
        /// The shards' folders.
        #[arg(required = true, num_args = 1..)]
        parts: Vec<PathBuf>,
    },
}

impl EvalArgs {
    /// Evaluation of `checkpoint` with the defaults.
    pub fn new(checkpoint: PathBuf, variants: &str, episodes: usize) -> Self {
        EvalArgs {
            command: None,
            checkpoint: Some(checkpoint),
            expert: false,
            task: None,
            variants: variants.into(),
            episodes,
            seeds: None,
            shard: None,
            envs: 10,
            out: None,
            all_checkpoints: false,
            weights: None,
            media: 2,
            videos: 0,
            execute: 8,
            temporal_ensemble: None,
            flow_steps: None,
            noise_scale: None,
            max_steps: None,
            device: "auto".into(),
            threads: None,
        }
    }
}

fn parse_variants(list: &str) -> Result<Vec<Variant>> {
    list.split(',').map(str::trim).filter(|s| !s.is_empty()).map(|s| Ok(s.parse::<Variant>()?)).collect()
}

/// Prints an evaluation's aggregates as a table.
pub fn print_summary(s: &EvalSummary) {
    println!(
        "{} (step {}, {} weights): {:<16} {:>9} {:>16} {:>15}",
        s.info.policy_variant,
        s.info.step,
        s.info.weights,
        "variant",
        "success",
        "95 % interval",
        "mean max reward"
    );
    for a in &s.aggregates {
        println!(
            "    {:<16} {:>3}/{:<3} {:>5.1} %  [{:>5.1}, {:>5.1}] %  {:>10.2}",
            a.variant,
            a.successes,
            a.episodes,
            100.0 * a.success_rate,
            100.0 * a.ci_low,
            100.0 * a.ci_high,
            a.mean_max_reward
        );
        if a.physics_resets > 0 {
            println!(
                "    {:<16} {} rollout(s) ended by a physics reset (MuJoCo found the state diverging)",
                "", a.physics_resets
            );
        }
    }
}

/// Runs `fovea eval`; returns the summaries written.
pub fn run(a: EvalArgs) -> Result<Vec<EvalSummary>> {
    if let Some(EvalCommand::Merge { out, parts }) = &a.command {
        let s = merge_evaluations(out, parts)?;
        print_summary(&s);
        println!("merged {} shards: {}", parts.len(), out.display());
        return Ok(vec![s]);
    }
    if let Some(n) = a.threads {
        tch::set_num_threads(n);
    }
    let path = a.checkpoint.clone();
    let file = path
        .as_deref()
        .filter(|p| weights_file::is_weights_file(p))
        .map(weights_file::read_info)
        .transpose()?;
    let weights = match (a.weights.as_deref(), &file) {
        (Some(asked), Some(f)) if asked != f.weights => bail!(
            "{} holds {} weights only (leave out --weights)",
            path.as_ref().expect("a file was read").display(),
            f.weights
        ),
        (None, Some(f)) => f.weights.clone(),
        (asked, _) => asked.unwrap_or("ema").to_string(),
    };
    let weights = match weights.as_str() {
        "ema" => Weights::Ema,
        "live" => Weights::Live,
        other => bail!("unknown --weights '{other}': use ema or live"),
    };
    let mut options = EvalOptions {
        variants: parse_variants(&a.variants)?,
        episodes: a.episodes,
        seed_range: a
            .seeds
            .as_deref()
            .map(fovea_eval::seeds::parse_range)
            .transpose()
            .map_err(anyhow::Error::msg)?,
        shard: a.shard.as_deref().map(Shard::parse).transpose().map_err(anyhow::Error::msg)?,
        rollout: RolloutConfig {
            task: match &a.task {
                Some(t) => t.parse()?,
                None => Task::default(),
            },
            envs: a.envs,
            media_episodes: a.media,
            max_steps: a.max_steps,
            ..Default::default()
        },
        videos: a.videos,
        execute: a.execute,
        ensemble: a.temporal_ensemble,
        flow_steps: a.flow_steps,
        noise_scale: a.noise_scale,
        weights,
        device: fovea_policy::parse_device(&a.device)?,
    };
    if let Some(v) = options.seed_range.and_then(fovea_eval::seeds::overlaps_published) {
        eprintln!(
            "warning: --seeds overlaps the published {v} test seeds (docs/eval.md): do not tune on them"
        );
    }
    if a.expert {
        let out = a.out.clone().ok_or_else(|| anyhow::anyhow!("--expert needs --out"))?;
        let s = with_bar(&options, "expert", |cb| evaluate_expert(&out, &options, cb))?;
        print_summary(&s);
        println!("episodes and summary: {}", out.display());
        return Ok(vec![s]);
    }
    let path = path.expect("clap requires --checkpoint without --expert");
    let run = if file.is_some() { None } else { run_dir_of(&path) };
    let trained_on = match (&file, &run) {
        (Some(f), _) => Some((f.dataset.clone(), path.clone())),
        (None, Some(run)) => Some((read_run_info(run)?.dataset, run.clone())),
        (None, None) => None,
    };
    if let Some((dataset, source)) = trained_on {
        options.rollout.image_size = dataset.image_size;
        // Datasets that record no task are fovea's own older thread-needle ones.
        let trained: Task = dataset.task.as_deref().unwrap_or(Task::THREAD_NEEDLE.name()).parse()?;
        if a.task.is_some() && options.rollout.task != trained {
            bail!(
                "{} was trained on {trained} data; it cannot be evaluated on {} (leave out --task to use {trained})",
                source.display(),
                options.rollout.task
            );
        }
        options.rollout.task = trained;
        let what = format!("the training data of {}", source.display());
        if let Some(warning) = fovea_sim::scene_version_mismatch(&what, dataset.scene_version.as_deref()) {
            eprintln!("warning: {warning}");
        }
    }
    let targets: Vec<PathBuf> = if a.all_checkpoints {
        let run =
            run.ok_or_else(|| anyhow::anyhow!("--all-checkpoints needs a run folder (with run.json)"))?;
        let all = list_checkpoints(&run);
        if all.is_empty() {
            bail!("{} has no checkpoints yet: train it first (fovea train)", run.display());
        }
        all
    } else if file.is_some() || path.join("checkpoint.json").is_file() {
        vec![path.clone()]
    } else {
        match run.as_ref().and_then(|r| fovea_policy::train::latest_checkpoint(r)) {
            Some(c) => vec![c],
            None => bail!(
                "{} is neither a checkpoint folder nor a run with checkpoints (train it first: fovea train)",
                path.display()
            ),
        }
    };
    let mut summaries = Vec::new();
    for ckpt in &targets {
        let out = match (&a.out, a.all_checkpoints) {
            (Some(o), false) => o.clone(),
            (Some(o), true) => o.join(ckpt.file_name().unwrap_or_default()),
            (None, _) => {
                let dir = default_eval_dir(ckpt);
                let mut name = dir.file_name().unwrap_or_default().to_string_lossy().to_string();
                if let Some((start, end)) = options.seed_range {
                    name += &format!("-seeds-{start}-{end}");
                }
                if let Some(shard) = options.shard {
                    name += &format!("-shard-{}-of-{}", shard.index, shard.count);
                }
                dir.with_file_name(name)
            }
        };
        let label = ckpt.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        let s = with_bar(&options, &label, |cb| evaluate_checkpoint(ckpt, &out, &options, cb))?;
        print_summary(&s);
        println!("episodes, summary and media: {}", out.display());
        summaries.push(s);
    }
    Ok(summaries)
}

fn with_bar<T>(
    options: &EvalOptions,
    label: &str,
    f: impl FnOnce(
        &mut dyn FnMut(&fovea_eval::metrics::EpisodeResult, usize, usize),
    ) -> Result<T, fovea_eval::evaluate::EvalError>,
) -> Result<T> {
    let total = options.total_rollouts() as u64;
    let bar = super::common::Progress::new(label, total, "rollouts")?;
    let (mut successes, mut ran) = (0, 0);
    let mut cb = |r: &fovea_eval::metrics::EpisodeResult, done: usize, _total: usize| {
        successes += r.success as usize;
        ran += 1;
        let message = format!(
            "{} seed {} → {}; {successes} successes this run",
            r.variant,
            r.seed,
            if r.success { "success" } else { "fail" }
        );
        bar.update(done as u64, ran, &message);
    };
    let out = f(&mut cb);
    bar.finish();
    Ok(out?)
}
