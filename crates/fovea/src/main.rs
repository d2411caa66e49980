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
    /// Evaluates a checkpoint (or a run's checkpoints, or the scripted expert) over task variants.
    Eval(Box<cmd::eval::EvalArgs>),
    /// Compares two evaluations on paired seeds: exact McNemar on success, Wilcoxon
    /// signed-rank on the highest stage reached.
    Compare(cmd::compare::CompareArgs),
    /// Tests a family of pre-registered primary endpoints (a TOML file): exact McNemar each,
    /// Holm's correction over the family.
    Endpoints(cmd::endpoints::EndpointsArgs),
    /// Writes the paper's tables and figures (report.md + PNGs) from run folders.
    Report(cmd::report::ReportArgs),
    /// Trains and evaluates a grid of variants from one TOML file, then writes the report.
    Ablate(cmd::ablate::AblateArgs),
    /// Policy sizes, the training-step benchmark, and weights files to publish.
    #[command(subcommand)]
    Policy(cmd::policy::PolicyCommand),
    /// Serves a dataset or an evaluation folder to the browser (loopback): frames with the
    /// gaze of each eye, state and action curves, reward stages; success tables and videos.
    View(cmd::view::ViewArgs),
    /// Human teleoperation with gaze: the server for browsers and headsets, and a scripted bot.
    #[command(subcommand)]
    Teleop(cmd::teleop::TeleopCommand),
    /// Trains a policy variant on a dataset into a run folder (CPU or GPU).
    Train(Box<cmd::train::TrainArgs>),
    /// The whole loop at small scale on this machine (11–15 min on 2 cores): every task variant
    /// rendered, scripted demonstrations with synthetic gaze collected and validated, an
    /// episode teleoperated by the bot, a cpu-preset crop+8obs policy trained, evaluated over
    /// the task variants, the report written, and the published crop+8obs weights evaluated.
    Demo(cmd::demo::DemoArgs),
}

fn main() -> ExitCode {
    // First, before any thread or tensor: the CPU kernels' instruction set, where the user
    // caps it (a run reproducible across hosts: FOVEA_CPU_KERNELS=avx2).
    if let Err(err) = fovea_policy::machine::cap_kernels(
        std::env::var(fovea_policy::machine::CPU_KERNELS_VAR).ok().as_deref(),
    ) {
        eprintln!("error: {err}");
        return ExitCode::FAILURE;
    }
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    // Before libtorch's first allocation: its freed activations stay in the heap for the next
    // step instead of being unmapped and faulted in again (fovea_policy::memory).
    fovea_policy::memory::keep_freed_memory(
        std::env::var(fovea_policy::memory::KEEP_FREED_MEMORY_VAR).ok().as_deref(),
    );
    // SIGTSTP (hold.sh, Ctrl-Z) stops the process even where its process group is orphaned (a
    // nohup'ed run), and a training leaves the time stopped out of its training time.
    fovea_policy::pause::count_stops();
    let result = match cli.command {
        Command::Sim(c) => cmd::sim::run(c),
        Command::Collect(c) => cmd::collect::run(c),
        Command::Dataset(c) => cmd::dataset::run(c),
        Command::Eval(a) => cmd::eval::run(*a).map(|_| ()),
        Command::Compare(a) => cmd::compare::run(&a).map(|_| ()),
        Command::Endpoints(a) => cmd::endpoints::run(&a).map(|_| ()),
        Command::Report(a) => cmd::report::run(&a).map(|_| ()),
        Command::Ablate(a) => cmd::ablate::run(&a).map(|_| ()),
        Command::Policy(c) => cmd::policy::run(c),
        Command::Train(a) => cmd::train::run(*a),
        Command::Teleop(c) => cmd::teleop::run(c),
        Command::Demo(a) => cmd::demo::run(a),
        Command::View(a) => cmd::view::run(&a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            for line in error_lines(&err) {
                eprintln!("{line}");
            }
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes, a line each. Library errors show their cause in their message and
/// keep it as their source too: a cause the previous line already ends with is not repeated.
fn error_lines(err: &anyhow::Error) -> Vec<String> {
    let mut shown = err.to_string();
    let mut lines = vec![format!("error: {shown}")];
    for cause in err.chain().skip(1) {
        let text = cause.to_string();
        if !shown.ends_with(&text) {
            lines.push(format!("  caused by: {text}"));
        }
        shown = text;
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::error_lines;

    #[test]
    fn a_cause_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::StorageFull, "No space left on device");
        let err = anyhow::Error::new(fovea_data::format::DatasetError::File {
            path: "d/meta/info.json".into(),
            source: io.into(),
        })
        .context("collecting the dataset");
        assert_eq!(
            error_lines(&err),
            ["error: collecting the dataset", "  caused by: d/meta/info.json: No space left on device"]
        );
    }
}
