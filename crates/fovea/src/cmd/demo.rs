//! `fovea demo`: the README's main command, run by [`fovea_demo`] (every stage at small scale,
//! 11–15 minutes on 2 cores, README). This command only draws its events.

use anyhow::Result;
use clap::Args;
use fovea_demo::{DemoConfig, DemoEvent, DemoStep};
use fovea_eval::progress::{Progress, RunDrawer};
use fovea_sim::Task;
use std::path::PathBuf;

/// Arguments of `fovea demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Task.
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>(), default_value = "thread-needle")]
    task: Task,
    /// Reset seed of the rendered scenes.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Scripted demonstrations to collect.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Policy variant to train (the paper's ablation names).
    #[arg(long = "policy-variant", alias = "variant", value_parser = super::common::named::<fovea_policy::PolicyVariant>(), default_value = "crop+8obs")]
    policy_variant: fovea_policy::PolicyVariant,
    /// Training steps (`cpu` preset, batch 16).
    #[arg(long, default_value_t = 2000)]
    steps: u64,
    /// Evaluation rollouts per task variant.
    #[arg(long, default_value_t = 10)]
    eval_episodes: usize,
    /// The published crop+8obs weights of the CPU protocol (docs/results/cpu-protocol/), also
    /// evaluated so that the demo shows a policy that does the task (thread-needle only).
    #[arg(long, default_value = PUBLISHED_WEIGHTS)]
    published_weights: PathBuf,
    /// Rollouts per task variant of the published weights (each with a video).
    #[arg(long, default_value_t = 3)]
    published_episodes: usize,
}

/// Where the repository keeps the published crop+8obs weights (relative to its root, where
/// the README runs the demo).
const PUBLISHED_WEIGHTS: &str = "docs/results/cpu-protocol/weights/crop+8obs.safetensors";

impl DemoArgs {
    /// The library's demo these arguments describe.
    pub fn config(&self) -> DemoConfig {
        DemoConfig {
            task: self.task,
            seed: self.seed,
            episodes: self.episodes,
            policy_variant: self.policy_variant,
            steps: self.steps,
            eval_episodes: self.eval_episodes,
            published_weights: self.published_weights.clone(),
            published_episodes: self.published_episodes,
            ..DemoConfig::readme(self.out.clone())
        }
    }
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let config = a.config();
    super::common::set_torch_threads(None);
    let mut runs = RunDrawer::new(&config.preset, tch::Device::cuda_if_available());
    let render = Progress::new("render", config.task.variants().len() as u64, "task variants");
    let summary = config.run(|e| match e {
        DemoEvent::Step(DemoStep::Teleop) => {
            println!("dataset (LeRobot v3.0, loads in Python LeRobot): {}", config.out.join("dataset").display())
        }
        DemoEvent::Step(DemoStep::Render | DemoStep::Collect | DemoStep::Train) => {}
        DemoEvent::Step(step) => tracing::info!("demo: {step:?}"),
        DemoEvent::Rendered { variant, done, .. } => render.update(done as u64, done as u64, variant.name()),
        DemoEvent::ContactSheet { path, variants } => {
            render.finish();
            let names: Vec<&str> = variants.iter().map(|v| v.name()).collect();
            println!("contact sheet (rows: {}; columns: cameras): {}", names.join(", "), path.display());
        }
        DemoEvent::Run(e) => runs.draw(e),
        DemoEvent::CollectDone { dataset, summary } => {
            runs.finish();
            super::common::print_collected(summary, dataset);
        }
        DemoEvent::Validated { dataset, episodes, frames, strip } => {
            println!("{}: valid ({episodes} episodes, {frames} frames)", dataset.display());
            println!("8 frames of episode 0 with gaze: {}", strip.display());
        }
        DemoEvent::Warning(w) => eprintln!("warning: {w}"),
        DemoEvent::TrainingData { episodes, frames, from_cache, load_s } => eprintln!(
            "frames: {episodes} episodes, {frames} frames ({} in {load_s:.1} s)",
            if from_cache { "cache loaded" } else { "decoded" }
        ),
        DemoEvent::Trained(summary) => {
            runs.finish();
            super::common::print_trained(summary, &config.out.join("runs").join(config.policy_variant.to_string()));
        }
        DemoEvent::SimBench(reports) => {
            if let Some(r) = reports.first() {
                println!("{}", r.table(r));
            }
        }
        DemoEvent::TeleopSaved { index, latency } => println!(
            "teleop: the bot's episode {index} saved through the server (round trip mean {:.1} ms, p95 {:.1} ms)",
            latency.mean_ms, latency.p95_ms
        ),
        DemoEvent::Teleoperated(out) => println!(
            "teleop dataset (what `fovea teleop serve` records from a person): {}; the browser page: `fovea teleop serve --out DIR`",
            out.display()
        ),
        DemoEvent::Report(path) => {
            runs.finish();
            println!("report: {}", path.display());
            println!(
                "At this scale ({} demonstrations, {} steps) expect little or no success: the point is the loop.",
                config.episodes, config.steps
            );
        }
        DemoEvent::PublishedSkipped(why) => println!("{why}"),
        DemoEvent::Published(..) => runs.finish(),
    });
    runs.finish();
    let summary = summary?;
    println!(
        "demo finished. The report (training cost, success with intervals, where the policy looks): {}",
        summary.report.display()
    );
    if let Some(dir) = summary.published {
        println!("the published crop+8obs policy's rollouts (videos in media/): {}", dir.display());
    }
    Ok(())
}
