//! `fovea dataset info|validate`: describe and check a LeRobot dataset.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use fovea_data::reader::Dataset;
use std::path::PathBuf;

/// Subcommands of `fovea dataset`.
#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Prints the format, size, features and tasks of a dataset.
    Info(PathArgs),
    /// Checks a dataset and reports what is wrong; exits with status 1 if anything is.
    Validate(ValidateArgs),
}

/// A dataset path.
#[derive(Args)]
pub struct PathArgs {
    /// Dataset root folder.
    path: PathBuf,
}

/// Arguments of `fovea dataset validate`.
#[derive(Args)]
pub struct ValidateArgs {
    /// Dataset root folder.
    path: PathBuf,
    /// Remove files left by an interrupted run (data files of uncommitted episodes).
    #[arg(long)]
    repair: bool,
}

/// Runs a `fovea dataset` subcommand.
pub fn run(cmd: DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Info(a) => {
            let d = Dataset::open(&a.path)?;
            let spec = d.spec();
            println!("{}", a.path.display());
            println!("  format     LeRobot {}", d.info["codebase_version"].as_str().unwrap_or("?"));
            println!("  robot      {}", spec.robot_type);
            println!("  episodes   {}", d.episodes.len());
            println!(
                "  frames     {} at {} fps ({:.1} s)",
                d.total_frames(),
                spec.fps,
                d.total_frames() as f64 / spec.fps.max(1) as f64
            );
            println!(
                "  cameras    {} at {}x{}",
                spec.cameras.iter().map(|c| c.name()).collect::<Vec<_>>().join(", "),
                spec.image_size.0,
                spec.image_size.1
            );
            if let Some(features) = d.info["features"].as_object() {
                println!("  features");
                for (k, v) in features {
                    println!("    {k:<36} {} {}", v["dtype"].as_str().unwrap_or("?"), v["shape"]);
                }
            }
            println!("  tasks");
            for (i, t) in d.tasks.iter().enumerate() {
                println!("    {i}: {t}");
            }
            Ok(())
        }
        DatasetCommand::Validate(a) => {
            let d = Dataset::open(&a.path)?;
            if a.repair {
                let n = d.remove_orphans()?;
                println!("removed {n} file(s) of uncommitted episodes");
            }
            let problems = d.validate();
            if problems.is_empty() {
                println!(
                    "{}: valid ({} episodes, {} frames)",
                    a.path.display(),
                    d.episodes.len(),
                    d.total_frames()
                );
                return Ok(());
            }
            for p in &problems {
                println!("problem: {p}");
            }
            bail!("{} problem(s) in {}", problems.len(), a.path.display())
        }
    }
}
