//! `fovea collect scripted`: demonstrations by the scripted expert with synthetic gaze, written
//! as a LeRobot dataset.

use super::common::CameraArgs;
use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use fovea_data::collect::ScriptedCollection;
use fovea_data::format::DatasetFormat;
use fovea_data::recorder::RecordingConfig;
use fovea_data::shard::Shard;
use fovea_sim::expert::ActionNoise;
use fovea_sim::{Camera, Task, TaskVariant};
use std::path::PathBuf;

/// Subcommands of `fovea collect`.
#[derive(Subcommand)]
pub enum CollectCommand {
    /// The scripted expert with human-like synthetic gaze.
    Scripted(ScriptedArgs),
}

/// Arguments of `fovea collect scripted`.
#[derive(Args)]
pub struct ScriptedArgs {
    /// Task.
    #[arg(long, value_parser = super::common::task_parser(), default_value = "thread-needle")]
    task: Task,
    /// Task variant of every episode.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::task_variant_parser(), default_value = "in-distribution")]
    task_variant: TaskVariant,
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
    /// Keep episodes that do not reach the task's highest reward.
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

/// Runs a `fovea collect` subcommand.
pub fn run(cmd: CollectCommand) -> Result<()> {
    match cmd {
        CollectCommand::Scripted(a) => scripted(&a),
    }
}

/// Collects scripted demonstrations into a dataset.
pub fn scripted(a: &ScriptedArgs) -> Result<()> {
    let task = a.task;
    let profile = match &a.profile {
        Some(name) => Profile::parse(name)?,
        None => Profile { cameras: a.images.camera_list()?, size: a.images.size(), video: a.video },
    };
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
        cameras: profile.cameras,
        image_size: profile.size,
        format,
        video: profile.video,
        action_noise,
    };
    let collection = ScriptedCollection {
        task_variant: a.task_variant,
        seed_start: a.seed_start,
        keep_failed: a.keep_failed,
        shard: a.shard.as_deref().map(Shard::parse).transpose()?,
        ..ScriptedCollection::new(recording, a.episodes)
    };
    let bar = super::common::Progress::new("collect", collection.wanted()?, "episodes")?;
    let result = collection.run(&a.out, |p| {
        if p.was_kept {
            bar.update(
                p.kept,
                p.kept,
                &format!("seed {}, expert success {}/{}", p.seed, p.succeeded, p.tried),
            );
        }
    });
    bar.finish();
    super::common::print_collected(&result?, &a.out);
    Ok(())
}
