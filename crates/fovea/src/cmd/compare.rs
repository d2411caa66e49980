//! `fovea compare`: two evaluations on paired seeds (exact McNemar on success, Wilcoxon
//! signed-rank on the highest stage), the CPU protocol's endpoints.

use anyhow::{bail, Context, Result};
use clap::Args;
use fovea_eval::evaluate::{read_episodes, EvalInfo};
use fovea_eval::paired::{compare, compare_pooled, comparison_table, PairedComparison};
use fovea_sim::Task;
use std::path::{Path, PathBuf};

/// Arguments of `fovea compare`.
#[derive(Args, Clone, Debug)]
pub struct CompareArgs {
    /// Evaluation folder of agent A (with eval.json and episodes.jsonl).
    pub a: PathBuf,
    /// Evaluation folder of agent B, on the same seeds.
    pub b: PathBuf,
    /// Also count episodes reaching at least this stage (default: the stage before success,
    /// "threaded" for thread-needle).
    #[arg(long)]
    pub stage: Option<u8>,
    /// Also compare the pairs of these task variants together (comma-separated, e.g.
    /// `in-distribution,distractors,adverse`): one row `pooled (…)`, each pair still one
    /// (task variant, seed).
    #[arg(long, value_delimiter = ',', value_parser = super::common::named::<fovea_sim::TaskVariant>())]
    pub pool: Vec<fovea_sim::TaskVariant>,
    /// Write the comparison as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn load(dir: &Path) -> Result<(EvalInfo, Vec<fovea_eval::metrics::EpisodeResult>)> {
    Ok((EvalInfo::read(dir)?, read_episodes(&dir.join("episodes.jsonl"))))
}

/// Runs `fovea compare`; returns the per-variant comparisons.
pub fn run(a: &CompareArgs) -> Result<Vec<PairedComparison>> {
    let (info_a, eps_a) = load(&a.a)?;
    let (info_b, eps_b) = load(&a.b)?;
    if info_a.task != info_b.task {
        bail!(
            "{} evaluates {} but {} evaluates {}: compare evaluations of one task",
            a.a.display(),
            info_a.task,
            a.b.display(),
            info_b.task
        );
    }
    let task: Task = info_a.task;
    let stage = a.stage.unwrap_or(task.max_reward().saturating_sub(1));
    let mut rows = compare(&eps_a, &eps_b, stage);
    if !a.pool.is_empty() {
        let names: Vec<&str> = a.pool.iter().map(|v| v.name()).collect();
        let pooled = compare_pooled(&eps_a, &eps_b, &a.pool, stage);
        if pooled.pairs == 0 {
            bail!("--pool {}: the two evaluations share no pair in these task variants", names.join(","));
        }
        rows.push(pooled);
    }
    if rows.iter().all(|r| r.pairs == 0) {
        bail!("the two evaluations share no (variant, seed) pair: evaluate both on the same seeds");
    }
    println!(
        "A = {} ({}, step {}), B = {} ({}, step {})",
        a.a.display(),
        info_a.policy_variant,
        info_a.step,
        a.b.display(),
        info_b.policy_variant,
        info_b.step
    );
    // A paired test of two agents wants everything but the agents alike (docs/eval.md §
    // Reproducibility): say so where it is not.
    let notes = info_a.comparability_notes(&info_b);
    for note in &notes {
        println!("note: {note}");
    }
    println!("{}", comparison_table(&rows, stage));
    if let Some(path) = &a.json {
        let value =
            serde_json::json!({"a": a.a, "b": a.b, "task": task.name(), "comparisons": rows, "notes": notes});
        fovea_sim::image::write_atomic(path, serde_json::to_string_pretty(&value)?.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(rows)
}
