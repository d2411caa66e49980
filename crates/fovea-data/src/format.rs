//! The LeRobot format as fovea writes and reads it: path templates, the dataset's spec, its
//! frames and episode records, the vector features, and the errors of the dataset code.

use crate::features;
use crate::stats::FeatureStats;
use fovea_sim::robot::ACTUATOR_NAMES;
use fovea_sim::{Camera, Image};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Files per chunk folder (LeRobot's default).
pub const CHUNKS_SIZE: u64 = 1000;
/// Path template of data files, relative to the root.
pub const DATA_PATH: &str = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet";
/// Path template of video files, relative to the root.
pub const VIDEO_PATH: &str = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4";
/// The episode table, relative to the root.
pub const EPISODES_PATH: &str = "meta/episodes/chunk-000/file-000.parquet";

/// Errors of the dataset code.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong, kept as the error it was (I/O, parquet, JSON) so that the cause
        /// chain is complete; shown in the message too.
        #[source]
        source: BoxedError,
    },
    /// The dataset on disk does not match what is being appended.
    #[error("cannot append to {root}: {message}")]
    Mismatch {
        /// Dataset root.
        root: PathBuf,
        /// The difference.
        message: String,
    },
    /// A frame does not fit the dataset's features.
    #[error("frame does not fit the dataset: {0}")]
    BadFrame(String),
    /// A recording or loading option is invalid.
    #[error("{0}")]
    Config(String),
}

/// An error of any kind, kept as its cause.
pub type BoxedError = Box<dyn std::error::Error + Send + Sync>;

pub(crate) fn file_err(path: &Path, e: impl Into<BoxedError>) -> DatasetError {
    DatasetError::File { path: path.to_path_buf(), source: e.into() }
}

/// The on-disk layout version.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DatasetFormat {
    /// LeRobot codebase v3.0 (current; LeRobot >= 0.4). Default.
    #[default]
    V3_0,
    /// LeRobot codebase v2.1 (the reference's format; LeRobot 0.3.x): one parquet per episode
    /// under `data/chunk-CCC/episode_EEEEEE.parquet`, `meta/episodes.jsonl`,
    /// `meta/tasks.jsonl`, `meta/episodes_stats.jsonl`.
    V2_1,
}

impl DatasetFormat {
    /// `codebase_version` in info.json.
    pub fn codebase_version(self) -> &'static str {
        match self {
            DatasetFormat::V3_0 => "v3.0",
            DatasetFormat::V2_1 => "v2.1",
        }
    }

    /// The names [`DatasetFormat::parse`] reads (`v3` is `v3.0` too).
    pub const NAMES: [&'static str; 2] = ["v3.0", "v2.1"];

    /// Parses `v3.0` or `v2.1`.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "v3.0" | "v3" => Some(DatasetFormat::V3_0),
            "v2.1" => Some(DatasetFormat::V2_1),
            _ => None,
        }
    }

    /// The data file of episode `index` stored at (chunk, file), relative to the root.
    pub fn data_file(self, episode_index: u64, (chunk, file): (u64, u64)) -> String {
        match self {
            DatasetFormat::V3_0 => format!("data/chunk-{chunk:03}/file-{file:03}.parquet"),
            DatasetFormat::V2_1 => format!("data/chunk-{chunk:03}/episode_{episode_index:06}.parquet"),
        }
    }
}

impl std::str::FromStr for DatasetFormat {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::parse(s).ok_or_else(|| format!("unknown dataset format '{s}'; use v3.0 or v2.1"))
    }
}

/// Path template of v2.1 data files.
pub const DATA_PATH_V2_1: &str = "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet";

/// What a dataset holds: fixed when it is created.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetSpec {
    /// On-disk layout.
    pub format: DatasetFormat,
    /// Frames per second (25 for fovea recordings, SPEC §4).
    pub fps: u32,
    /// `robot_type` in info.json.
    pub robot_type: String,
    /// Cameras stored, each as `observation.images.<name>`.
    pub cameras: Vec<Camera>,
    /// Image size (width, height).
    pub image_size: (u32, u32),
    /// Images stored as AV1 video (v3.0 only) instead of PNG in parquet.
    pub video: bool,
    /// The simulation scene that recorded it ([`fovea_sim::SCENE_VERSION`]), stored in
    /// [`FOVEA_META_PATH`]; `None` for data from elsewhere.
    pub scene_version: Option<String>,
    /// Names of the `observation.environment_state` components: the task's
    /// ([`fovea_sim::Task::env_state_names`]); their count is the feature's dimension.
    pub env_state_names: Vec<String>,
    /// The simulated task that recorded it (`thread-needle`, …), stored in
    /// [`FOVEA_META_PATH`]; `None` for data from elsewhere.
    pub task: Option<fovea_sim::Task>,
    /// Noise the scripted expert executed on top of its recorded (clean) actions, stored in
    /// [`FOVEA_META_PATH`]; `None`: clean demonstrations.
    pub action_noise: Option<fovea_sim::expert::ActionNoise>,
}

