//! `fovea ablate --config ablation.toml`: the grid of SPEC §5 variants from one file —
//! (collect the dataset if it is missing), train every variant, evaluate its checkpoints over
//! the task variants, write the report. Every part is resumable: finished trainings and
//! evaluations are skipped, interrupted ones continue.

use super::collect::{self, ScriptedArgs};
use super::eval::{self, EvalArgs};
use super::report::{self, ReportArgs};
use super::train::{self, TrainArgs};
use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Deserialize;
use std::path::PathBuf;

/// Arguments of `fovea ablate`.
#[derive(Args, Clone, Debug)]
pub struct AblateArgs {
    /// The ablation file (TOML); see docs/ablation.md and configs/ablation-cpu.toml.
    #[arg(long)]
    pub config: PathBuf,
}

/// The ablation file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationConfig {
    /// Training dataset (collected first if missing and `collect_episodes` is set).
    pub dataset: PathBuf,
    /// Scripted demonstrations to collect when the dataset is missing (0: never collect).
    #[serde(default)]
    pub collect_episodes: u64,
    /// Task of the collected demonstrations (evaluation uses the dataset's task).
    #[serde(default)]
    pub task: fovea_sim::Task,
    /// Output folder: one run folder per variant, and `report/`.
    pub out: PathBuf,
    /// Size preset of every run.
    #[serde(default = "default_preset")]
    pub preset: String,
    /// Policy variants (paper names).
    pub variants: Vec<String>,
    /// Training steps per run (default: the preset's).
    pub steps: Option<u64>,
    /// Batch size (default: the preset's).
    pub batch_size: Option<usize>,
    /// Checkpoint (and evaluation) interval, steps.
    pub checkpoint_every: Option<u64>,
    /// Evaluate only every k-th checkpoint (and always the last).
    #[serde(default = "one")]
    pub evaluate_every_checkpoint: usize,
    /// Train on the first N episodes.
    pub episodes: Option<usize>,
    /// Task variants to evaluate on.
    #[serde(default = "default_eval_variants")]
    pub eval_variants: Vec<String>,
    /// Rollouts per task variant and checkpoint.
    #[serde(default = "default_eval_episodes")]
    pub eval_episodes: usize,
    /// Environments side by side.
    #[serde(default = "default_envs")]
    pub envs: usize,
    /// Training seed.
    #[serde(default)]
    pub seed: u64,
    /// auto, cpu or cuda.
    #[serde(default = "default_device")]
    pub device: String,
}

fn default_preset() -> String {
    "cpu".into()
}
fn one() -> usize {
    1
}
fn default_eval_variants() -> Vec<String> {
    vec!["in-distribution".into(), "distractors".into(), "adverse".into()]
}
fn default_eval_episodes() -> usize {
    50
}
fn default_envs() -> usize {
    10
}
fn default_device() -> String {
    "auto".into()
}

/// Reads and checks an ablation file.
pub fn load(path: &std::path::Path) -> Result<AblationConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let c: AblationConfig = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    if c.variants.is_empty() {
        bail!("{}: `variants` is empty: list at least one of 1obs, 8obs, crop+1obs, crop+8obs, downscaled+1obs, downscaled+8obs", path.display());
    }
    for v in &c.variants {
        fovea_policy::Variant::parse(v)?;
    }
    Ok(c)
}

/// Runs the ablation; returns the report path.
pub fn run(a: &AblateArgs) -> Result<PathBuf> {
    let c = load(&a.config)?;
    run_config(&c)
}

/// Runs an ablation described by `c`.
pub fn run_config(c: &AblationConfig) -> Result<PathBuf> {
    if !c.dataset.join("meta/info.json").is_file() {
        if c.collect_episodes == 0 {
            bail!(
                "dataset {} does not exist; collect it (fovea collect scripted) or set collect_episodes",
                c.dataset.display()
            );
        }
        println!("collecting {} scripted demonstrations into {}", c.collect_episodes, c.dataset.display());
        collect::scripted(&ScriptedArgs::stereo(c.task, c.collect_episodes, c.dataset.clone()))?;
    }
    let mut runs = Vec::new();
    for v in &c.variants {
        let run_dir = c.out.join(v);
        let mut t = TrainArgs::new(c.dataset.clone(), v, &c.preset, run_dir.clone());
        t.steps = c.steps;
        t.batch_size = c.batch_size;
        t.checkpoint_every = c.checkpoint_every;
        t.episodes = c.episodes;
        t.seed = c.seed;
        t.device = c.device.clone();
        t.resume = run_dir.join("run.json").is_file();
        println!("== {v}: training → {}", run_dir.display());
        train::run(t)?;
        let checkpoints = fovea_policy::train::list_checkpoints(&run_dir);
        let k = c.evaluate_every_checkpoint.max(1);
        for (i, ckpt) in checkpoints.iter().enumerate() {
            if !(i + 1).is_multiple_of(k) && i + 1 != checkpoints.len() {
                continue;
            }
            let mut e = EvalArgs::new(ckpt.clone(), &c.eval_variants.join(","), c.eval_episodes);
            e.envs = c.envs;
            e.device = c.device.clone();
            println!("== {v}: evaluating {}", ckpt.display());
            eval::run(e)?;
        }
        runs.push(run_dir);
    }
    let out = c.out.join("report");
    let dataset_has_stereo = fovea_data::reader::Dataset::open(&c.dataset)
        .map(|d| d.spec().cameras.contains(&fovea_sim::Camera::ZedRight))
        .unwrap_or(false);
    report::run(&ReportArgs { runs, out, dataset: dataset_has_stereo.then(|| c.dataset.clone()) })
}
