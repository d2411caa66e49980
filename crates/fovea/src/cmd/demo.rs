//! `fovea demo`: the README's main command. It runs what exists end to end at small scale:
//! every variant rendered from every camera, a few scripted demonstrations with synthetic gaze
//! collected into a LeRobot dataset, a strip of one of them with its gaze, and the simulation
//! benchmark. Training, evaluation and the report join it as they land.

use super::collect::{self, ScriptedArgs};
use super::dataset::{self, DatasetCommand};
use super::sim::{self, BenchArgs};
use anyhow::Result;
use clap::Args;
use fovea_sim::{Camera, Image, Task, Variant, VisualProfile};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;

/// Arguments of `fovea demo`.
#[derive(Args)]
pub struct DemoArgs {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Reset seed of the rendered scenes.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Scripted demonstrations to collect.
    #[arg(long, default_value_t = 3)]
    episodes: u64,
}

/// Runs the demo.
pub fn run(a: DemoArgs) -> Result<()> {
    let bar = ProgressBar::new(Variant::ALL.len() as u64).with_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} {msg} ({elapsed}, eta {eta})")?
            .progress_chars("=> "),
    );
    bar.set_prefix("render");
    let mut rows = Vec::new();
    for variant in Variant::ALL {
        bar.set_message(variant.name());
        let dir = a.out.join(variant.name());
        let images = sim::render_scene(
            Task::ThreadNeedle,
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
        Variant::ALL.map(|v| v.name()).join(", "),
        sheet.display()
    );

    let data = a.out.join("dataset");
    if data.exists() {
        std::fs::remove_dir_all(&data)?;
    }
    collect::scripted(&ScriptedArgs::stereo(a.episodes, data.clone()))?;
    dataset::run(DatasetCommand::Validate(dataset::ValidateArgs::new(data.clone())))?;
    let strip = a.out.join("demonstration_with_gaze.png");
    dataset::run(DatasetCommand::Show(dataset::ShowArgs::new(data.clone(), 0, strip)))?;

    sim::run(sim::SimCommand::Bench(BenchArgs::quick()))?;
    println!("dataset (LeRobot v3.0, loads in Python LeRobot): {}", data.display());
    println!("next stages (training, evaluation, report) join this demo as they land");
    Ok(())
}
