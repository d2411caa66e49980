//! `fovea dataset info|validate|show|merge|replay|bench-loader|bench-recording`: describe,
//! check, join, replay and benchmark LeRobot datasets.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use fovea_data::bench::{LoaderBench, RecordingBench};
use fovea_data::reader::Dataset;
use std::path::PathBuf;

/// Subcommands of `fovea dataset`.
#[derive(Subcommand)]
pub enum DatasetCommand {
    /// Prints the format, size, features and tasks of a dataset.
    Info(PathArgs),
    /// Joins datasets of one recording setup (the parts of `fovea collect scripted --shard
    /// K/N`) into a new dataset OUT: episodes ordered by seed, indices renumbered, statistics
    /// aggregated exactly; seeds must be disjoint.
    Merge {
        /// The new dataset.
        out: std::path::PathBuf,
        /// The datasets to join.
        #[arg(required = true, num_args = 1..)]
        parts: Vec<std::path::PathBuf>,
    },
    /// Checks a dataset and reports what is wrong; exits with status 1 if anything is.
    Validate(ValidateArgs),
    /// Draws a strip of an episode's frames with both gaze points (the paper's Figure 6):
    /// the left stereo image with the left eye's gaze (green) and, when stored, the right
    /// image with the right eye's (magenta).
    Show(ShowArgs),
    /// Replays each episode's recorded actions open loop (no feedback) from its reset seed and
    /// reports success: at the recording rate (every action, 25 Hz) and at the policy rate
    /// (every 3rd action from each offset, ramped over 3 ticks as evaluation executes chunks).
    Replay(ReplayArgs),
    /// Times the training-sample loader: decode once into the uint8 cache, then assemble
    /// shuffled batches of windows (history at a stride of 3 frames, 16 actions at stride 3).
    BenchLoader(BenchLoaderArgs),
    /// Measures the recorder's resident memory over one long episode (frames streamed out of
    /// memory as they arrive): RSS before, at its peak while recording, and after the commit,
    /// next to what keeping the episode's raw frames in memory would hold.
    BenchRecording(BenchRecordingArgs),
}

/// Arguments of `fovea dataset bench-recording`.
#[derive(Args)]
pub struct BenchRecordingArgs {
    /// Frames of the episode (1500 = a 60 s teleoperated episode at 25 Hz).
    #[arg(long, default_value_t = 1500)]
    frames: usize,
    /// Image width, pixels.
    #[arg(long, default_value_t = 320)]
    width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 240)]
    height: u32,
    /// Store AV1 video instead of PNG.
    #[arg(long)]
    video: bool,
    /// Scratch dataset folder, which must not exist yet (removed afterwards). Default: one
    /// in the system's temporary folder.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
}

/// Arguments of `fovea dataset bench-loader`.
#[derive(Args)]
pub struct BenchLoaderArgs {
    /// Dataset root folder.
    path: PathBuf,
    /// Windows per batch.
    #[arg(long, default_value_t = 64)]
    batch: usize,
    /// Observations per window.
    #[arg(long, default_value_t = 8)]
    history: usize,
    /// Batches to time.
    #[arg(long, default_value_t = 50)]
    batches: usize,
    /// Print one JSON object.
    #[arg(long)]
    json: bool,
    /// Decode the dataset again instead of using the saved frame cache.
    #[arg(long)]
    no_cache_file: bool,
}

/// Arguments of `fovea dataset replay`.
#[derive(Args)]
pub struct ReplayArgs {
    /// Dataset root folder (episodes recorded with their seeds).
    path: PathBuf,
    /// Task variant the episodes were recorded in.
    #[arg(long = "task-variant", alias = "variant", value_parser = super::common::named::<fovea_sim::TaskVariant>(), default_value = "in-distribution")]
    task_variant: fovea_sim::TaskVariant,
    /// Episodes to replay (the first N).
    #[arg(long, default_value_t = 50)]
    episodes: usize,
    /// Policy-rate offsets to try: the first action executed is recorded action OFFSET.
    #[arg(long, default_value = "0,1,2", value_delimiter = ',')]
    offsets: Vec<usize>,
    /// Print one JSON object per setting.
    #[arg(long)]
    json: bool,
}

