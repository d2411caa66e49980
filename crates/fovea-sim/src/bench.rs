//! The simulation's benchmark (`fovea sim bench`): physics steps, every camera's frames and
//! env steps at the policy rate per visual profile, the profiles measured alternately in
//! rounds, the first the baseline of the others' ratios and pixel differences. And what every
//! benchmark of the workspace shares: medians, the process's resident memory.

use crate::image::write_atomic;
use crate::robot::{self, ACTION_DIM};
use crate::{Camera, Env, EnvConfig, Image, SimError, Task, TaskVariant, VisualProfile};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

fn status_field_kib(field: &str) -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The process's current resident set, bytes (0 where /proc is unavailable).
pub fn current_rss_bytes() -> u64 {
    status_field_kib("VmRSS:").unwrap_or(0) * 1024
}

/// The process's peak resident set since it started, bytes.
pub fn peak_rss_bytes() -> u64 {
    status_field_kib("VmHWM:").unwrap_or(0) * 1024
}

/// What one benchmark measures.
#[derive(Clone, Debug)]
pub struct SimBench {
    /// The scene's task.
    pub task: Task,
    /// Its variant.
    pub task_variant: TaskVariant,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Frames rendered per camera and round.
    pub frames: u32,
    /// Env steps timed per round at the policy rate.
    pub env_steps: u32,
    /// Rounds; every number reported is the median over them.
    pub rounds: u32,
    /// Where to write the timed episode's start state and `ctrl` targets per env step (JSON),
    /// so that `bench/sim_bench.py` replays exactly the same steps.
    pub actions_out: Option<PathBuf>,
}

/// The median of `v` (the upper of the two middle values for an even count): what every
/// benchmark of the workspace reports.
pub fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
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

impl BenchReport {
    /// The table of this profile's numbers, with its ratios to `base`'s (the first profile).
    pub fn table(&self, base: &BenchReport) -> String {
        let (width, height) = self.image_size;
        let ratio = |x: Option<f64>| x.map_or(String::new(), |x| format!("  {x:.2}x {}", base.visual));
        let mut lines = vec![
            format!("visual profile {} (medians of {} rounds)", self.visual, self.rounds),
            format!(
                "physics:        {:>9.0} steps/s  (dt {} s)",
                self.physics_steps_per_s,
                robot::PHYSICS_DT_S
            ),
        ];
        for (k, (cam, fps)) in self.render_fps.iter().enumerate() {
            let x = self.render_fps_ratio.as_ref().map(|v| v[k].1);
            lines.push(format!("render {cam:<16} {fps:>7.1} frames/s at {width}x{height}{}", ratio(x)));
        }
        lines.push(format!(
            "env, policy rate: {:>7.1} steps/s  (3 ticks x {} physics steps + zed_cam_left at {width}x{height}){}",
            self.env_steps_per_s,
            robot::physics_steps_per_tick(),
            ratio(self.env_steps_ratio)
        ));
        if let Some(d) = self.mean_abs_pixel_diff {
            lines.push(format!(
                "images: mean |difference| from {} {d:.2} of 255 per channel (every camera, the first frame)",
                base.visual
            ));
        }
        lines.join("\n")
    }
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
    fn new(a: &SimBench, visual: VisualProfile) -> Result<ProfileRig, SimError> {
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
    fn round(&mut self, a: &SimBench) -> Result<RoundTimes, SimError> {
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

impl SimBench {
    /// A short run (the demo's).
    pub fn quick() -> Self {
        SimBench {
            task: Task::THREAD_NEEDLE,
            task_variant: TaskVariant::InDistribution,
            width: 320,
            height: 240,
            frames: 30,
            env_steps: 50,
            rounds: 1,
            actions_out: None,
        }
    }

    /// Measures every profile in `profiles` for `rounds` rounds, the profiles alternating
    /// within each round, so that a slow minute of a shared machine slows every profile alike;
    /// the first profile is the baseline of the others' ratios (medians of per-round ratios)
    /// and pixel differences.
    pub fn measure(&self, profiles: &[VisualProfile]) -> Result<Vec<BenchReport>, SimError> {
        measure(self, profiles)
    }
}

fn measure(a: &SimBench, profiles: &[VisualProfile]) -> Result<Vec<BenchReport>, SimError> {
    if a.rounds == 0 || a.frames == 0 || a.env_steps == 0 || profiles.is_empty() {
        return Err(SimError::InvalidConfig(
            "a benchmark needs at least one visual profile, and --rounds, --frames and --env-steps of at least 1"
                .into(),
        ));
    }
    let mut rigs = profiles.iter().map(|v| ProfileRig::new(a, *v)).collect::<Result<Vec<_>, _>>()?;
    if let (Some(path), Some(rig)) = (&a.actions_out, rigs.first()) {
        // Every profile starts from the same state (same physics): one file describes them all.
        let ctrl: Vec<Vec<f64>> =
            (0..=a.env_steps).map(|k| crate::env::action_to_targets(&bench_action(k)).to_vec()).collect();
        let replay = serde_json::json!({ "qpos0": rig.step_env.qpos()?, "ctrl0": crate::env::action_to_targets(&robot::start_action()), "ctrl": ctrl, "camera": Camera::ZedLeft.name() });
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
