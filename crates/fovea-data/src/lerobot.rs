//! LeRobot datasets, codebase v3.0, as Python LeRobot 0.6.1 reads them (NOTES.md has the
//! measured details).
//!
//! ```text
//! ROOT/
//!   meta/info.json                       format, fps, features, totals, path templates
//!   meta/stats.json                      min/max/mean/std/count per feature (images per channel)
//!   meta/tasks.parquet                   task_index, with the task string as the pandas index
//!   meta/episodes/chunk-000/file-000.parquet   one row per episode: length, data file,
//!                                              dataset_from/to_index, per-episode stats
//!   data/chunk-CCC/file-FFF.parquet      frames; fovea writes one file per episode
//! ```
//!
//! Crash safety: an episode's frames are written to a temporary file and renamed into
//! `data/`; then the episode table, the stats, the tasks and last `info.json` (the commit
//! point) are each replaced atomically. A run killed at any moment leaves whole episodes only:
//! at worst an episode whose data file landed but whose `info.json` did not, which
//! [`DatasetWriter::open_or_create`] and `fovea dataset validate --repair` roll back.

use crate::features;
use crate::stats::{aggregate, FeatureStats, StatsAccumulator};
use arrow_array::builder::{ListBuilder, StringBuilder};
use arrow_array::{
    Array, ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Float64Array, Int64Array, ListArray,
    RecordBatch, StringArray, StructArray,
};
use arrow_schema::{DataType, Field, Fields, Schema};
use fovea_sim::image::write_atomic;
use fovea_sim::robot::ACTUATOR_NAMES;
use fovea_sim::{Camera, Image};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::arrow::ArrowWriter;
use parquet::basic::Compression;
use parquet::file::properties::WriterProperties;
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
}

/// An error of any kind, kept as its cause.
pub type BoxedError = Box<dyn std::error::Error + Send + Sync>;

