//! `fovea sim ...`: render a scene, benchmark the simulation, export the assembled MJCF.

use super::common::{median, CameraArgs};
use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use fovea_sim::image::write_atomic;
use fovea_sim::robot::{self, ACTION_DIM};
use fovea_sim::{Camera, Env, EnvConfig, Image, Task, TaskVariant, VisualProfile};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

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

impl BenchArgs {
    /// A shorter run for the demo.
    pub fn quick() -> Self {
        BenchArgs {
            env_steps: 50,
            frames: 30,
            width: 320,
            height: 240,
            task_variant: TaskVariant::InDistribution,
            visual: "cpu".into(),
            task: Task::THREAD_NEEDLE,
            rounds: 1,
            json: false,
            actions_out: None,
        }
    }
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
    render_scene(task, variant, visual, a.seed, &cameras, a.images.size(), &a.out, a.sheet)
}

/// Shared by `sim render` and `demo`.
#[allow(clippy::too_many_arguments)]
pub fn render_scene(
    task: Task,
    variant: TaskVariant,
    visual: VisualProfile,
    seed: u64,
    cameras: &[Camera],
    (width, height): (u32, u32),
    out: &Path,
    sheet: bool,
) -> Result<Vec<(Camera, Image)>> {
    let config = EnvConfig { task, visual, ..EnvConfig::policy() }
        .with_cameras(cameras.to_vec())
        .with_image_size(width, height);
    let mut env = Env::new(config)?;
    let obs = env.reset(seed, variant)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let images: Vec<(Camera, Image)> = cameras.iter().map(|c| (*c, obs.images[c].clone())).collect();
    for (cam, img) in &images {
        img.save_png(&out.join(format!("{cam}.png")))?;
    }
    let layout = env.layout().context("layout after reset")?;
    write_atomic(&out.join("layout.json"), serde_json::to_string_pretty(layout)?.as_bytes())?;
    if sheet {
        let tiles: Vec<Image> = images.iter().map(|(_, i)| i.clone()).collect();
        Image::tile(&tiles, 3, 4).save_png(&out.join("contact_sheet.png"))?;
    }
    tracing::info!(
        "{} camera(s) of {task} / {variant} / seed {seed} written to {}",
        images.len(),
        out.display()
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

/// The benchmark's action sequence: every arm joint swings ±0.1 rad around the start pose at
/// 0.5 Hz with its own phase; grippers open. `bench/sim_bench.py` uses the same sequence.
pub fn bench_action(step: u32) -> [f32; ACTION_DIM] {
    let mut a = robot::start_action();
    let t = step as f64 * robot::CONTROL_DT_S * robot::POLICY_TICKS_PER_STEP as f64;
    for (i, v) in a.iter_mut().enumerate() {
        if i != 6 && i != 13 {
            *v += (0.1 * (std::f64::consts::TAU * 0.5 * t + i as f64).sin()) as f32;
        }
    }
    a
}

/// Results of `fovea sim bench` for one visual profile.
#[derive(Serialize)]
pub struct BenchReport {
    /// The visual profile measured.
    pub visual: String,
    /// Mean absolute difference from the first profile's images, 0..=255 per channel, over
    /// every camera's first frame of the benchmark's scene (`None` for the first profile).
    pub mean_abs_pixel_diff: Option<f64>,
    /// Rounds measured; every number below is the median over them.
    pub rounds: u32,
    /// Physics steps per second (no rendering).
    pub physics_steps_per_s: f64,
    /// Render frames per second, per camera, at the bench resolution.
    pub render_fps: Vec<(String, f64)>,
    /// Env steps per second at the policy rate with the left stereo camera.
    pub env_steps_per_s: f64,
    /// Per camera, the median over rounds of this profile's frames/s over the first profile's
    /// in the same round (`None` for the first profile).
    pub render_fps_ratio: Option<Vec<(String, f64)>>,
    /// The same ratio of env steps per second.
    pub env_steps_ratio: Option<f64>,
    /// Image size used, width x height.
    pub image_size: (u32, u32),
}

/// One round's numbers of one profile.
struct RoundTimes {
    physics_steps_per_s: f64,
    render_fps: Vec<f64>,
    env_steps_per_s: f64,
}

/// One visual profile's environments, kept across rounds so that a round times only the work.
struct ProfileRig {
    visual: VisualProfile,
    variant: TaskVariant,
    /// Renders every camera; no cameras of its own.
    render_env: Env,
    /// Steps at the policy rate, rendering `zed_cam_left`.
    step_env: Env,
    /// Every camera's first frame (the pixel comparison between profiles).
    frames: Vec<Image>,
}

impl ProfileRig {
    fn new(a: &BenchArgs, visual: VisualProfile) -> Result<ProfileRig> {
        let (variant, task) = (a.task_variant, a.task);
        let config = EnvConfig { task, visual, ..EnvConfig::policy() }.with_image_size(a.width, a.height);
        let mut render_env = Env::new(config.clone().with_cameras(vec![]))?;
        render_env.reset(0, variant)?;
        // Also the warm-up: GL context and buffers.
        let frames = Camera::ALL
            .iter()
            .map(|cam| render_env.render(*cam, a.width, a.height))
            .collect::<Result<_, _>>()?;
        let mut step_env = Env::new(config.with_cameras(vec![Camera::ZedLeft]).with_max_steps(u32::MAX))?;
        step_env.reset(0, variant)?;
        Ok(ProfileRig { visual, variant, render_env, step_env, frames })
    }

    /// Times the physics, every camera's frames and the env steps once, each from the same
    /// start state (every round does the same work).
    fn round(&mut self, a: &BenchArgs) -> Result<RoundTimes> {
        let env = &mut self.render_env;
        env.reset(0, self.variant)?;
        let ticks = 250;
        let t = Instant::now();
        env.hold(&robot::start_action(), ticks)?;
        let physics_steps_per_s =
            (ticks * robot::physics_steps_per_tick()) as f64 / t.elapsed().as_secs_f64();
        let mut render_fps = Vec::new();
        for cam in Camera::ALL {
            let t = Instant::now();
            for _ in 0..a.frames {
                std::hint::black_box(env.render(cam, a.width, a.height)?);
            }
            render_fps.push(a.frames as f64 / t.elapsed().as_secs_f64());
        }
        let env = &mut self.step_env;
        env.reset(0, self.variant)?;
        env.step(&bench_action(0))?;
        let t = Instant::now();
        for k in 0..a.env_steps {
            std::hint::black_box(env.step(&bench_action(k + 1))?);
        }
        Ok(RoundTimes {
            physics_steps_per_s,
            render_fps,
            env_steps_per_s: a.env_steps as f64 / t.elapsed().as_secs_f64(),
        })
    }
}

/// Measures every profile in `profiles` for `a.rounds` rounds, the profiles alternating within
/// each round, so that a slow minute of a shared machine slows every profile alike; the first
/// profile is the baseline of the others' ratios (medians of per-round ratios) and pixel
/// differences.
pub fn measure(a: &BenchArgs, profiles: &[VisualProfile]) -> Result<Vec<BenchReport>> {
    if a.rounds == 0 || a.frames == 0 || a.env_steps == 0 {
        anyhow::bail!("--rounds, --frames and --env-steps must be at least 1");
    }
    let mut rigs = profiles.iter().map(|v| ProfileRig::new(a, *v)).collect::<Result<Vec<_>>>()?;
    if let (Some(path), Some(rig)) = (&a.actions_out, rigs.first()) {
        // Every profile starts from the same state (same physics): one file describes them all.
        let ctrl: Vec<Vec<f64>> =
            (0..=a.env_steps).map(|k| fovea_sim::env::action_to_targets(&bench_action(k)).to_vec()).collect();
        let replay = serde_json::json!({ "qpos0": rig.step_env.qpos()?, "ctrl0": fovea_sim::env::action_to_targets(&robot::start_action()), "ctrl": ctrl, "camera": Camera::ZedLeft.name() });
        write_atomic(path, replay.to_string().as_bytes())?;
    }
    let mut times: Vec<Vec<RoundTimes>> = profiles.iter().map(|_| Vec::new()).collect();
    for _ in 0..a.rounds {
        for (rig, t) in rigs.iter_mut().zip(&mut times) {
            t.push(rig.round(a)?);
        }
    }
    let cams = || Camera::ALL.iter().map(|c| c.name().to_string());
    let reports = rigs
        .iter()
        .zip(&times)
        .enumerate()
        .map(|(p, (rig, t))| {
            let base = &times[0];
            let ratio_of = |f: &dyn Fn(&RoundTimes) -> f64| {
                median(t.iter().zip(base).map(|(x, b)| f(x) / f(b)).collect())
            };
            let compared = p > 0;
            BenchReport {
                visual: rig.visual.name().to_string(),
                mean_abs_pixel_diff: compared.then(|| Image::mean_abs_diff(&rigs[0].frames, &rig.frames)),
                rounds: a.rounds,
                physics_steps_per_s: median(t.iter().map(|r| r.physics_steps_per_s).collect()),
                render_fps: cams()
                    .enumerate()
                    .map(|(k, c)| (c, median(t.iter().map(|r| r.render_fps[k]).collect())))
                    .collect(),
                env_steps_per_s: median(t.iter().map(|r| r.env_steps_per_s).collect()),
                render_fps_ratio: compared
                    .then(|| cams().enumerate().map(|(k, c)| (c, ratio_of(&|r| r.render_fps[k]))).collect()),
                env_steps_ratio: compared.then(|| ratio_of(&|r| r.env_steps_per_s)),
                image_size: (a.width, a.height),
            }
        })
        .collect();
    Ok(reports)
}

fn bench(a: &BenchArgs) -> Result<()> {
    let profiles =
        a.visual.split(',').map(|v| VisualProfile::parse(v.trim())).collect::<Result<Vec<_>, _>>()?;
    let reports = measure(a, &profiles)?;
    for r in &reports {
        if a.json {
            println!("{}", serde_json::to_string(r)?);
        } else {
            print_report(a, r, &reports[0]);
        }
    }
    Ok(())
}

/// The table of one profile's numbers, with its ratios to `base`'s.
fn print_report(a: &BenchArgs, r: &BenchReport, base: &BenchReport) {
    let ratio = |x: Option<f64>| x.map_or(String::new(), |x| format!("  {x:.2}x {}", base.visual));
    println!("visual profile {} (medians of {} rounds)", r.visual, r.rounds);
    println!("physics:        {:>9.0} steps/s  (dt {} s)", r.physics_steps_per_s, robot::PHYSICS_DT_S);
    for (k, (cam, fps)) in r.render_fps.iter().enumerate() {
        let x = r.render_fps_ratio.as_ref().map(|v| v[k].1);
        println!("render {cam:<16} {fps:>7.1} frames/s at {}x{}{}", a.width, a.height, ratio(x));
    }
    println!(
        "env, policy rate: {:>7.1} steps/s  (3 ticks x {} physics steps + zed_cam_left at {}x{}){}",
        r.env_steps_per_s,
        robot::physics_steps_per_tick(),
        a.width,
        a.height,
        ratio(r.env_steps_ratio)
    );
    if let Some(d) = r.mean_abs_pixel_diff {
        println!(
            "images: mean |difference| from {} {d:.2} of 255 per channel (every camera, the first frame)",
            base.visual
        );
    }
}