/// fovea's own metadata beside LeRobot's (LeRobot warns about unknown info.json fields, so
/// they live in their own file): `{"scene_version": ..., "task": ..., "action_noise": ...}`.
pub const FOVEA_META_PATH: &str = "meta/fovea.json";

/// Where one episode's frames of a video feature are: file (chunk, index) and time span.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoRef {
    /// Chunk and file index of the MP4.
    pub file: (u64, u64),
    /// First and last timestamp of the episode in the file, seconds.
    pub span_s: (f64, f64),
}

/// Path of a video file of feature `key`, relative to the root.
pub fn video_file(key: &str, (chunk, file): (u64, u64)) -> String {
    format!("videos/{key}/chunk-{chunk:03}/file-{file:03}.mp4")
}

/// The keys of the vector features of a frame, in column order.
pub const VECTOR_KEYS: [&str; 8] = [
    features::STATE,
    features::ENVIRONMENT_STATE,
    features::ACTION,
    features::LEFT_EYE,
    features::RIGHT_EYE,
    features::LEFT_ARM_POSE,
    features::RIGHT_ARM_POSE,
    features::MIDDLE_ARM_POSE,
];

/// The vector features of a frame of `spec`, with their dimensions and component names (the
/// environment state's come from the task, through the spec).
pub(crate) fn vector_features(spec: &DatasetSpec) -> Vec<(&'static str, usize, Vec<String>)> {
    let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let pose: Vec<String> = (0..16).map(|i| format!("m{}{}", i / 4, i % 4)).collect();
    let env_state = spec.env_state_names.clone();
    vec![
        (features::STATE, 21, names(&ACTUATOR_NAMES)),
        (features::ENVIRONMENT_STATE, env_state.len(), env_state),
        (features::ACTION, 21, names(&ACTUATOR_NAMES)),
        (features::LEFT_EYE, 2, names(&["x", "y"])),
        (features::RIGHT_EYE, 2, names(&["x", "y"])),
        (features::LEFT_ARM_POSE, 16, pose.clone()),
        (features::RIGHT_ARM_POSE, 16, pose.clone()),
        (features::MIDDLE_ARM_POSE, 16, pose),
    ]
}

/// The static key of a vector feature, if `name` is one.
pub fn vector_feature_key(name: &str) -> Option<&'static str> {
    VECTOR_KEYS.into_iter().find(|k| *k == name)
}

/// One recorded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// One image per camera of the spec.
    pub images: BTreeMap<Camera, Image>,
    /// The vector features by key (see the module's feature list), each of its dimension.
    pub vectors: BTreeMap<&'static str, Vec<f32>>,
}

impl Frame {
    /// A frame of a demonstration, keyed as the datasets store it: what the robot saw
    /// (`observation`), the joint targets commanded from it, the gaze of each eye (normalised,
    /// SPEC §3) and the end-effector poses (left TCP, right TCP, camera optical centre; 4×4
    /// row-major world transforms).
    pub fn recorded(
        observation: fovea_sim::Observation,
        action: &[f32],
        left_eye: [f32; 2],
        right_eye: [f32; 2],
        ee_poses: &[[f32; 16]; 3],
    ) -> Frame {
        let mut vectors: BTreeMap<&'static str, Vec<f32>> = BTreeMap::new();
        vectors.insert(features::STATE, observation.state.to_vec());
        vectors.insert(features::ENVIRONMENT_STATE, observation.environment_state.to_vec());
        vectors.insert(features::ACTION, action.to_vec());
        vectors.insert(features::LEFT_EYE, left_eye.to_vec());
        vectors.insert(features::RIGHT_EYE, right_eye.to_vec());
        vectors.insert(features::LEFT_ARM_POSE, ee_poses[0].to_vec());
        vectors.insert(features::RIGHT_ARM_POSE, ee_poses[1].to_vec());
        vectors.insert(features::MIDDLE_ARM_POSE, ee_poses[2].to_vec());
        Frame { images: observation.images, vectors }
    }
}

/// One row of the episode table.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeRecord {
    /// Index of the episode.
    pub episode_index: u64,
    /// Task strings of the episode.
    pub tasks: Vec<String>,
    /// Frames.
    pub length: u64,
    /// Data file of the episode: chunk and file index.
    pub data_file: (u64, u64),
    /// Global frame index range `[from, to)`.
    pub dataset_range: (u64, u64),
    /// Per-feature statistics of the episode.
    pub stats: BTreeMap<String, FeatureStats>,
    /// Video features of the episode, by feature key (empty for PNG datasets).
    pub videos: BTreeMap<String, VideoRef>,
    /// The simulation seed the episode was recorded with, when known (a `seed` column of the
    /// episode table; LeRobot ignores it).
    pub seed: Option<u64>,
}
