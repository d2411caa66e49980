//! `fovea sim ...`: render a scene, benchmark the simulation, export the assembled MJCF.

use super::common::CameraArgs;
use anyhow::Result;
use clap::{Args, Subcommand};
use fovea_sim::bench::{BenchReport, SimBench};
use fovea_sim::image::write_atomic;
use fovea_sim::robot;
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
    #[arg(long, value_parser = super::common::task_parser(), default_value = "thread-needle")]
    pub task: Task,
    /// Task variant.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::task_variant_parser(), default_value = "in-distribution")]
    pub task_variant: TaskVariant,
    /// Visual profile: cpu (no shadows, no multisampling), decimated (cpu with decimated
    /// visual meshes) or quality.
    #[arg(long, default_value = "cpu")]
    pub visual: String,
}

impl SceneArgs {
    fn parse(&self) -> Result<(Task, TaskVariant, VisualProfile)> {
        Ok((self.task, self.task_variant, VisualProfile::parse(&self.visual)?))
    }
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
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::task_variant_parser(), default_value = "in-distribution")]
    task_variant: TaskVariant,
    /// Visual profiles to measure, comma-separated: cpu (no shadows, no multisampling),
    /// decimated (cpu with decimated visual meshes) or quality (the original's). The first is
    /// the baseline of the others' speed ratios and mean absolute pixel differences.
    #[arg(long, default_value = "cpu,decimated")]
    visual: String,
    /// Task.
    #[arg(long, value_parser = super::common::task_parser(), default_value = "thread-needle")]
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
    let (task, variant, visual) = a.scene.parse()?;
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
    let (task, _variant, visual) = a.scene.parse()?;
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
    let profiles =
        a.visual.split(',').map(|v| VisualProfile::parse(v.trim())).collect::<Result<Vec<_>, _>>()?;
    let reports = a.bench().measure(&profiles)?;
    for r in &reports {
        if a.json {
            println!("{}", serde_json::to_string(r)?);
        } else {
            print_report(r, &reports[0]);
        }
    }
    Ok(())
}

/// The table of one profile's numbers, with its ratios to `base`'s.
pub fn print_report(r: &BenchReport, base: &BenchReport) {
    let (width, height) = r.image_size;
    let ratio = |x: Option<f64>| x.map_or(String::new(), |x| format!("  {x:.2}x {}", base.visual));
    println!("visual profile {} (medians of {} rounds)", r.visual, r.rounds);
    println!("physics:        {:>9.0} steps/s  (dt {} s)", r.physics_steps_per_s, robot::PHYSICS_DT_S);
    for (k, (cam, fps)) in r.render_fps.iter().enumerate() {
        let x = r.render_fps_ratio.as_ref().map(|v| v[k].1);
        println!("render {cam:<16} {fps:>7.1} frames/s at {width}x{height}{}", ratio(x));
    }
    println!(
        "env, policy rate: {:>7.1} steps/s  (3 ticks x {} physics steps + zed_cam_left at {width}x{height}){}",
        r.env_steps_per_s,
        robot::physics_steps_per_tick(),
        ratio(r.env_steps_ratio)
    );
    if let Some(d) = r.mean_abs_pixel_diff {
        println!(
            "images: mean |difference| from {} {d:.2} of 255 per channel (every camera, the first frame)",
            base.visual
        );
    }
}
