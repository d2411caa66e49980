//! `fovea ablate --config ablation.toml`: the grid of SPEC §5's policy variants from one file,
//! run by [`fovea_eval::ablation`] (collect if missing, train, evaluate, report; resumable).
//! This command only draws its progress.

use super::common::{Progress, RolloutProgress, TrainProgress};
use anyhow::Result;
use clap::Args;
use fovea_eval::ablation::{AblationConfig, AblationEvent};
use std::path::PathBuf;

/// Arguments of `fovea ablate`.
#[derive(Args, Clone, Debug)]
pub struct AblateArgs {
    /// The ablation file (TOML); see docs/eval.md and configs/ablation-cpu.toml.
    #[arg(long)]
    pub config: PathBuf,
}

/// Runs the ablation; returns the report path.
pub fn run(a: &AblateArgs) -> Result<PathBuf> {
    let config = AblationConfig::load(&a.config)?;
    let device = fovea_policy::parse_device(&config.device)?;
    let (mut collect, mut train, mut eval) =
        (None::<Progress>, None::<TrainProgress>, None::<RolloutProgress>);
    let mut failure = None;
    let report = config.run(|e| {
        let step = || -> Result<()> {
            match e {
                AblationEvent::Collecting { episodes, dataset } => {
                    println!("collecting {episodes} scripted demonstrations into {}", dataset.display());
                    collect = Some(Progress::new("collect", episodes, "episodes")?);
                }
                AblationEvent::Collected(p) => {
                    if let (Some(bar), true) = (&collect, p.was_kept) {
                        bar.update(
                            p.kept,
                            p.kept,
                            &format!("seed {}, expert success {}/{}", p.seed, p.succeeded, p.tried),
                        );
                    }
                }
                AblationEvent::Training { policy_variant, run } => {
                    if let Some(bar) = collect.take() {
                        bar.finish();
                    }
                    println!("== {policy_variant}: training → {}", run.display());
                    train = Some(TrainProgress::new(
                        &policy_variant.to_string(),
                        &config.preset,
                        device,
                        run,
                        false,
                    )?);
                }
                AblationEvent::Train(event) => {
                    if let Some(bar) = &train {
                        bar.event(&event);
                    }
                }
                AblationEvent::Evaluating { job, rollouts } => {
                    if let Some(bar) = train.take() {
                        bar.finish();
                    }
                    println!(
                        "== evaluating {} → {}",
                        job.checkpoint.as_deref().unwrap_or(job.out.as_path()).display(),
                        job.out.display()
                    );
                    eval = Some(RolloutProgress::new(&job.label, rollouts)?);
                }
                AblationEvent::Rollout(r, done, _total) => {
                    if let Some(bar) = &mut eval {
                        bar.episode(r, done);
                    }
                }
                AblationEvent::Evaluated(summary) => {
                    if let Some(bar) = eval.take() {
                        bar.finish();
                    }
                    super::common::print_summary(summary);
                }
            }
            Ok(())
        };
        // A progress bar that cannot be drawn must not stop the grid: the first such error is
        // reported at the end.
        if let Err(err) = step() {
            failure.get_or_insert(err);
        }
    })?;
    if let Some(err) = failure {
        eprintln!("warning: progress display: {err:#}");
    }
    println!("report: {}", report.display());
    Ok(report)
}