fn file_err(path: &Path, e: impl Into<BoxedError>) -> DatasetError {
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
    pub task: Option<String>,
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
fn vector_features(spec: &DatasetSpec) -> Vec<(&'static str, usize, Vec<String>)> {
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

/// Writes episodes into a LeRobot v3.0 dataset, creating it or appending to it.
pub struct DatasetWriter {
    root: PathBuf,
    spec: DatasetSpec,
    episodes: Vec<EpisodeRecord>,
    tasks: Vec<String>,
    pending: Option<Pending>,
    row_group_image_bytes: u64,
}

/// Image bytes per parquet row group when an episode is written (what is in memory at once,
/// two or three times over in Arrow's and the writer's buffers), by default.
pub const ROW_GROUP_IMAGE_BYTES: u64 = 4 << 20;

/// Rows per row group for rows of `row_bytes` image bytes: about `target` bytes a group,
/// between 1 and 1024 rows (1024 without images).
pub fn rows_per_group(row_bytes: u64, target: u64) -> usize {
    (target / row_bytes.max(1)).clamp(1, 1024) as usize
}

/// The episode being recorded: its vector features in memory (about 0.5 KB a frame), its
/// images streamed out of memory as they arrive ([`crate::spool`]).
struct Pending {
    vectors: Vec<BTreeMap<&'static str, Vec<f32>>>,
    images: PendingImages,
}

enum PendingImages {
    /// A spec without cameras.
    None,
    /// Frames still arriving.
    Streaming(crate::spool::ImageStream),
    /// Streamed out and committed to their spool or videos; kept when writing the parquet
    /// failed, so that the commit can be tried again.
    Streamed(crate::spool::Streamed),
}

impl DatasetWriter {
    /// Opens the dataset at `root` for appending (its spec must equal `spec`), or creates it.
    /// Rolls back a half-committed episode left by an interrupted run.
    pub fn open_or_create(root: &Path, mut spec: DatasetSpec) -> Result<Self, DatasetError> {
        // Canonical camera order, so that the order given on the command line does not matter.
        spec.cameras.sort();
        spec.cameras.dedup();
        let refuse = |message: String| Err(DatasetError::Mismatch { root: root.to_path_buf(), message });
        if spec.video && spec.format == DatasetFormat::V2_1 {
            return refuse(
                "video features are written for v3.0 only; drop --video or use --format v3.0".into(),
            );
        }
        if spec.video && (spec.image_size.0 < 64 || spec.image_size.1 < 64) {
            return refuse(format!(
                "the AV1 encoder needs images of at least 64x64, these are {}x{}; store PNG instead",
                spec.image_size.0, spec.image_size.1
            ));
        }
        let mut w = DatasetWriter {
            root: root.to_path_buf(),
            spec,
            episodes: vec![],
            tasks: vec![],
            pending: None,
            row_group_image_bytes: ROW_GROUP_IMAGE_BYTES,
        };
        if root.join("meta/info.json").is_file() {
            let existing = crate::reader::Dataset::open(root)?;
            let on_disk = existing.spec();
            if on_disk != w.spec {
                return Err(DatasetError::Mismatch {
                    root: root.to_path_buf(),
                    message: format!("it holds {on_disk:?}, this run writes {:?}", w.spec),
                });
            }
            w.episodes = existing.episodes.clone();
            w.tasks = existing.tasks.clone();
            // Roll back what an interrupted commit left: files of the uncommitted episode, and
            // metadata (episode table, tasks, stats) that already counted it.
            existing.remove_orphans()?;
            w.write_meta()?;
        } else {
            std::fs::create_dir_all(root.join("meta")).map_err(|e| file_err(root, e))?;
            w.write_meta()?;
        }
        Ok(w)
    }

    /// Image bytes per parquet row group (default [`ROW_GROUP_IMAGE_BYTES`]): smaller bounds
    /// the memory a commit of large frames takes, larger makes fewer groups.
    pub fn with_row_group_image_bytes(mut self, bytes: u64) -> Self {
        self.row_group_image_bytes = bytes;
        self
    }

    /// Episodes committed so far.
    pub fn episodes(&self) -> &[EpisodeRecord] {
        &self.episodes
    }

    /// Frames committed so far.
    pub fn total_frames(&self) -> u64 {
        self.episodes.last().map_or(0, |e| e.dataset_range.1)
    }

    /// Adds a frame to the episode being recorded. Its images leave memory at once (see
    /// [`crate::spool`]); a failure there (a full disk) is returned here or at the commit, and
    /// drops the whole episode: the next frame starts a new one. A frame that does not fit the
    /// spec is refused and changes nothing.
    pub fn add_frame(&mut self, mut frame: Frame) -> Result<(), DatasetError> {
        for cam in &self.spec.cameras {
            let img =
                frame.images.get(cam).ok_or_else(|| DatasetError::BadFrame(format!("no image for {cam}")))?;
            if (img.width, img.height) != self.spec.image_size {
                return Err(DatasetError::BadFrame(format!(
                    "{cam} image is {}x{}, the dataset stores {}x{}",
                    img.width, img.height, self.spec.image_size.0, self.spec.image_size.1
                )));
            }
        }
        let mut vectors = BTreeMap::new();
        for (key, dim, _) in vector_features(&self.spec) {
            let v = frame.vectors.remove(key).ok_or_else(|| DatasetError::BadFrame(format!("no '{key}'")))?;
            if v.len() != dim {
                return Err(DatasetError::BadFrame(format!(
                    "'{key}' has {} values, expected {dim}",
                    v.len()
                )));
            }
            vectors.insert(key, v);
        }
        if self.pending.is_none() {
            self.pending = Some(self.start_episode()?);
        }
        let pending = self.pending.as_mut().expect("started above");
        match &mut pending.images {
            PendingImages::Streaming(stream) => {
                let images =
                    self.spec.cameras.iter().map(|c| frame.images.remove(c).expect("checked")).collect();
                if let Err(e) = stream.push(images) {
                    self.pending = None; // the images are lost with the stream
                    return Err(e);
                }
            }
            PendingImages::None => {}
            PendingImages::Streamed(_) => {
                return Err(DatasetError::BadFrame(
                    "the episode's commit failed and waits for a retry (finish_episode) or a discard".into(),
                ))
            }
        }
        pending.vectors.push(vectors);
        Ok(())
    }

    /// The streams of the next episode's images.
    fn start_episode(&self) -> Result<Pending, DatasetError> {
        let episode_index = self.episodes.len() as u64;
        let data_file = (episode_index / CHUNKS_SIZE, episode_index % CHUNKS_SIZE);
        let images = if self.spec.cameras.is_empty() {
            PendingImages::None
        } else {
            let sink = if self.spec.video {
                let paths = self
                    .spec
                    .cameras
                    .iter()
                    .map(|c| self.root.join(video_file(&format!("observation.images.{c}"), data_file)))
                    .collect();
                crate::spool::Sink::Videos(paths, self.spec.fps)
            } else {
                let name = format!(".spool-{episode_index:06}.tmp{}", std::process::id());
                crate::spool::Sink::Spool(self.root.join("data").join(name))
            };
            PendingImages::Streaming(crate::spool::ImageStream::start(
                self.spec.cameras.len(),
                self.spec.image_size,
                sink,
            )?)
        };
        Ok(Pending { vectors: vec![], images })
    }

    /// Frames of the episode being recorded.
    pub fn pending_frames(&self) -> usize {
        self.pending.as_ref().map_or(0, |p| p.vectors.len())
    }

    /// Replaces one vector feature of a recorded, uncommitted frame: what is known only at
    /// the end of an episode (teleoperation's gaze, synchronised at save).
    pub fn set_pending_vector(
        &mut self,
        frame: usize,
        key: &str,
        values: &[f32],
    ) -> Result<(), DatasetError> {
        let row =
            self.pending.as_mut().and_then(|p| p.vectors.get_mut(frame)).ok_or_else(|| {
                DatasetError::BadFrame(format!("no recorded frame {frame} to set '{key}' of"))
            })?;
        let slot =
            row.get_mut(key).ok_or_else(|| DatasetError::BadFrame(format!("no vector feature '{key}'")))?;
        if slot.len() != values.len() {
            return Err(DatasetError::BadFrame(format!(
                "'{key}' has {} values, got {}",
                slot.len(),
                values.len()
            )));
        }
        slot.copy_from_slice(values);
        Ok(())
    }

    /// Drops the episode being recorded (a failed or redone episode), its streamed images too.
    pub fn discard_episode(&mut self) {
        self.pending = None;
    }

    /// Commits the episode being recorded under `task`; returns its index. When writing its
    /// parquet file or the metadata fails (a full disk), the episode stays pending: free the
    /// space and call this again, or discard it. When streaming its images out failed, the
    /// episode is gone ([`Self::pending_frames`] is 0).
    pub fn finish_episode(&mut self, task: &str, seed: Option<u64>) -> Result<u64, DatasetError> {
        let Some(pending) = self.pending.as_mut().filter(|p| !p.vectors.is_empty()) else {
            return Err(DatasetError::BadFrame("an episode needs at least one frame".into()));
        };
        if let PendingImages::Streaming(_) = pending.images {
            let PendingImages::Streaming(stream) =
                std::mem::replace(&mut pending.images, PendingImages::None)
            else {
                unreachable!()
            };
            match stream.commit() {
                Ok(streamed) => pending.images = PendingImages::Streamed(streamed),
                Err(e) => {
                    self.pending = None; // what was streamed is gone
                    return Err(e);
                }
            }
        }
        let pending = self.pending.as_ref().expect("checked above");
        let episode_index = self.episodes.len() as u64;
        // A new task is only recorded once the episode's files are written (no phantom tasks).
        let known_task = self.tasks.iter().position(|t| t == task);
        let task_index = known_task.unwrap_or(self.tasks.len()) as i64;
        let from = self.total_frames();
        let length = pending.vectors.len() as u64;
        let data_file = (episode_index / CHUNKS_SIZE, episode_index % CHUNKS_SIZE);
        let path = self.root.join(self.spec.format.data_file(episode_index, data_file));
        let stats = self.write_episode_parquet(&path, pending, episode_index, task_index, from)?;
        let mut videos = BTreeMap::new();
        if self.spec.video {
            let span = (0.0, length as f64 / self.spec.fps as f64);
            for cam in &self.spec.cameras {
                videos
                    .insert(format!("observation.images.{cam}"), VideoRef { file: data_file, span_s: span });
            }
        }
        if known_task.is_none() {
            self.tasks.push(task.to_string());
        }
        self.episodes.push(EpisodeRecord {
            episode_index,
            tasks: vec![task.to_string()],
            length,
            data_file,
            dataset_range: (from, from + length),
            stats,
            videos,
            seed,
        });
        if let Err(e) = self.write_meta() {
            // Not committed (info.json, the commit point, still counts the episodes before):
            // forget it here too and keep it pending, so that a retry writes it again.
            self.episodes.pop();
            if known_task.is_none() {
                self.tasks.pop();
            }
            return Err(e);
        }
        self.pending = None; // removes the spool
        Ok(episode_index)
    }

    /// Appends a committed episode of another dataset with the same spec (`source`), copying
    /// its data and video files under the next episode index and renumbering its
    /// `episode_index`, `index` and `task_index` columns; its per-feature statistics are kept
    /// (those of the renumbered columns recomputed), so the aggregated statistics stay exact.
    /// Returns the new episode index.
    pub fn append_episode_from(
        &mut self,
        source: &crate::reader::Dataset,
        record: &EpisodeRecord,
    ) -> Result<u64, DatasetError> {
        if source.spec() != self.spec {
            return Err(DatasetError::Mismatch {
                root: source.root.clone(),
                message: format!("it holds {:?}, the dataset it joins {:?}", source.spec(), self.spec),
            });
        }
        if self.pending_frames() > 0 {
            return Err(DatasetError::BadFrame(
                "finish the episode being recorded before appending another".into(),
            ));
        }
        let task = record.tasks.first().cloned().unwrap_or_default();
        let episode_index = self.episodes.len() as u64;
        let known_task = self.tasks.iter().position(|t| *t == task);
        let task_index = known_task.unwrap_or(self.tasks.len()) as i64;
        let from = self.total_frames();
        let n = record.length as usize;
        let data_file = (episode_index / CHUNKS_SIZE, episode_index % CHUNKS_SIZE);
        let source_path =
            source.root.join(self.spec.format.data_file(record.episode_index, record.data_file));
        let batches = read_parquet(&source_path)?;
        let rows: usize = batches.iter().map(|b| b.num_rows()).sum();
        if rows != n {
            return Err(DatasetError::File {
                path: source_path,
                source: format!("holds {rows} frames, the episode table says {n}").into(),
            });
        }
        let renumbered: [(&str, Vec<i64>); 3] = [
            ("episode_index", vec![episode_index as i64; n]),
            ("index", (from as i64..from as i64 + n as i64).collect()),
            ("task_index", vec![task_index; n]),
        ];
        let mut stats = record.stats.clone();
        for (key, values) in &renumbered {
            stats.insert(key.to_string(), scalar_stats(values.iter().map(|v| *v as f64)));
        }
        // The reader may hand the file back in several batches: renumber each at its offset.
        let mut out = Vec::with_capacity(batches.len());
        let mut offset = 0;
        for batch in &batches {
            let schema = batch.schema();
            let mut columns = batch.columns().to_vec();
            for (key, values) in &renumbered {
                let i = schema.index_of(key).map_err(|e| file_err(&source_path, e))?;
                columns[i] = Arc::new(Int64Array::from(values[offset..offset + batch.num_rows()].to_vec()));
            }
            offset += batch.num_rows();
            out.push(
                RecordBatch::try_new(schema, columns).map_err(|e| DatasetError::BadFrame(e.to_string()))?,
            );
        }
        let mut videos = BTreeMap::new();
        for (key, video) in &record.videos {
            let (from_path, to_path) =
                (source.root.join(video_file(key, video.file)), self.root.join(video_file(key, data_file)));
            let bytes = std::fs::read(&from_path).map_err(|e| file_err(&from_path, e))?;
            if let Some(dir) = to_path.parent() {
                std::fs::create_dir_all(dir).map_err(|e| file_err(dir, e))?;
            }
            write_atomic(&to_path, &bytes).map_err(|e| file_err(&to_path, e))?;
            videos.insert(key.clone(), VideoRef { file: data_file, span_s: video.span_s });
        }
        let path = self.root.join(self.spec.format.data_file(episode_index, data_file));
        write_parquet_batches(&path, &out)?;
        if known_task.is_none() {
            self.tasks.push(task.clone());
        }
        self.episodes.push(EpisodeRecord {
            episode_index,
            tasks: vec![task],
            length: record.length,
            data_file,
            dataset_range: (from, from + record.length),
            stats,
            videos,
            seed: record.seed,
        });
        self.write_meta()?;
        Ok(episode_index)
    }

    /// Writes the pending episode's parquet file in row groups of [`rows_per_group`] (images
    /// read back from the spool group by group); returns the episode's per-feature statistics.
    fn write_episode_parquet(
        &self,
        path: &Path,
        pending: &Pending,
        episode_index: u64,
        task_index: i64,
        from: u64,
    ) -> Result<BTreeMap<String, FeatureStats>, DatasetError> {
        let n = pending.vectors.len();
        let streamed = match &pending.images {
            PendingImages::Streamed(s) => Some(s),
            _ => None,
        };
        let mut fields = Vec::new();
        let mut stats = BTreeMap::new();
        if let Some(s) = streamed.filter(|s| s.frames != n) {
            return Err(DatasetError::BadFrame(format!(
                "{} frames of images for {n} frames of vectors",
                s.frames
            )));
        }
        for (c, cam) in self.spec.cameras.iter().enumerate() {
            let key = format!("observation.images.{cam}");
            let streamed = streamed.expect("a spec with cameras streams its images");
            stats.insert(key.clone(), streamed.stats[c].clone());
            if !self.spec.video {
                fields.push(Field::new(key, DataType::Struct(image_struct_fields()), true));
            }
        }
        let item = Arc::new(Field::new("item", DataType::Float32, true));
        for (key, dim, _) in vector_features(&self.spec) {
            let mut acc = StatsAccumulator::new(dim);
            for row in &pending.vectors {
                acc.push(&row[key].iter().map(|x| *x as f64).collect::<Vec<_>>());
            }
            stats.insert(key.to_string(), acc.finish());
            fields.push(Field::new(key, DataType::FixedSizeList(item.clone(), dim as i32), true));
        }
        let fps = self.spec.fps as f64;
        let timestamp = |i: usize| (i as f64 / fps) as f32;
        // Each int64 column's value at row i, of (i, episode_index, from, task_index).
        type RowValue = fn(usize, u64, u64, i64) -> i64;
        let scalars: [(&str, RowValue); 4] = [
            ("frame_index", |i, _, _, _| i as i64),
            ("episode_index", |_, e, _, _| e as i64),
            ("index", |i, _, from, _| (from + i as u64) as i64),
            ("task_index", |_, _, _, t| t),
        ];
        stats.insert("timestamp".into(), scalar_stats((0..n).map(|i| timestamp(i) as f64)));
        fields.push(Field::new("timestamp", DataType::Float32, true));
        for (key, value) in scalars {
            stats.insert(
                key.into(),
                scalar_stats((0..n).map(|i| value(i, episode_index, from, task_index) as f64)),
            );
            fields.push(Field::new(key, DataType::Int64, true));
        }
        let mut metadata = HashMap::new();
        metadata.insert("huggingface".to_string(), self.huggingface_metadata().to_string());
        let schema = Arc::new(Schema::new(fields).with_metadata(metadata));
        let bad = |e: arrow_schema::ArrowError| DatasetError::BadFrame(e.to_string());
        let spool = streamed.and_then(|s| s.spool.as_ref());
        let rows = rows_per_group(spool.map_or(0, |s| s.bytes() / n as u64), self.row_group_image_bytes);
        let batch = |a: usize| -> Result<RecordBatch, DatasetError> {
            let b = (a + rows).min(n);
            let mut columns: Vec<ArrayRef> = Vec::new();
            if let Some(spool) = spool {
                for pngs in spool.read(a, b)? {
                    let bytes = BinaryArray::from_iter_values(pngs.iter().map(|p| p.as_slice()));
                    let paths = StringArray::from(vec![None::<&str>; b - a]);
                    let arr = StructArray::try_new(
                        image_struct_fields(),
                        vec![Arc::new(bytes), Arc::new(paths)],
                        None,
                    )
                    .map_err(bad)?;
                    columns.push(Arc::new(arr));
                }
            }
            for (key, dim, _) in vector_features(&self.spec) {
                let values: Vec<f32> =
                    pending.vectors[a..b].iter().flat_map(|row| row[key].iter().copied()).collect();
                let arr = FixedSizeListArray::try_new(
                    item.clone(),
                    dim as i32,
                    Arc::new(Float32Array::from(values)),
                    None,
                )
                .map_err(bad)?;
                columns.push(Arc::new(arr));
            }
            columns.push(Arc::new(Float32Array::from((a..b).map(timestamp).collect::<Vec<_>>())));
            for (_, value) in scalars {
                columns.push(Arc::new(Int64Array::from(
                    (a..b).map(|i| value(i, episode_index, from, task_index)).collect::<Vec<_>>(),
                )));
            }
            RecordBatch::try_new(schema.clone(), columns).map_err(bad)
        };
        write_parquet_streamed(path, schema.clone(), (0..n).step_by(rows).map(batch))?;
        Ok(stats)
    }

    /// Datasets' `features` schema for the parquet files (lets v2.1 readers type the columns).
    fn huggingface_metadata(&self) -> Value {
        let mut features = serde_json::Map::new();
        for cam in self.spec.cameras.iter().filter(|_| !self.spec.video) {
            features.insert(format!("observation.images.{cam}"), json!({"_type": "Image"}));
        }
        for (key, dim, _) in vector_features(&self.spec) {
            features.insert(
                key.into(),
                json!({"feature": {"dtype": "float32", "_type": "Value"}, "length": dim, "_type": "Sequence"}),
            );
        }
        features.insert("timestamp".into(), json!({"dtype": "float32", "_type": "Value"}));
        for key in ["frame_index", "episode_index", "index", "task_index"] {
            features.insert(key.into(), json!({"dtype": "int64", "_type": "Value"}));
        }
        json!({"info": {"features": features}})
    }

    /// The `features` of info.json.
    pub fn info_features(spec: &DatasetSpec) -> Value {
        let mut f = serde_json::Map::new();
        let (w, h) = spec.image_size;
        for cam in &spec.cameras {
            let mut feature =
                json!({"dtype": "image", "shape": [h, w, 3], "names": ["height", "width", "channels"]});
            if spec.video {
                feature["dtype"] = json!("video");
                feature["info"] = json!({
                    "video.height": h, "video.width": w, "video.codec": crate::video::CODEC,
                    "video.pix_fmt": "yuv420p", "video.is_depth_map": false, "video.fps": spec.fps,
                    "video.channels": 3, "has_audio": false
                });
            }
            f.insert(format!("observation.images.{cam}"), feature);
        }
        for (key, dim, names) in vector_features(spec) {
            f.insert(key.into(), json!({"dtype": "float32", "shape": [dim], "names": names}));
        }
        f.insert("timestamp".into(), json!({"dtype": "float32", "shape": [1], "names": null}));
        for key in ["frame_index", "episode_index", "index", "task_index"] {
            f.insert(key.into(), json!({"dtype": "int64", "shape": [1], "names": null}));
        }
        Value::Object(f)
    }

    fn write_meta(&self) -> Result<(), DatasetError> {
        let root = &self.root;
        match self.spec.format {
            DatasetFormat::V3_0 => {
                write_parquet(&root.join(EPISODES_PATH), &episodes_batch(&self.episodes)?)?;
                write_parquet(&root.join("meta/tasks.parquet"), &tasks_batch(&self.tasks)?)?;
            }
            DatasetFormat::V2_1 => self.write_jsonl_meta()?,
        }
        let mut stats = serde_json::Map::new();
        if !self.episodes.is_empty() {
            for key in self.episodes[0].stats.keys() {
                let parts: Vec<FeatureStats> =
                    self.episodes.iter().filter_map(|e| e.stats.get(key).cloned()).collect();
                if let Some(s) = aggregate(&parts) {
                    stats.insert(key.clone(), stats_json(key, &s));
                }
            }
        }
        let stats_path = root.join("meta/stats.json");
        write_atomic(&stats_path, Value::Object(stats).to_string().as_bytes())
            .map_err(|e| file_err(&stats_path, e))?;
        let total_frames = self.total_frames();
        let n = self.episodes.len();
        let mut info = json!({
            "codebase_version": self.spec.format.codebase_version(),
            "robot_type": self.spec.robot_type,
            "total_episodes": n,
            "total_frames": total_frames,
            "total_tasks": self.tasks.len(),
            "chunks_size": CHUNKS_SIZE,
            "data_files_size_in_mb": 100,
            "video_files_size_in_mb": 200,
            "fps": self.spec.fps,
            "splits": {"train": format!("0:{n}")},
            "data_path": DATA_PATH,
            "video_path": if self.spec.video { json!(VIDEO_PATH) } else { Value::Null },
            "features": Self::info_features(&self.spec),
        });
        if self.spec.scene_version.is_some() || self.spec.task.is_some() {
            let path = root.join(FOVEA_META_PATH);
            let mut meta = json!({ "scene_version": self.spec.scene_version, "task": self.spec.task });
            if let Some(noise) = &self.spec.action_noise {
                meta["action_noise"] = json!(noise);
            }
            write_atomic(&path, meta.to_string().as_bytes()).map_err(|e| file_err(&path, e))?;
        }
        if self.spec.format == DatasetFormat::V2_1 {
            info["data_path"] = json!(DATA_PATH_V2_1);
            info["total_videos"] = json!(0);
            info["total_chunks"] = json!((n as u64).div_ceil(CHUNKS_SIZE).max(1));
            if let Some(o) = info.as_object_mut() {
                o.remove("data_files_size_in_mb");
                o.remove("video_files_size_in_mb");
            }
        }
        let info_path = root.join("meta/info.json");
        write_atomic(&info_path, serde_json::to_string_pretty(&info).unwrap_or_default().as_bytes())
            .map_err(|e| file_err(&info_path, e))
    }
}

impl DatasetWriter {
    /// v2.1 metadata: episodes, tasks and per-episode stats as JSON lines.
    fn write_jsonl_meta(&self) -> Result<(), DatasetError> {
        let lines = |rows: Vec<Value>| rows.iter().map(|r| r.to_string() + "\n").collect::<String>();
        let episodes = self
            .episodes
            .iter()
            .map(|e| {
                let mut row = json!({"episode_index": e.episode_index, "tasks": e.tasks, "length": e.length});
                if let Some(seed) = e.seed {
                    row["seed"] = json!(seed);
                }
                row
            })
            .collect();
        let tasks = self.tasks.iter().enumerate().map(|(i, t)| json!({"task_index": i, "task": t})).collect();
        let stats = self
            .episodes
            .iter()
            .map(|e| {
                let s: serde_json::Map<String, Value> =
                    e.stats.iter().map(|(k, v)| (k.clone(), stats_json(k, v))).collect();
                json!({"episode_index": e.episode_index, "stats": s})
            })
            .collect();
        for (name, rows) in
            [("episodes.jsonl", episodes), ("tasks.jsonl", tasks), ("episodes_stats.jsonl", stats)]
        {
            let path = self.root.join("meta").join(name);
            write_atomic(&path, lines(rows).as_bytes()).map_err(|e| file_err(&path, e))?;
        }
        Ok(())
    }
}

/// Image statistics over every 4th pixel in each direction, channels in [0, 1].
pub(crate) fn image_stats(img: &Image, acc: &mut StatsAccumulator) {
    for y in (0..img.height).step_by(4) {
        for x in (0..img.width).step_by(4) {
            let p = img.pixel(x, y);
            acc.push(&[p[0] as f64 / 255.0, p[1] as f64 / 255.0, p[2] as f64 / 255.0]);
        }
    }
}

fn scalar_stats(values: impl Iterator<Item = f64>) -> FeatureStats {
    let mut acc = StatsAccumulator::new(1);
    values.for_each(|v| acc.push(&[v]));
    acc.finish()
}

/// stats.json entry: images as (3, 1, 1) arrays, everything else flat.
pub(crate) fn stats_json(key: &str, s: &FeatureStats) -> Value {
    let shape = |v: &[f64]| -> Value {
        if key.starts_with("observation.images.") {
            json!(v.iter().map(|x| json!([[x]])).collect::<Vec<_>>())
        } else {
            json!(v)
        }
    };
    json!({"min": shape(&s.min), "max": shape(&s.max), "mean": shape(&s.mean), "std": shape(&s.std), "count": [s.count]})
}

pub(crate) fn image_struct_fields() -> Fields {
    Fields::from(vec![Field::new("bytes", DataType::Binary, true), Field::new("path", DataType::Utf8, true)])
}

const STAT_NAMES: [&str; 5] = ["min", "max", "mean", "std", "count"];

fn episodes_batch(episodes: &[EpisodeRecord]) -> Result<RecordBatch, DatasetError> {
    let int = |f: &dyn Fn(&EpisodeRecord) -> u64| -> ArrayRef {
        Arc::new(Int64Array::from(episodes.iter().map(|e| f(e) as i64).collect::<Vec<_>>()))
    };
    let mut tasks = ListBuilder::new(StringBuilder::new());
    for e in episodes {
        for t in &e.tasks {
            tasks.values().append_value(t);
        }
        tasks.append(true);
    }
    let mut fields = vec![
        Field::new("episode_index", DataType::Int64, true),
        Field::new("tasks", DataType::List(Arc::new(Field::new("item", DataType::Utf8, true))), true),
        Field::new("length", DataType::Int64, true),
        Field::new("data/chunk_index", DataType::Int64, true),
        Field::new("data/file_index", DataType::Int64, true),
        Field::new("dataset_from_index", DataType::Int64, true),
        Field::new("dataset_to_index", DataType::Int64, true),
        Field::new("meta/episodes/chunk_index", DataType::Int64, true),
        Field::new("meta/episodes/file_index", DataType::Int64, true),
    ];
    let mut columns: Vec<ArrayRef> = vec![
        int(&|e| e.episode_index),
        Arc::new(tasks.finish()),
        int(&|e| e.length),
        int(&|e| e.data_file.0),
        int(&|e| e.data_file.1),
        int(&|e| e.dataset_range.0),
        int(&|e| e.dataset_range.1),
        int(&|_| 0),
        int(&|_| 0),
    ];
    if episodes.iter().any(|e| e.seed.is_some()) {
        fields.push(Field::new("seed", DataType::Int64, true));
        let seeds: Vec<Option<i64>> = episodes.iter().map(|e| e.seed.map(|v| v as i64)).collect();
        columns.push(Arc::new(Int64Array::from(seeds)));
    }
    let video_keys: Vec<String> =
        episodes.first().map(|e| e.videos.keys().cloned().collect()).unwrap_or_default();
    for key in &video_keys {
        let refs: Vec<Option<&VideoRef>> = episodes.iter().map(|e| e.videos.get(key)).collect();
        for (name, pick) in [("chunk_index", 0usize), ("file_index", 1)] {
            fields.push(Field::new(format!("videos/{key}/{name}"), DataType::Int64, true));
            let v: Vec<i64> = refs
                .iter()
                .map(|r| r.map_or(0, |r| if pick == 0 { r.file.0 } else { r.file.1 }) as i64)
                .collect();
            columns.push(Arc::new(Int64Array::from(v)));
        }
        for (name, pick) in [("from_timestamp", 0usize), ("to_timestamp", 1)] {
            fields.push(Field::new(format!("videos/{key}/{name}"), DataType::Float64, true));
            let v: Vec<f64> = refs
                .iter()
                .map(|r| r.map_or(0.0, |r| if pick == 0 { r.span_s.0 } else { r.span_s.1 }))
                .collect();
            columns.push(Arc::new(Float64Array::from(v)));
        }
    }
    let keys: Vec<String> = episodes.first().map(|e| e.stats.keys().cloned().collect()).unwrap_or_default();
    for key in keys {
        for stat in STAT_NAMES {
            let mut b = ListBuilder::new(arrow_array::builder::Float64Builder::new());
            for e in episodes {
                let s = e.stats.get(&key);
                let values: Vec<f64> = match (s, stat) {
                    (Some(s), "min") => s.min.clone(),
                    (Some(s), "max") => s.max.clone(),
                    (Some(s), "mean") => s.mean.clone(),
                    (Some(s), "std") => s.std.clone(),
                    (Some(s), _) => vec![s.count as f64],
                    (None, _) => vec![],
                };
                b.values().append_slice(&values);
                b.append(true);
            }
            let col: ListArray = b.finish();
            fields.push(Field::new(
                format!("stats/{key}/{stat}"),
                DataType::List(Arc::new(Field::new("item", DataType::Float64, true))),
                true,
            ));
            columns.push(Arc::new(col));
        }
    }
    RecordBatch::try_new(Arc::new(Schema::new(fields)), columns)
        .map_err(|e| DatasetError::BadFrame(e.to_string()))
}

fn tasks_batch(tasks: &[String]) -> Result<RecordBatch, DatasetError> {
    // pandas reads "task" back as the index because of this metadata (NOTES.md): without it
    // LeRobot returns the wrong task strings.
    let pandas = json!({
        "index_columns": ["task"],
        "column_indexes": [{"name": null, "field_name": null, "pandas_type": "unicode", "numpy_type": "object", "metadata": {"encoding": "UTF-8"}}],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64", "numpy_type": "int64", "metadata": null},
            {"name": "task", "field_name": "task", "pandas_type": "unicode", "numpy_type": "object", "metadata": null}
        ],
        "creator": {"library": "fovea", "version": env!("CARGO_PKG_VERSION")},
        "pandas_version": "2.2.3"
    });
    let mut metadata = HashMap::new();
    metadata.insert("pandas".to_string(), pandas.to_string());
    let schema = Schema::new(vec![
        Field::new("task_index", DataType::Int64, true),
        Field::new("task", DataType::Utf8, true),
    ])
    .with_metadata(metadata);
    RecordBatch::try_new(
        Arc::new(schema),
        vec![
            Arc::new(Int64Array::from((0..tasks.len() as i64).collect::<Vec<_>>())),
            Arc::new(StringArray::from(tasks.to_vec())),
        ],
    )
    .map_err(|e| DatasetError::BadFrame(e.to_string()))
}

/// Writes one record batch as a parquet file, atomically.
fn write_parquet(path: &Path, batch: &RecordBatch) -> Result<(), DatasetError> {
    write_parquet_batches(path, std::slice::from_ref(batch))
}

/// Writes record batches as they come (one row group each, so that only one is in memory) into
/// one parquet file, through a temporary file that a failure removes at once.
fn write_parquet_streamed(
    path: &Path,
    schema: Arc<Schema>,
    batches: impl Iterator<Item = Result<RecordBatch, DatasetError>>,
) -> Result<(), DatasetError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let io = |action, p: &Path, e| file_err(p, fovea_sim::SimError::io(action, p, e));
    std::fs::create_dir_all(dir).map_err(|e| io("creating", dir, e))?;
    let name = path.file_name().unwrap_or_default().to_string_lossy().to_string();
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let written = (|| {
        let file = std::fs::File::create(&tmp).map_err(|e| io("writing", path, e))?;
        let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
        let mut writer = ArrowWriter::try_new(std::io::BufWriter::new(file), schema, Some(props))
            .map_err(|e| file_err(path, e))?;
        for batch in batches {
            writer.write(&batch?).map_err(|e| parquet_err(path, e))?;
            writer.flush().map_err(|e| parquet_err(path, e))?;
        }
        let file = writer.into_inner().map_err(|e| parquet_err(path, e))?;
        let file = file.into_inner().map_err(|e| io("writing", path, e.into_error()))?;
        file.sync_data().map_err(|e| io("writing", path, e))?;
        std::fs::rename(&tmp, path).map_err(|e| io("renaming into", path, e))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written
}

/// A parquet error, with the free space when it is an I/O error of a full disk.
fn parquet_err(path: &Path, e: parquet::errors::ParquetError) -> DatasetError {
    match e {
        parquet::errors::ParquetError::External(inner) => match inner.downcast::<std::io::Error>() {
            Ok(io) => file_err(path, fovea_sim::SimError::io("writing", path, *io)),
            Err(other) => file_err(path, other),
        },
        other => file_err(path, other),
    }
}

/// Writes record batches of one schema as one parquet file, atomically.
fn write_parquet_batches(path: &Path, batches: &[RecordBatch]) -> Result<(), DatasetError> {
    let first = batches.first().ok_or_else(|| file_err(path, "nothing to write"))?;
    let props = WriterProperties::builder().set_compression(Compression::SNAPPY).build();
    let mut buf = Vec::new();
    let mut writer =
        ArrowWriter::try_new(&mut buf, first.schema(), Some(props)).map_err(|e| file_err(path, e))?;
    for batch in batches {
        writer.write(batch).map_err(|e| file_err(path, e))?;
    }
    writer.close().map_err(|e| file_err(path, e))?;
    write_atomic(path, &buf).map_err(|e| file_err(path, e))
}

/// Reads every record batch of a parquet file.
pub(crate) fn read_parquet(path: &Path) -> Result<Vec<RecordBatch>, DatasetError> {
    read_parquet_columns(path, None)
}

/// Reads only the top-level columns `names` (all of them for `None`): checks that need one
/// small column do not decode the images.
pub(crate) fn read_parquet_columns(
    path: &Path,
    names: Option<&[&str]>,
) -> Result<Vec<RecordBatch>, DatasetError> {
    read_parquet_selected(path, names, None)
}

/// Rows `from..from + count` of the top-level columns `names`, decoding only the pages that
/// hold them.
pub(crate) fn read_parquet_rows(
    path: &Path,
    names: &[&str],
    from: usize,
    count: usize,
) -> Result<Vec<RecordBatch>, DatasetError> {
    read_parquet_selected(path, Some(names), Some((from, count)))
}

/// The top-level columns `names` (all for `None`) of the rows `(from, count)` (all for `None`).
fn read_parquet_selected(
    path: &Path,
    names: Option<&[&str]>,
    rows: Option<(usize, usize)>,
) -> Result<Vec<RecordBatch>, DatasetError> {
    use parquet::arrow::arrow_reader::{RowSelection, RowSelector};
    let file = std::fs::File::open(path).map_err(|e| file_err(path, e))?;
    let mut builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| file_err(path, format!("not a readable parquet file ({e})")))?;
    if let Some(names) = names {
        // Column names hold dots ("observation.state"), so select root fields by index.
        let roots: Vec<usize> = builder
            .schema()
            .fields()
            .iter()
            .enumerate()
            .filter(|(_, f)| names.contains(&f.name().as_str()))
            .map(|(i, _)| i)
            .collect();
        let mask = parquet::arrow::ProjectionMask::roots(builder.parquet_schema(), roots);
        builder = builder.with_projection(mask);
    }
    if let Some((from, count)) = rows {
        builder = builder.with_row_selection(RowSelection::from(vec![
            RowSelector::skip(from),
            RowSelector::select(count),
        ]));
    }
    let reader = builder.build().map_err(|e| file_err(path, e))?;
    reader.map(|b| b.map_err(|e| file_err(path, e))).collect()
}

/// The top-level column names of a parquet file (its metadata only).
pub(crate) fn parquet_column_names(path: &Path) -> Result<Vec<String>, DatasetError> {
    let file = std::fs::File::open(path).map_err(|e| file_err(path, e))?;
    let builder = ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(|e| file_err(path, format!("not a readable parquet file ({e})")))?;
    Ok(builder.schema().fields().iter().map(|f| f.name().to_string()).collect())
}

/// Column `name` of `batch` as a concrete array type.
pub(crate) fn column<'a, T: 'static>(
    batch: &'a RecordBatch,
    name: &str,
    path: &Path,
) -> Result<&'a T, DatasetError> {
    batch
        .column_by_name(name)
        .ok_or_else(|| file_err(path, format!("no column '{name}'")))?
        .as_any()
        .downcast_ref::<T>()
        .ok_or_else(|| file_err(path, format!("column '{name}' has an unexpected type")))
}

