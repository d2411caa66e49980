//! `fovea sim ...`: render a scene, benchmark the simulation, export the assembled MJCF.

use super::common::CameraArgs;
use anyhow::Result;
use clap::{Args, Subcommand};
use fovea_sim::bench::SimBench;
use fovea_sim::image::write_atomic;
use fovea_sim::snapshot::render_reset;
use fovea_sim::{Camera, Env, EnvConfig, Image, Task, TaskVariant, VisualProfile};
use std::path::PathBuf;

/// Subcommands of `fovea sim`.
#[derive(Subcommand)]
pub enum SimCommand {
    /// Renders one PNG per camera and writes layout.json (the reset's object poses).
    Render(RenderArgs),
    /// Prints physics steps/s, render frames/s per camera, and env steps/s at the policy rate.
    Bench(BenchArgs),
    /// Writes the assembled MJCF of a task variant, loadable by plain MuJoCo.
    ExportMjcf(ExportArgs),
}

/// The scene to build.
#[derive(Args, Clone)]
pub struct SceneArgs {
    /// Task.
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>(), default_value = "thread-needle")]
    pub task: Task,
    /// Task variant.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::named::<fovea_sim::TaskVariant>(), default_value = "in-distribution")]
    pub task_variant: TaskVariant,
    /// Visual profile: cpu (no shadows, no multisampling), decimated (cpu with decimated
    /// visual meshes) or quality.
    #[arg(long, value_parser = super::common::named::<VisualProfile>(), default_value = "cpu")]
    pub visual: VisualProfile,
}

/// Arguments of `fovea sim render`.
#[derive(Args)]
pub struct RenderArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Reset seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    images: CameraArgs,
    /// Output folder (created if missing).
    #[arg(long)]
    out: PathBuf,
    /// Also write contact_sheet.png: all rendered cameras tiled, three per row.
    #[arg(long)]
    sheet: bool,
}

/// Arguments of `fovea sim bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Env steps to time at the policy rate.
    #[arg(long, default_value_t = 200)]
    env_steps: u32,
    /// Frames to render per camera.
    #[arg(long, default_value_t = 100)]
    frames: u32,
    /// Image width, pixels.
    #[arg(long, default_value_t = 320)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Task variant to benchmark.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::named::<fovea_sim::TaskVariant>(), default_value = "in-distribution")]
    task_variant: TaskVariant,
    /// Visual profiles to measure, comma-separated: cpu (no shadows, no multisampling),
    /// decimated (cpu with decimated visual meshes) or quality (the original's). The first is
    /// the baseline of the others' speed ratios and mean absolute pixel differences.
    #[arg(long, value_delimiter = ',', value_parser = super::common::named::<VisualProfile>(), default_value = "cpu,decimated")]
    visual: Vec<VisualProfile>,
    /// Task.
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>(), default_value = "thread-needle")]
    task: Task,
    /// Rounds: every profile is measured once per round, the profiles alternating; the
    /// numbers printed are medians over the rounds, the ratios medians of per-round ratios.
    #[arg(long, default_value_t = 3)]
    rounds: u32,
    /// Print one JSON object per profile (one per line) instead of a table.
    #[arg(long)]
    json: bool,
    /// Write the timed episode's start state (`qpos`) and its `ctrl` targets per env step to
    /// this JSON file, so that `bench/sim_bench.py` replays exactly the same steps.
    #[arg(long)]
    actions_out: Option<PathBuf>,
}

/// Arguments of `fovea sim export-mjcf`.
#[derive(Args)]
pub struct ExportArgs {
    #[command(flatten)]
    scene: SceneArgs,
    /// Output file.
    #[arg(long)]
    out: PathBuf,
}

/// Runs a `fovea sim` subcommand.
pub fn run(cmd: SimCommand) -> Result<()> {
    match cmd {
        SimCommand::Render(a) => render(&a).map(|_| ()),
        SimCommand::Bench(a) => bench(&a),
        SimCommand::ExportMjcf(a) => export(&a),
    }
}

/// Renders the cameras of one reset into `out`; returns the images in camera order.
pub fn render(a: &RenderArgs) -> Result<Vec<(Camera, Image)>> {
    let SceneArgs { task, task_variant: variant, visual } = a.scene.clone();
    let cameras = a.images.camera_list()?;
    let images = render_reset(task, variant, visual, a.seed, &cameras, a.images.size(), &a.out, a.sheet)?;
    tracing::info!(
        "{} camera(s) of {task} / {variant} / seed {} written to {}",
        images.len(),
        a.seed,
        a.out.display()
    );
    Ok(images)
}

fn export(a: &ExportArgs) -> Result<()> {
    // Every variant of a task shares one model (the variant only places, enables and lights
    // its bodies at reset); the variant is parsed so that a wrong one is still an error.
    let SceneArgs { task, visual, .. } = a.scene.clone();
    let env = Env::new(EnvConfig { task, visual, ..EnvConfig::policy() })?;
    write_atomic(&a.out, env.mjcf()?.as_bytes())?;
    println!("{}", a.out.display());
    Ok(())
}

impl BenchArgs {
    /// The library's benchmark these arguments describe.
    pub fn bench(&self) -> SimBench {
        SimBench {
            task: self.task,
            task_variant: self.task_variant,
            width: self.width,
            height: self.height,
            frames: self.frames,
            env_steps: self.env_steps,
            rounds: self.rounds,
            actions_out: self.actions_out.clone(),
        }
    }
}

fn bench(a: &BenchArgs) -> Result<()> {
    let reports = a.bench().measure(&a.visual)?;
    for r in &reports {
        if a.json {
            println!("{}", serde_json::to_string(r)?);
        } else {
            println!("{}", r.table(&reports[0]));
        }
    }
    Ok(())
}
