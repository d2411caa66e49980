//! `fovea collect scripted`: demonstrations by the scripted expert with synthetic gaze, written
//! as a LeRobot dataset.

use super::common::CameraArgs;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use fovea_data::lerobot::{DatasetFormat, Frame};
use fovea_data::recorder::{Recorder, RecordingConfig};
use fovea_sim::expert::{run_scripted_episode_with_noise, ActionNoise, DemoFrame};
use fovea_sim::gaze::GazeConfig;
use fovea_sim::{Camera, Env, EnvConfig, Task, Variant};
use std::path::PathBuf;
use std::time::Instant;

/// Subcommands of `fovea collect`.
#[derive(Subcommand)]
pub enum CollectCommand {
    /// The scripted expert with human-like synthetic gaze.
    Scripted(ScriptedArgs),
}

/// Arguments of `fovea collect scripted`.
#[derive(Args)]
pub struct ScriptedArgs {
    /// Task name.
    #[arg(long, default_value = "thread-needle")]
    task: String,
    /// Variant of every episode.
    #[arg(long, default_value = "in-distribution")]
    variant: String,
    /// Episodes to keep (failed ones are retried with the next seed unless --keep-failed).
    #[arg(long, default_value_t = 100)]
    episodes: u64,
    /// Dataset folder; an existing fovea dataset is appended to.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    images: CameraArgs,
    /// Seed of the first episode; later episodes use the following seeds. Default: continue
    /// after the dataset's last episode (0 for a new dataset).
    #[arg(long)]
    seed_start: Option<u64>,
    /// Keep episodes that do not reach reward 5.
    #[arg(long)]
    keep_failed: bool,
    /// LeRobot format: v3.0 (current) or v2.1 (the reference's).
    #[arg(long, default_value = "v3.0")]
    format: String,
    /// Store images as AV1 video through ffmpeg (v3.0) instead of PNG in parquet.
    #[arg(long)]
    video: bool,
    /// `av-aloha`: the published AV-ALOHA datasets' schema (all six cameras rendered 480×640,
    /// AV1 video, 25 fps, gaze and arm poses, the prompt as the task); replaces --cameras,
    /// --width, --height and --video.
    #[arg(long, conflicts_with_all = ["cameras", "width", "height", "video"])]
    profile: Option<String>,
    /// Noise-injected demonstrations: the expert executes its arm-joint targets plus noise of
    /// this standard deviation (radians; an Ornstein–Uhlenbeck process per joint) while the
    /// recorded action stays its clean target, so the data shows recoveries. Recorded in
    /// meta/fovea.json; a dataset never mixes noise levels.
    #[arg(long)]
    action_noise: Option<f64>,
    /// Correlation time of that noise, seconds.
    #[arg(long, default_value_t = 0.3)]
    action_noise_tau: f64,
    /// Collect part K of N (K = 1..=N, one job-array element): the episodes at positions
    /// K−1, K−1+N, … of --episodes, from the seeds seed-start + K−1 + i·N (a failed seed is
    /// replaced by the part's next one). Join the parts with `fovea dataset merge`.
    #[arg(long)]
    shard: Option<String>,
}

/// The dataset layout of `--profile`.
struct Profile {
    cameras: Vec<Camera>,
    size: (u32, u32),
    video: bool,
}

impl Profile {
    fn parse(name: &str) -> Result<Self> {
        match name {
            // docs/av-aloha.md §8.1: what G's recorder writes.
            "av-aloha" => Ok(Profile { cameras: Camera::ALL.to_vec(), size: (640, 480), video: true }),
            _ => bail!("unknown profile '{name}'; use av-aloha (or give --cameras/--width/--height/--video)"),
        }
    }
}

impl ScriptedArgs {
    /// `task` in distribution, both stereo cameras at 320x240 (the demo's settings).
    pub fn stereo(task: Task, episodes: u64, out: PathBuf) -> Self {
        ScriptedArgs {
            task: task.name().into(),
            variant: "in-distribution".into(),
            episodes,
            out,
            images: CameraArgs { cameras: "zed_cam_left,zed_cam_right".into(), width: 320, height: 240 },
            seed_start: None,
            keep_failed: false,
            format: "v3.0".into(),
            video: false,
            profile: None,
            action_noise: None,
            action_noise_tau: 0.3,
            shard: None,
        }
    }
}

