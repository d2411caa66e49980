//! Scripted collection: the expert's episodes with synthetic gaze, recorded through the one
//! [`Recorder`]. A failed episode is retried with the next seed (or kept, if asked); the seeds
//! continue an existing dataset's, and a shard collects its own interleaved share of them.

use crate::format::{DatasetError, Frame};
use crate::recorder::{Recorder, RecordingConfig};
use crate::shard::Shard;
use fovea_sim::expert::{run_scripted_episode_with_noise, DemoFrame};
use fovea_sim::gaze::GazeConfig;
use fovea_sim::{Env, EnvConfig, SimError, TaskVariant};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Why a collection stopped.
#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    /// The request cannot work; the message says what would.
    #[error("{0}")]
    Config(String),
    /// The dataset could not be opened or written; its committed episodes are intact.
    #[error("the dataset at {root}")]
    Dataset {
        /// Dataset root.
        root: PathBuf,
        /// The writer's reason.
        #[source]
        source: DatasetError,
    },
    /// The simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The expert kept failing: fewer episodes than asked were kept (those are committed).
    #[error("only {kept} of {wanted} episodes succeeded within {tried} attempts")]
    TooFewSuccesses {
        /// Episodes kept.
        kept: u64,
        /// Episodes asked for.
        wanted: u64,
        /// Episodes run.
        tried: u64,
    },
}

/// A scripted collection: what to record, how many episodes, from which seeds.
#[derive(Clone, Debug)]
pub struct ScriptedCollection {
    /// What the dataset stores (task, cameras, image size, format, action noise).
    pub recording: RecordingConfig,
    /// Task variant of every episode.
    pub task_variant: TaskVariant,
    /// Episodes to keep (of the whole collection; a shard keeps its share).
    pub episodes: u64,
    /// Seed of the first episode; later ones follow. `None`: continue after the dataset's last
    /// episode (0 for a new dataset).
    pub seed_start: Option<u64>,
    /// Keep episodes that do not reach the task's highest reward.
    pub keep_failed: bool,
    /// Collect only this part of the episodes and seeds.
    pub shard: Option<Shard>,
    /// The synthetic gaze's parameters.
    pub gaze: GazeConfig,
}

/// Where a collection stands after an episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CollectProgress {
    /// Episodes kept so far.
    pub kept: u64,
    /// Episodes this invocation keeps in all.
    pub wanted: u64,
    /// Episodes run so far.
    pub tried: u64,
    /// Of those, the ones the expert finished.
    pub succeeded: u64,
    /// Seed of the episode just run.
    pub seed: u64,
    /// Whether it was kept.
    pub was_kept: bool,
}

/// A finished collection.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CollectSummary {
    /// The last progress.
    pub progress: CollectProgress,
    /// Episodes in the dataset now (earlier ones included).
    pub dataset_episodes: usize,
    /// Frames in the dataset now.
    pub dataset_frames: u64,
    /// Wall time, seconds.
    pub elapsed_s: f64,
}

impl ScriptedCollection {
    /// `episodes` in distribution, recorded as `recording` says, seeds continued.
    pub fn new(recording: RecordingConfig, episodes: u64) -> Self {
        ScriptedCollection {
            recording,
            task_variant: TaskVariant::InDistribution,
            episodes,
            seed_start: None,
            keep_failed: false,
            shard: None,
            gaze: GazeConfig::default(),
        }
    }

    /// Episodes this invocation keeps: all of them, or the shard's share.
    pub fn wanted(&self) -> Result<u64, CollectError> {
        if self.episodes == 0 {
            return Err(CollectError::Config("--episodes must be at least 1".into()));
        }
        let wanted = self.shard.map_or(self.episodes, |s| s.share(self.episodes));
        match self.shard {
            Some(s) if wanted == 0 => Err(CollectError::Config(format!(
                "--shard {s}: none of the {} episodes falls to this part (use fewer parts)",
                self.episodes
            ))),
            _ => Ok(wanted),
        }
    }

