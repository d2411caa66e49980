//! `fovea eval`: rollouts of a checkpoint (or of every checkpoint of a run, or of the scripted
//! expert) over task variants, with success rates and Wilson intervals (SPEC §6); `--shard K/N`
//! runs one part of the seed lists and `fovea eval merge` joins the parts.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use fovea_eval::evaluate::{merge_evaluations, EvalOptions, EvalSummary};
use fovea_eval::progress::run_plan;
use fovea_eval::request::{EvalAgent, EvalRequest};
use fovea_eval::rollout::RolloutConfig;
use fovea_eval::seeds::Shard;
use fovea_sim::Task;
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
    /// Task. Default: the task of the checkpoint's training data (thread-needle for the
    /// expert); another task than that is refused.
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>())]
    pub task: Option<Task>,
    /// Task variants, comma-separated.
    #[arg(long = "task-variants", alias = "variants", value_delimiter = ',', value_parser = super::common::named::<fovea_sim::TaskVariant>(), default_value = "in-distribution,distractors,adverse")]
    pub task_variants: Vec<fovea_sim::TaskVariant>,
    /// Rollouts per task variant: the first N seeds of its published list (docs/eval.md).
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
    /// Environments side by side.
    #[arg(long, default_value_t = 10)]
    pub envs: usize,
    /// How the policy's chunk predictions are grouped into calls: per-rollout (one call per
    /// rollout: its outcome depends only on the weights, task variant and seed, whatever --envs,
    /// --shard or a resumption) or across-envs (one call over every environment that needs a
    /// chunk: the mode of evaluations written before this flag; faster on a GPU, but a
    /// rollout then depends on its neighbours). docs/eval.md § Reproducibility.
    #[arg(long, default_value = "per-rollout")]
    pub batching: fovea_eval::rollout::Batching,
    /// Output folder (default RUN/eval/STEP; required with --expert).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Every checkpoint of the run, each into its default folder.
    #[arg(long)]
    pub all_checkpoints: bool,
    /// Which weights of a checkpoint (default: ema; a weights file holds one of them, its own).
    #[arg(long, value_parser = super::common::named::<fovea_policy::train::Weights>())]
    pub weights: Option<fovea_policy::train::Weights>,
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
    /// Steps per episode (default: the task's own length; thread-needle's is 91).
    #[arg(long)]
    pub max_steps: Option<u32>,
    /// Visual profile of the rollouts: cpu (what datasets are rendered with) or decimated
    /// (cpu with decimated robot meshes: faster on a CPU renderer, images 0.72 of 255 apart;
    /// docs/sim.md § Decimated visual meshes).
    #[arg(long, value_parser = super::common::named::<fovea_sim::VisualProfile>(), default_value = "cpu")]
    pub visual: fovea_sim::VisualProfile,
    /// Threads the environments' physics runs on at once (0: one per core). The rollouts are
    /// the same for any number.
    #[arg(long, default_value_t = 0)]
    pub sim_threads: usize,
    /// auto, cpu or cuda.
    #[arg(long, default_value = "auto")]
    pub device: String,
    /// CPU threads for torch (default: one per core). With `--batching per-rollout`, the
    /// number of rollouts whose network calls run at once, each on one thread (any number
    /// gives the same rollouts); with `across-envs`, the threads of each batched call.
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
    /// The library's request these arguments describe.
    pub fn request(&self) -> Result<EvalRequest> {
        let agent = match &self.checkpoint {
            Some(path) => EvalAgent::Checkpoint(path.clone()),
            None if self.expert => EvalAgent::Expert,
            None => bail!("give --checkpoint (or --expert)"),
        };
        let options = EvalOptions {
            task_variants: self.task_variants.clone(),
            episodes: self.episodes,
            seed_range: self.seeds.as_deref().map(fovea_eval::seeds::parse_range).transpose()?,
            shard: self.shard.as_deref().map(Shard::parse).transpose()?,
            rollout: RolloutConfig {
                envs: self.envs,
                media_episodes: self.media,
                max_steps: self.max_steps,
                visual: self.visual,
                sim_threads: self.sim_threads,
                ..Default::default()
            },
            videos: self.videos,
            execute: self.execute,
            ensemble: self.temporal_ensemble,
            flow_steps: self.flow_steps,
            noise_scale: self.noise_scale,
            batching: self.batching,
            device: fovea_policy::parse_device(&self.device)?,
            ..Default::default()
        };
        Ok(EvalRequest {
            task: self.task,
            weights: self.weights,
            all_checkpoints: self.all_checkpoints,
            out: self.out.clone(),
            ..EvalRequest::new(agent, options)
        })
    }
}

/// Runs `fovea eval`; returns the summaries written.
pub fn run(a: EvalArgs) -> Result<Vec<EvalSummary>> {
    if let Some(EvalCommand::Merge { out, parts }) = &a.command {
        let s = merge_evaluations(out, parts)?;
        println!("{s}");
        println!("merged {} shards: {}", parts.len(), out.display());
        return Ok(vec![s]);
    }
    super::common::set_torch_threads(a.threads);
    Ok(run_plan(&a.request()?.plan()?)?)
}
