//! `fovea report`: the paper's tables and figures from run folders.

use anyhow::Result;
use clap::Args;
use fovea_eval::report::{draw_demonstration, load_run, read_bench, write_report};
use std::path::PathBuf;

/// Arguments of `fovea report`.
#[derive(Args, Clone, Debug)]
pub struct ReportArgs {
    /// Run folders (each trained with fovea train and evaluated with fovea eval).
    #[arg(required = true)]
    pub runs: Vec<PathBuf>,
    /// Report folder (report.md and PNG figures).
    #[arg(long, default_value = "report")]
    pub out: PathBuf,
    /// A dataset with both stereo cameras: its first episode is drawn with gaze (Figure 6).
    #[arg(long)]
    pub dataset: Option<PathBuf>,
    /// `fovea policy bench` output (JSON lines) for Table 1's time per step per window and with
    /// strips.
    #[arg(long)]
    pub bench: Option<PathBuf>,
}

/// Runs `fovea report`; returns the path of report.md.
pub fn run(a: &ReportArgs) -> Result<PathBuf> {
    let runs = a.runs.iter().map(|r| load_run(r)).collect::<Result<Vec<_>, _>>()?;
    let demonstration = a.dataset.as_deref().map(|d| draw_demonstration(d, &a.out)).transpose()?;
    if let Some(strip) = &demonstration {
        println!("8 frames of episode 0 with gaze: {}", strip.display());
    }
    let bench = a.bench.as_deref().map(read_bench).transpose()?.unwrap_or_default();
    let path = write_report(&runs, &a.out, demonstration.as_deref(), &bench)?;
    println!("report: {}", path.display());
    Ok(path)
}
