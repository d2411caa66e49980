//! `fovea demo`: the README's main command. The whole loop at small scale on a laptop-class
//! CPU (≤ 45 minutes on 2 cores): every task variant rendered from every camera; scripted
//! demonstrations with synthetic gaze collected into a LeRobot dataset and validated; one
//! episode teleoperated through the teleop server by the scripted bot; a
//! `cpu`-preset crop+8obs policy trained on them; its rollouts evaluated over the task
//! variants; the report with the paper's figures; and a few rollouts, with videos, of the
//! published crop+8obs weights of the CPU protocol, a policy trained at full CPU scale.

use super::collect::{self, ScriptedArgs};
use super::common::args_from;
use super::dataset::{self, DatasetCommand};
use super::eval::{self, EvalArgs};
use super::report::{self, ReportArgs};
use super::sim::{self, BenchArgs};
use super::teleop;
use super::train::{self, TrainArgs};
use anyhow::Result;
use clap::Args;
use fovea_sim::{Camera, Image, Task, VisualProfile};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `fovea demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Task.
    #[arg(long, value_parser = super::common::task_parser(), default_value = "thread-needle")]
    task: Task,
    /// Reset seed of the rendered scenes.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Scripted demonstrations to collect.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Policy variant to train (the paper's ablation names).
    #[arg(long = "policy-variant", alias = "variant", value_parser = super::common::policy_variant_parser(), default_value = "crop+8obs")]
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

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let task = a.task;
    let variants = task.variants();
    let bar = ProgressBar::new(variants.len() as u64).with_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})")?
            .progress_chars("=> "),
    );
    bar.set_prefix("render");
    let mut rows = Vec::new();
    for &variant in variants {
        bar.set_message(variant.name());
        let dir = a.out.join(variant.name());
        let images = sim::render_scene(
            task,
            variant,
            VisualProfile::Cpu,
            a.seed,
            &Camera::ALL,
            (320, 240),
            &dir,
            true,
        )?;
        rows.extend(images.into_iter().map(|(_, i)| i));
        bar.inc(1);
    }
    bar.finish_with_message("done");
    let sheet = a.out.join("all_variants.png");
    Image::tile(&rows, Camera::ALL.len(), 4).save_png(&sheet)?;
    println!(
        "contact sheet (rows: {}; columns: cameras): {}",
        variants.iter().map(|v| v.name()).collect::<Vec<_>>().join(", "),
        sheet.display()
    );

    let data = a.out.join("dataset");
    // The demo runs from scratch: a previous demo's dataset, runs and report go.
    for old in [data.clone(), a.out.join("runs"), a.out.join("report"), a.out.join("teleop")] {
        if old.exists() {
            std::fs::remove_dir_all(&old)?;
        }
    }
    collect::scripted(&ScriptedArgs::stereo(task, a.episodes, data.clone()))?;
    dataset::run(DatasetCommand::Validate(dataset::ValidateArgs::new(data.clone())))?;
    let strip = a.out.join("demonstration_with_gaze.png");
    dataset::run(DatasetCommand::Show(dataset::ShowArgs::new(data.clone(), 0, strip)))?;

    sim::run(sim::SimCommand::Bench(BenchArgs::quick()))?;
    println!("dataset (LeRobot v3.0, loads in Python LeRobot): {}", data.display());
    teleop::bot_through_server(task, &a.out.join("teleop"), 1)?;

    let policy_variant = a.policy_variant.to_string();
    let run = a.out.join("runs").join(&policy_variant);
    let (steps, every, episodes) =
        (a.steps.to_string(), (a.steps / 2).max(1).to_string(), a.eval_episodes.to_string());
    train::run(args_from::<TrainArgs>([
        "--dataset".as_ref(),
        data.as_os_str(),
        "--policy-variant".as_ref(),
        policy_variant.as_ref(),
        "--preset".as_ref(),
        "cpu".as_ref(),
        "--out".as_ref(),
        run.as_os_str(),
        "--steps".as_ref(),
        steps.as_ref(),
        "--checkpoint-every".as_ref(),
        every.as_ref(),
    ] as [&std::ffi::OsStr; 12])?)?;
    for ckpt in fovea_policy::train::list_checkpoints(&run) {
        let flags: [&std::ffi::OsStr; 4] =
            ["--checkpoint".as_ref(), ckpt.as_os_str(), "--episodes".as_ref(), episodes.as_ref()];
        eval::run(args_from::<EvalArgs>(flags)?)?;
    }
    let path = report::run(&ReportArgs {
        runs: vec![run],
        out: a.out.join("report"),
        dataset: Some(data),
        bench: None,
    })?;
    println!(
        "At this scale ({} demonstrations, {} steps) expect little or no success: the point is the loop.",
        a.episodes, a.steps
    );
    let published = evaluate_published(&a, task)?;
    println!(
        "demo finished. The report (training cost, success with intervals, where the policy looks): {}",
        path.display()
    );
    if let Some(dir) = published {
        println!("the published crop+8obs policy's rollouts (videos in media/): {}", dir.display());
    }
    Ok(())
}

/// A few rollouts of the published crop+8obs weights per task variant, with a video each; the
/// folder, or `None` where there is nothing to evaluate (said why).
fn evaluate_published(a: &DemoArgs, task: Task) -> Result<Option<PathBuf>> {
    let file = &a.published_weights;
    if !file.is_file() {
        println!(
            "no published weights at {} (run the demo from the repository's root, or name the file with --published-weights)",
            file.display()
        );
        return Ok(None);
    }
    let trained = fovea_policy::weights_file::read_info(file)?.dataset.task;
    if trained != task {
        println!("the published weights are for {trained}, not {task}: not evaluated");
        return Ok(None);
    }
    let out = a.out.join("published-crop+8obs");
    let episodes = a.published_episodes.to_string();
    let flags: [&std::ffi::OsStr; 10] = [
        "--checkpoint".as_ref(),
        file.as_os_str(),
        "--task-variants".as_ref(),
        "in-distribution,distractors,adverse,lighting".as_ref(),
        "--episodes".as_ref(),
        episodes.as_ref(),
        "--videos".as_ref(),
        episodes.as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ];
    eval::run(args_from::<EvalArgs>(flags)?)?;
    Ok(Some(out))
}