    /// Records the episodes into the dataset at `root` (created, or appended to), calling
    /// `on_episode` after each one run. Every kept episode is committed as it ends, so an
    /// interruption loses at most the episode being recorded.
    pub fn run(
        &self,
        root: &Path,
        mut on_episode: impl FnMut(&CollectProgress),
    ) -> Result<CollectSummary, CollectError> {
        let wanted = self.wanted()?;
        let dataset_err = |source| CollectError::Dataset { root: root.to_path_buf(), source };
        let mut recorder = Recorder::open(root, &self.recording, self.seed_start).map_err(dataset_err)?;
        let size = self.recording.image_size;
        let config = EnvConfig { task: self.recording.task, ..EnvConfig::recording() }
            .with_cameras(self.recording.cameras.clone())
            .with_image_size(size.0, size.1);
        let mut env = Env::new(config)?;
        let seed_base = self.seed_start.unwrap_or(0);
        let mut progress =
            CollectProgress { kept: 0, wanted, tried: 0, succeeded: 0, seed: 0, was_kept: false };
        let started = Instant::now();
        // A bounded number of attempts: an expert that keeps failing must not loop forever.
        let max_attempts = wanted * 3 + 10;
        while progress.kept < wanted && progress.tried < max_attempts {
            // Continues after the highest recorded seed: appending never repeats an episode.
            let next = recorder.next_seed();
            let seed = self.shard.map_or(next, |s| s.next_seed(next, seed_base));
            let mut frames = Vec::new();
            let summary = run_scripted_episode_with_noise(
                &mut env,
                seed,
                self.task_variant,
                self.gaze,
                size,
                self.recording.action_noise,
                |f| {
                    frames.push(to_frame(f));
                    Ok(())
                },
            )?;
            progress.tried += 1;
            progress.succeeded += summary.success as u64;
            progress.seed = seed;
            progress.was_kept = summary.success || self.keep_failed;
            if progress.was_kept {
                for f in frames {
                    recorder.add_frame(f).map_err(dataset_err)?;
                }
                recorder.finish_episode(seed).map_err(dataset_err)?;
                progress.kept += 1;
            } else {
                recorder.skip(seed);
            }
            on_episode(&progress);
        }
        if progress.kept < wanted {
            return Err(CollectError::TooFewSuccesses { kept: progress.kept, wanted, tried: progress.tried });
        }
        let writer = recorder.writer();
        Ok(CollectSummary {
            progress,
            dataset_episodes: writer.episodes().len(),
            dataset_frames: writer.total_frames(),
            elapsed_s: started.elapsed().as_secs_f64(),
        })
    }
}

fn to_frame(f: DemoFrame) -> Frame {
    Frame::recorded(f.observation, &f.action, f.gaze.left_eye, f.gaze.right_eye, &f.ee_poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::DatasetFormat;
    use fovea_sim::{Camera, Task};

    fn collection(episodes: u64, shard: Option<Shard>) -> ScriptedCollection {
        let recording = RecordingConfig {
            task: Task::default(),
            cameras: vec![Camera::ZedLeft],
            image_size: (64, 48),
            format: DatasetFormat::V3_0,
            video: false,
            action_noise: None,
        };
        ScriptedCollection { shard, ..ScriptedCollection::new(recording, episodes) }
    }

    #[test]
    fn a_shard_keeps_its_share_and_an_empty_request_is_refused() {
        assert_eq!(collection(10, None).wanted().unwrap(), 10);
        // 10 episodes over 4 parts: positions 0, 4, 8 go to part 1, positions 3 and 7 to part 4.
        assert_eq!(collection(10, Some(Shard { index: 1, count: 4 })).wanted().unwrap(), 3);
        assert_eq!(collection(10, Some(Shard { index: 4, count: 4 })).wanted().unwrap(), 2);
        let none = collection(2, Some(Shard { index: 3, count: 3 })).wanted().unwrap_err().to_string();
        assert!(none.contains("--shard 3/3") && none.contains("fewer parts"), "{none}");
        assert!(collection(0, None).wanted().unwrap_err().to_string().contains("at least 1"));
    }
}