/// Arguments of `fovea dataset show`.
#[derive(Args)]
pub struct ShowArgs {
    /// Dataset root folder.
    path: PathBuf,
    /// Episode to draw.
    #[arg(long, default_value_t = 0)]
    episode: u64,
    /// Frames in the strip, evenly spaced over the episode.
    #[arg(long, default_value_t = 8)]
    frames: usize,
    /// Output PNG.
    #[arg(long)]
    out: PathBuf,
}

/// A dataset path.
#[derive(Args)]
pub struct PathArgs {
    /// Dataset root folder.
    path: PathBuf,
}

/// Arguments of `fovea dataset validate`.
#[derive(Args)]
pub struct ValidateArgs {
    /// Dataset root folder.
    path: PathBuf,
    /// Remove files left by an interrupted run (data files of uncommitted episodes).
    #[arg(long)]
    repair: bool,
}

/// Runs a `fovea dataset` subcommand.
pub fn run(cmd: DatasetCommand) -> Result<()> {
    match cmd {
        DatasetCommand::Merge { out, parts } => {
            let m = fovea_data::merge::merge_datasets(&out, &parts)?;
            println!(
                "merged {} datasets: {} episodes, {} frames at {}",
                parts.len(),
                m.episodes,
                m.frames,
                out.display()
            );
            let problems = Dataset::open(&out)?.validate();
            if !problems.is_empty() {
                bail!("the merged dataset does not validate: {}", problems.join("; "));
            }
            Ok(())
        }
        DatasetCommand::Info(a) => {
            println!("{}", Dataset::open(&a.path)?);
            Ok(())
        }
        DatasetCommand::Show(a) => show(&a),
        DatasetCommand::BenchLoader(a) => bench_loader(&a),
        DatasetCommand::BenchRecording(a) => bench_recording(&a),
        DatasetCommand::Replay(a) => replay(&a),
        DatasetCommand::Validate(a) => {
            let d = Dataset::open(&a.path)?;
            let d = if a.repair {
                let n = d.orphans().len() + d.temporaries().len();
                // Opening for append rolls back an interrupted commit: leftover files, and
                // metadata that already counted the uncommitted episode.
                fovea_data::lerobot::DatasetWriter::open_or_create(&a.path, d.spec())?;
                println!("removed {n} file(s) of uncommitted episodes; metadata rewritten from the committed episodes");
                Dataset::open(&a.path)?
            } else {
                d
            };
            let problems = d.validate();
            if problems.is_empty() {
                println!(
                    "{}: valid ({} episodes, {} frames)",
                    a.path.display(),
                    d.episodes.len(),
                    d.total_frames()
                );
                return Ok(());
            }
            for p in &problems {
                println!("problem: {p}");
            }
            bail!("{} problem(s) in {}", problems.len(), a.path.display())
        }
    }
}

fn bench_recording(a: &BenchRecordingArgs) -> Result<()> {
    let bench = RecordingBench {
        task: fovea_sim::Task::THREAD_NEEDLE,
        frames: a.frames,
        width: a.width,
        height: a.height,
        video: a.video,
        out: a.out.clone(),
    };
    let r = bench.run()?;
    println!("{}", if a.json { serde_json::to_value(&r)?.to_string() } else { r.to_string() });
    Ok(())
}

fn bench_loader(a: &BenchLoaderArgs) -> Result<()> {
    let bench =
        LoaderBench { batch: a.batch, history: a.history, batches: a.batches, cache_file: !a.no_cache_file };
    let r = bench.run(&Dataset::open(&a.path)?)?;
    println!("{}", if a.json { serde_json::to_value(&r)?.to_string() } else { r.to_string() });
    Ok(())
}

fn show(a: &ShowArgs) -> Result<()> {
    let d = Dataset::open(&a.path)?;
    fovea_eval::media::demonstration_strip(&d, a.episode, a.frames)?.save_png(&a.out)?;
    println!("{} frames of episode {} with gaze: {}", a.frames, a.episode, a.out.display());
    Ok(())
}

fn replay(a: &ReplayArgs) -> Result<()> {
    let d = Dataset::open(&a.path)?;
    let task = d.task().unwrap_or_else(fovea_sim::Task::before_it_was_recorded);
    for r in fovea_eval::replay::replay_dataset(&d, a.task_variant, a.episodes, &a.offsets)? {
        if a.json {
            let mut line = serde_json::to_value(&r)?;
            line["task"] = task.name().into();
            line["variant"] = a.task_variant.name().into();
            line["rate"] = r.rate_name().into();
            println!("{line}");
        } else {
            println!("{r}");
        }
    }
    Ok(())
}
