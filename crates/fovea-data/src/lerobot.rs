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

use crate::format::{
    file_err, vector_features, video_file, DatasetError, DatasetFormat, DatasetSpec, EpisodeRecord, Frame,
    VideoRef, CHUNKS_SIZE, DATA_PATH, DATA_PATH_V2_1, EPISODES_PATH, FOVEA_META_PATH, VIDEO_PATH,
};
use crate::stats::{aggregate, FeatureStats, StatsAccumulator};
use crate::stats::{scalar_stats, stats_json};
use crate::tables::{
    episodes_batch, image_struct_fields, read_parquet, tasks_batch, write_parquet, write_parquet_batches,
    write_parquet_streamed,
};
use arrow_array::{
    ArrayRef, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, RecordBatch, StringArray,
    StructArray,
};
use arrow_schema::{DataType, Field, Schema};
use fovea_sim::image::write_atomic;
use serde_json::{json, Value};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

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
