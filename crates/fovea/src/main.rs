//! `fovea`: the command-line interface. Argument parsing and printing only; the work happens
//! in the library crates (`fovea-sim`, ...).

mod cmd;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// fovea: teach bimanual robots from human demonstrations and human gaze.
#[derive(Parser)]
#[command(name = "fovea", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// The simulation: render scenes, benchmark, export the MJCF.
    #[command(subcommand)]
    Sim(cmd::sim::SimCommand),
    /// Collects demonstrations into a LeRobot dataset.
    #[command(subcommand)]
    Collect(cmd::collect::CollectCommand),
    /// Describes and validates datasets.
    #[command(subcommand)]
    Dataset(cmd::dataset::DatasetCommand),
    /// Shows the scene end to end on this machine: renders every variant and benchmarks the
    /// simulation (the later stages join this command as they land).
    Demo(cmd::demo::DemoArgs),
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sim(c) => cmd::sim::run(c),
        Command::Collect(c) => cmd::collect::run(c),
        Command::Dataset(c) => cmd::dataset::run(c),
        Command::Demo(a) => cmd::demo::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err}");
            for cause in err.chain().skip(1) {
                eprintln!("  caused by: {cause}");
            }
            ExitCode::FAILURE
        }
    }
}
