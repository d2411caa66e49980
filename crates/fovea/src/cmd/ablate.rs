//! `fovea ablate --config ablation.toml`: the grid of SPEC §5's policy variants from one file,
//! run by [`fovea_eval::ablation`] (collect if missing, train, evaluate, report; resumable).
//! This command only draws its progress.

use anyhow::Result;
use clap::Args;
use fovea_eval::ablation::AblationConfig;
use fovea_eval::progress::RunDrawer;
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
    let mut drawer = RunDrawer::new(&config.preset, fovea_policy::parse_device(&config.device)?);
    let report = config.run(|e| drawer.draw(e));
    drawer.finish();
    let report = report?;
    println!("report: {}", report.display());
    Ok(report)
}