/// Runs a `fovea collect` subcommand.
pub fn run(cmd: CollectCommand) -> Result<()> {
    match cmd {
        CollectCommand::Scripted(a) => scripted(&a),
    }
}

fn to_frame(f: DemoFrame) -> Frame {
    Frame::recorded(f.observation, &f.action, f.gaze.left_eye, f.gaze.right_eye, &f.ee_poses)
}

/// Collects scripted demonstrations into a dataset.
pub fn scripted(a: &ScriptedArgs) -> Result<()> {
    let task: Task = a.task.parse()?;
    let variant: Variant = a.variant.parse()?;
    let profile = match &a.profile {
        Some(name) => Profile::parse(name)?,
        None => Profile { cameras: a.images.camera_list()?, size: a.images.size(), video: a.video },
    };
    let (cameras, size) = (profile.cameras.clone(), profile.size);
    if a.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let shard =
        a.shard.as_deref().map(fovea_data::shard::Shard::parse).transpose().map_err(anyhow::Error::msg)?;
    // This invocation's episodes: all of them, or the shard's share.
    let wanted = shard.map_or(a.episodes, |s| s.share(a.episodes));
    if wanted == 0 {
        bail!(
            "--shard {}: none of the {} episodes falls to this part (use fewer parts)",
            shard.expect("a shard"),
            a.episodes
        );
    }
    let seed_base = a.seed_start.unwrap_or(0);
    let action_noise = match a.action_noise {
        Some(std_rad) if !(std_rad.is_finite() && std_rad > 0.0 && a.action_noise_tau >= 0.0) => {
            bail!("--action-noise must be a positive number of radians and --action-noise-tau ≥ 0 seconds")
        }
        Some(std_rad) => Some(ActionNoise { std_rad, time_constant_s: a.action_noise_tau }),
        None => None,
    };
    let format = DatasetFormat::parse(&a.format)
        .with_context(|| format!("unknown dataset format '{}'; use v3.0 or v2.1", a.format))?;
    let recording = RecordingConfig {
        task,
        cameras: cameras.clone(),
        image_size: size,
        format,
        video: profile.video,
        action_noise,
    };
    let mut recorder = Recorder::open(&a.out, &recording, a.seed_start)
        .with_context(|| format!("opening the dataset at {}", a.out.display()))?;
    let config =
        EnvConfig { task, ..EnvConfig::recording() }.with_cameras(cameras).with_image_size(size.0, size.1);
    let mut env = Env::new(config)?;
    let bar = super::common::Progress::new("collect", wanted, "episodes")?;
    let (mut kept, mut tried, mut succeeded) = (0u64, 0u64, 0u64);
    let started = Instant::now();
    // A bounded number of attempts: an expert that keeps failing must not loop forever.
    let max_attempts = wanted * 3 + 10;
    while kept < wanted && tried < max_attempts {
        // Continues after the highest recorded seed: appending never repeats an episode.
        let seed = shard.map_or(recorder.next_seed(), |s| s.next_seed(recorder.next_seed(), seed_base));
        let mut frames = Vec::new();
        let summary = run_scripted_episode_with_noise(
            &mut env,
            seed,
            variant,
            GazeConfig::default(),
            size,
            action_noise,
            |f| {
                frames.push(to_frame(f));
                Ok(())
            },
        )?;
        tried += 1;
        succeeded += summary.success as u64;
        if summary.success || a.keep_failed {
            for f in frames {
                recorder.add_frame(f)?;
            }
            recorder.finish_episode(seed)?;
            kept += 1;
            bar.update(kept, kept, &format!("seed {seed}, expert success {succeeded}/{tried}"));
        } else {
            recorder.skip(seed);
        }
    }
    let writer = recorder.writer();
    bar.finish();
    let secs = started.elapsed().as_secs_f64();
    println!(
        "expert success {succeeded}/{tried} ({:.1} %); kept {kept} episode(s), {} in the dataset ({} frames) at {}",
        100.0 * succeeded as f64 / tried.max(1) as f64,
        writer.episodes().len(),
        writer.total_frames(),
        a.out.display()
    );
    println!("{:.2} episodes/minute", 60.0 * tried as f64 / secs);
    if kept < wanted {
        bail!("only {kept} of {wanted} episodes succeeded within {tried} attempts");
    }
    Ok(())
}
