//! The one recorder of demonstrations: scripted collection and teleoperation both write through
//! it. It derives the dataset's spec from the robot and the task (fps from the control period,
//! the environment state's layout and names from the task, the scene version and task in
//! `meta/fovea.json`) and continues the reset seeds of an existing dataset, so that appending
//! never repeats an episode.

use crate::format::{DatasetError, DatasetFormat, DatasetSpec, Frame};
use crate::lerobot::DatasetWriter;
use fovea_sim::{robot, Camera, Task, SCENE_VERSION};
use std::path::Path;

/// What a recording stores; the rest of the spec follows from the robot and the task.
#[derive(Clone, Debug, PartialEq)]
pub struct RecordingConfig {
    /// The task recorded.
    pub task: Task,
    /// Cameras stored.
    pub cameras: Vec<Camera>,
    /// Image size (width, height), pixels.
    pub image_size: (u32, u32),
    /// LeRobot layout.
    pub format: DatasetFormat,
    /// Images as AV1 video (v3.0 only).
    pub video: bool,
    /// Noise executed on top of the recorded actions (noise-injected demonstrations).
    pub action_noise: Option<fovea_sim::expert::ActionNoise>,
}

impl RecordingConfig {
    /// The names of [`RecordingConfig::with_profile`]'s layouts.
    pub const PROFILES: [&'static str; 1] = ["av-aloha"];

    /// This recording with the cameras, image size and storage of the layout `profile`:
    /// `av-aloha`, what the published AV-ALOHA datasets hold (docs/av-aloha.md §8.1: G's
    /// recorder writes all six cameras at 640×480 as AV1 video).
    pub fn with_profile(self, profile: &str) -> Result<Self, DatasetError> {
        match profile {
            "av-aloha" => Ok(RecordingConfig {
                cameras: Camera::ALL.to_vec(),
                image_size: (640, 480),
                video: true,
                ..self
            }),
            _ => Err(DatasetError::Config(format!(
                "unknown profile '{profile}'; use av-aloha (or give --cameras/--width/--height/--video)"
            ))),
        }
    }

    /// The dataset spec of this recording.
    pub fn spec(&self) -> DatasetSpec {
        DatasetSpec {
            format: self.format,
            fps: robot::recording_fps(),
            robot_type: ROBOT_TYPE.into(),
            cameras: self.cameras.clone(),
            image_size: self.image_size,
            video: self.video,
            scene_version: Some(SCENE_VERSION.to_string()),
            env_state_names: self.task.env_state_names(),
            task: Some(self.task),
            action_noise: self.action_noise,
        }
    }
}

/// `robot_type` of every fovea recording.
pub const ROBOT_TYPE: &str = "av_aloha";

/// A dataset being recorded into: the writer, and the seed of the next episode.
pub struct Recorder {
    writer: DatasetWriter,
    task: Task,
    next_seed: u64,
}

impl Recorder {
    /// Opens the dataset at `root` (created if missing; an existing one must have been
    /// recorded with the same spec). The next seed is `seed_start`, or else one past the
    /// highest recorded seed (the episode count when none is recorded).
    pub fn open(
        root: &Path,
        config: &RecordingConfig,
        seed_start: Option<u64>,
    ) -> Result<Self, DatasetError> {
        let writer = DatasetWriter::open_or_create(root, config.spec())?;
        let continued = next_seed_after(writer.episodes().iter().map(|e| e.seed), writer.episodes().len());
        Ok(Recorder { writer, task: config.task, next_seed: seed_start.unwrap_or(continued) })
    }

    /// The reset seed of the next episode.
    pub fn next_seed(&self) -> u64 {
        self.next_seed
    }

    /// Skips `seed` (a failed or discarded episode): the next episode uses the one after it.
    pub fn skip(&mut self, seed: u64) {
        self.next_seed = self.next_seed.max(seed + 1);
    }

    /// Adds one frame of the current episode.
    pub fn add_frame(&mut self, frame: Frame) -> Result<(), DatasetError> {
        self.writer.add_frame(frame)
    }

    /// Commits the current episode, recorded from reset `seed`, with its prompt; returns
    /// its episode index.
    pub fn finish_episode(&mut self, seed: u64) -> Result<u64, DatasetError> {
        let index = self.writer.finish_episode(self.task.prompt(seed), Some(seed))?;
        self.skip(seed);
        Ok(index)
    }

    /// Drops the frames of the current episode (nothing committed is touched).
    pub fn discard_episode(&mut self) {
        self.writer.discard_episode();
    }

    /// Frames of the current episode.
    pub fn pending_frames(&self) -> usize {
        self.writer.pending_frames()
    }

    /// Replaces a vector feature of a frame of the current episode (gaze known at save).
    pub fn set_pending_vector(
        &mut self,
        frame: usize,
        key: &str,
        values: &[f32],
    ) -> Result<(), DatasetError> {
        self.writer.set_pending_vector(frame, key, values)
    }

    /// The writer (episodes, totals).
    pub fn writer(&self) -> &DatasetWriter {
        &self.writer
    }
}

/// The seed after the highest of `seeds` (unrecorded ones skipped), or `count` when none is
/// recorded.
pub fn next_seed_after(seeds: impl Iterator<Item = Option<u64>>, count: usize) -> u64 {
    seeds.flatten().max().map_or(count as u64, |s| s + 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_continue_after_the_highest_recorded_one() {
        assert_eq!(next_seed_after([Some(3), Some(9), Some(4)].into_iter(), 3), 10);
        assert_eq!(next_seed_after([None, None].into_iter(), 2), 2, "no seeds: continue the count");
        assert_eq!(next_seed_after(std::iter::empty(), 0), 0);
    }

    #[test]
    fn the_spec_comes_from_the_robot_and_the_task() {
        let config = RecordingConfig {
            task: Task::CUBE_TRANSFER,
            cameras: vec![Camera::ZedLeft],
            image_size: (64, 48),
            format: DatasetFormat::V3_0,
            video: false,
            action_noise: None,
        };
        let spec = config.spec();
        assert_eq!(spec.fps, 25);
        assert_eq!(spec.env_state_names.len(), 7);
        assert_eq!(spec.task, Some(Task::CUBE_TRANSFER));
        assert_eq!(spec.scene_version.as_deref(), Some(SCENE_VERSION));
    }
}