/// The video references stored in an episode table row (`videos/<key>/...` columns).
pub(crate) fn episode_videos(batch: &RecordBatch, row: usize) -> BTreeMap<String, VideoRef> {
    let mut out = BTreeMap::new();
    let schema = batch.schema();
    for field in schema.fields() {
        let Some(key) = field.name().strip_prefix("videos/").and_then(|r| r.strip_suffix("/chunk_index"))
        else {
            continue;
        };
        let int = |n: &str| {
            batch
                .column_by_name(&format!("videos/{key}/{n}"))
                .and_then(|c| c.as_any().downcast_ref::<Int64Array>().map(|a| a.value(row) as u64))
        };
        let float = |n: &str| {
            batch
                .column_by_name(&format!("videos/{key}/{n}"))
                .and_then(|c| c.as_any().downcast_ref::<Float64Array>().map(|a| a.value(row)))
        };
        if let (Some(c), Some(f), Some(a), Some(b)) =
            (int("chunk_index"), int("file_index"), float("from_timestamp"), float("to_timestamp"))
        {
            out.insert(key.to_string(), VideoRef { file: (c, f), span_s: (a, b) });
        }
    }
    out
}

/// The per-episode stats stored in an episode table row.
pub(crate) fn episode_stats(batch: &RecordBatch, row: usize) -> BTreeMap<String, FeatureStats> {
    let mut out: BTreeMap<String, FeatureStats> = BTreeMap::new();
    let schema = batch.schema();
    for (i, field) in schema.fields().iter().enumerate() {
        let Some(rest) = field.name().strip_prefix("stats/") else { continue };
        let Some((key, stat)) = rest.rsplit_once('/') else { continue };
        let Some(list) = batch.column(i).as_any().downcast_ref::<ListArray>() else { continue };
        let values = list.value(row);
        let Some(values) = values.as_any().downcast_ref::<Float64Array>() else { continue };
        let v: Vec<f64> = values.values().to_vec();
        let e = out.entry(key.to_string()).or_insert(FeatureStats {
            min: vec![],
            max: vec![],
            mean: vec![],
            std: vec![],
            count: 0,
        });
        match stat {
            "min" => e.min = v,
            "max" => e.max = v,
            "mean" => e.mean = v,
            "std" => e.std = v,
            "count" => e.count = v.first().copied().unwrap_or(0.0) as u64,
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::rows_per_group;

    #[test]
    fn row_groups_hold_about_the_target_bytes() {
        // 4 MiB of 100 kB rows: 41 rows.
        assert_eq!(rows_per_group(100_000, 4 << 20), 41);
        assert_eq!(rows_per_group(10 << 20, 4 << 20), 1, "a huge row is a group of its own");
        assert_eq!(rows_per_group(0, 4 << 20), 1024, "no images: the cap");
    }
}
