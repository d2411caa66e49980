//! `fovea collect scripted`: demonstrations by the scripted expert with synthetic gaze, written
//! as a LeRobot dataset.

use super::common::CameraArgs;
use anyhow::Result;
use clap::{Args, Subcommand};
use fovea_data::collect::ScriptedCollection;
use fovea_data::format::DatasetFormat;
use fovea_data::recorder::RecordingConfig;
use fovea_data::shard::Shard;
use fovea_sim::expert::ActionNoise;
use fovea_sim::{Task, TaskVariant};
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
    #[arg(long, value_parser = super::common::named::<fovea_sim::Task>(), default_value = "thread-needle")]
    task: Task,
    /// Task variant of every episode.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::named::<fovea_sim::TaskVariant>(), default_value = "in-distribution")]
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
    #[arg(long, value_parser = super::common::named::<DatasetFormat>(), default_value = "v3.0")]
    format: DatasetFormat,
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

/// Runs a `fovea collect` subcommand.
pub fn run(cmd: CollectCommand) -> Result<()> {
    match cmd {
        CollectCommand::Scripted(a) => scripted(&a),
    }
}

/// Collects scripted demonstrations into a dataset.
pub fn scripted(a: &ScriptedArgs) -> Result<()> {
    let recording = RecordingConfig {
        task: a.task,
        cameras: a.images.camera_list()?,
        image_size: a.images.size(),
        format: a.format,
        video: a.video,
        action_noise: a
            .action_noise
            .map(|std_rad| ActionNoise::new(std_rad, a.action_noise_tau))
            .transpose()?,
    };
    let recording = match &a.profile {
        Some(profile) => recording.with_profile(profile)?,
        None => recording,
    };
    let collection = ScriptedCollection {
        task_variant: a.task_variant,
        seed_start: a.seed_start,
        keep_failed: a.keep_failed,
        shard: a.shard.as_deref().map(Shard::parse).transpose()?,
        ..ScriptedCollection::new(recording, a.episodes)
    };
    let bar = fovea_eval::progress::Progress::new("collect", collection.wanted()?, "episodes");
    let result = collection.run(&a.out, |p| bar.collected(p));
    bar.finish();
    super::common::print_collected(&result?, &a.out);
    Ok(())
}
