//! Opening, describing and validating LeRobot datasets (codebase v3.0 and v2.1).

use crate::features;
use crate::format::{
    vector_feature_key, video_file, BoxedError, DatasetError, DatasetFormat, DatasetSpec, EpisodeRecord,
    Frame, EPISODES_PATH, FOVEA_META_PATH,
};
use crate::stats::FeatureStats;
use crate::tables::{
    column, episode_stats, episode_videos, parquet_column_names, read_parquet, read_parquet_columns,
    read_parquet_rows,
};
use arrow_array::{
    Array, BinaryArray, FixedSizeListArray, Float32Array, Int64Array, ListArray, StringArray, StructArray,
};
use fovea_sim::Image;
use fovea_sim::{Camera, Task};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// A dataset on disk: its metadata, loaded.
#[derive(Clone, Debug)]
pub struct Dataset {
    /// Root folder.
    pub root: PathBuf,
    /// `meta/info.json`.
    pub info: Value,
    /// The committed episodes (as many as `info.json` counts).
    pub episodes: Vec<EpisodeRecord>,
    /// Task strings by task index.
    pub tasks: Vec<String>,
    /// fovea's own metadata (`meta/fovea.json`; all `None` when absent).
    pub fovea_meta: FoveaMeta,
    /// What fovea reads of `info.json`, typed (checked when the dataset is opened).
    fields: InfoFields,
}

/// What `fovea dataset info` prints: the root, then the format, robot, scene version, size,
/// cameras, features and tasks, a line each.
impl std::fmt::Display for Dataset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let spec = self.spec();
        let frames = self.total_frames();
        writeln!(f, "{}", self.root.display())?;
        writeln!(f, "  format     LeRobot {}", self.info["codebase_version"].as_str().unwrap_or("?"))?;
        writeln!(f, "  robot      {}", spec.robot_type)?;
        let scene = self.scene_version().unwrap_or("not recorded");
        writeln!(f, "  scene      {scene} (this fovea simulates {})", fovea_sim::SCENE_VERSION)?;
        writeln!(f, "  episodes   {}", self.episodes.len())?;
        writeln!(
            f,
            "  frames     {frames} at {} fps ({:.1} s)",
            spec.fps,
            frames as f64 / spec.fps.max(1) as f64
        )?;
        let cameras: Vec<&str> = spec.cameras.iter().map(|c| c.name()).collect();
        let (width, height) = spec.image_size;
        writeln!(f, "  cameras    {} at {width}x{height}", cameras.join(", "))?;
        if let Some(features) = self.info["features"].as_object() {
            writeln!(f, "  features")?;
            for (k, v) in features {
                writeln!(f, "    {k:<36} {} {}", v["dtype"].as_str().unwrap_or("?"), v["shape"])?;
            }
        }
        write!(f, "  tasks")?;
        for (i, t) in self.tasks.iter().enumerate() {
            write!(f, "\n    {i}: {t}")?;
        }
        Ok(())
    }
}

/// The keys of `meta/info.json` the spec is made of, typed: a dataset without one of them (or
/// with one of another type) fails to open with a message naming the file and the key.
#[derive(Clone, Debug, serde::Deserialize)]
struct InfoFields {
    fps: u32,
    /// LeRobot allows `null` here.
    robot_type: Option<String>,
    features: std::collections::BTreeMap<String, FeatureField>,
}

/// One entry of `info.json`'s `features`.
#[derive(Clone, Debug, serde::Deserialize)]
struct FeatureField {
    dtype: String,
    shape: Vec<u64>,
}

impl InfoFields {
    /// Parses and checks `info` (images have a shape of at least (height, width)).
    fn read(info: &Value, path: &Path) -> Result<InfoFields, DatasetError> {
        let fields: InfoFields = serde_json::from_value(info.clone())
            .map_err(|e| err(path, format!("{e}: not the info.json of a LeRobot dataset")))?;
        for (key, f) in &fields.features {
            if key.starts_with("observation.images.") && f.shape.len() < 2 {
                return Err(err(
                    path,
                    format!("features.{key}.shape {:?} is not (height, width, channels)", f.shape),
                ));
            }
        }
        Ok(fields)
    }
}

/// `meta/fovea.json` ([`FOVEA_META_PATH`]): what fovea records beside LeRobot's metadata.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
pub struct FoveaMeta {
    /// The simulation scene that recorded the dataset.
    #[serde(default)]
    pub scene_version: Option<String>,
    /// The simulated task that recorded it.
    #[serde(default)]
    pub task: Option<Task>,
    /// The noise its scripted expert executed.
    #[serde(default)]
    pub action_noise: Option<fovea_sim::expert::ActionNoise>,
}

/// `meta/fovea.json`, or nothing recorded when the dataset was not written by fovea. A file
/// that does not parse (not JSON, an unknown task) is an error naming the file and the key.
fn read_fovea_meta(root: &Path) -> Result<FoveaMeta, DatasetError> {
    let path = root.join(FOVEA_META_PATH);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            serde_json::from_str(&text).map_err(|e| err(&path, format!("not valid fovea metadata ({e})")))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(FoveaMeta::default()),
        Err(e) => Err(err(&path, e.to_string())),
    }
}

fn err(path: &Path, cause: impl Into<BoxedError>) -> DatasetError {
    DatasetError::File { path: path.to_path_buf(), source: cause.into() }
}

impl Dataset {
    /// Reads the metadata of the dataset at `root`.
    pub fn open(root: &Path) -> Result<Self, DatasetError> {
        let info_path = root.join("meta/info.json");
        let text = std::fs::read_to_string(&info_path)
            .map_err(|e| err(&info_path, format!("{e}: is this a LeRobot dataset folder?")))?;
        let info: Value =
            serde_json::from_str(&text).map_err(|e| err(&info_path, format!("not valid JSON ({e})")))?;
        let version = info["codebase_version"].as_str().unwrap_or("?");
        let format = DatasetFormat::parse(version).ok_or_else(|| {
            err(
                &info_path,
                format!("codebase_version {version} is not supported (fovea reads v3.0 and v2.1)"),
            )
        })?;
        let total =
            info["total_episodes"].as_u64().ok_or_else(|| err(&info_path, "no total_episodes"))? as usize;
        let fields = InfoFields::read(&info, &info_path)?;
        if format == DatasetFormat::V2_1 {
            return Self::open_v2_1(root, info, fields, total);
        }

        let tasks_path = root.join("meta/tasks.parquet");
        let mut tasks: Vec<(i64, String)> = Vec::new();
        for b in read_parquet(&tasks_path)? {
            let idx = column::<Int64Array>(&b, "task_index", &tasks_path)?;
            let names = column::<StringArray>(&b, "task", &tasks_path)?;
            for i in 0..b.num_rows() {
                tasks.push((idx.value(i), names.value(i).to_string()));
            }
        }
        tasks.sort();

        let ep_path = root.join(EPISODES_PATH);
        let mut episodes = Vec::new();
        for b in read_parquet(&ep_path)? {
            let int = |name: &str| column::<Int64Array>(&b, name, &ep_path);
            let (index, length) = (int("episode_index")?, int("length")?);
            let (chunk, file) = (int("data/chunk_index")?, int("data/file_index")?);
            let (from, to) = (int("dataset_from_index")?, int("dataset_to_index")?);
            let task_lists = column::<ListArray>(&b, "tasks", &ep_path)?;
            for i in 0..b.num_rows() {
                let list = task_lists.value(i);
                let names = list
                    .as_any()
                    .downcast_ref::<StringArray>()
                    .ok_or_else(|| err(&ep_path, "tasks are not strings"))?;
                episodes.push(EpisodeRecord {
                    episode_index: index.value(i) as u64,
                    tasks: (0..names.len()).map(|k| names.value(k).to_string()).collect(),
                    length: length.value(i) as u64,
                    data_file: (chunk.value(i) as u64, file.value(i) as u64),
                    dataset_range: (from.value(i) as u64, to.value(i) as u64),
                    stats: episode_stats(&b, i),
                    videos: episode_videos(&b, i),
                    seed: b
                        .column_by_name("seed")
                        .and_then(|c| c.as_any().downcast_ref::<Int64Array>())
                        .filter(|c| c.is_valid(i))
                        .map(|c| c.value(i) as u64),
                });
            }
        }
        episodes.sort_by_key(|e| e.episode_index);
        // Tasks only grow: those beyond info.json's count came with an uncommitted episode.
        tasks.truncate(info["total_tasks"].as_u64().unwrap_or(u64::MAX) as usize);
        if episodes.len() < total {
            return Err(err(
                &ep_path,
                format!("{} episodes listed but info.json counts {total}", episodes.len()),
            ));
        }
        // Rows beyond info.json's count belong to an episode whose commit was interrupted.
        episodes.truncate(total);
        Ok(Dataset {
            root: root.to_path_buf(),
            info,
            episodes,
            tasks: tasks.into_iter().map(|(_, t)| t).collect(),
            fovea_meta: read_fovea_meta(root)?,
            fields,
        })
    }

    fn open_v2_1(root: &Path, info: Value, fields: InfoFields, total: usize) -> Result<Self, DatasetError> {
        let read_lines = |name: &str| -> Result<Vec<Value>, DatasetError> {
            let path = root.join("meta").join(name);
            let text = std::fs::read_to_string(&path).map_err(|e| err(&path, e.to_string()))?;
            text.lines()
                .filter(|l| !l.trim().is_empty())
                .enumerate()
                .map(|(i, l)| {
                    serde_json::from_str(l)
                        .map_err(|e| err(&path, format!("line {}: not valid JSON ({e})", i + 1)))
                })
                .collect()
        };
        let mut tasks: Vec<(u64, String)> = read_lines("tasks.jsonl")?
            .iter()
            .map(|t| {
                (t["task_index"].as_u64().unwrap_or(0), t["task"].as_str().unwrap_or_default().to_string())
            })
            .collect();
        tasks.sort();
        tasks.truncate(info["total_tasks"].as_u64().unwrap_or(u64::MAX) as usize);
        let mut stats_by_episode = std::collections::HashMap::new();
        if root.join("meta/episodes_stats.jsonl").is_file() {
            for row in read_lines("episodes_stats.jsonl")? {
                let index = row["episode_index"].as_u64().unwrap_or(u64::MAX);
                let mut stats = std::collections::BTreeMap::new();
                for (key, s) in row["stats"].as_object().cloned().unwrap_or_default() {
                    let flat = |v: &Value| -> Vec<f64> { flatten(v) };
                    stats.insert(
                        key,
                        FeatureStats {
                            min: flat(&s["min"]),
                            max: flat(&s["max"]),
                            mean: flat(&s["mean"]),
                            std: flat(&s["std"]),
                            count: flatten(&s["count"]).first().copied().unwrap_or(0.0) as u64,
                        },
                    );
                }
                stats_by_episode.insert(index, stats);
            }
        }
        let chunks_size = info["chunks_size"].as_u64().unwrap_or(1000).max(1);
        let mut rows = read_lines("episodes.jsonl")?;
        rows.sort_by_key(|r| r["episode_index"].as_u64().unwrap_or(u64::MAX));
        let mut episodes = Vec::new();
        let mut from = 0;
        for r in rows.into_iter().take(total) {
            let index = r["episode_index"].as_u64().unwrap_or(0);
            let length = r["length"].as_u64().unwrap_or(0);
            episodes.push(EpisodeRecord {
                episode_index: index,
                tasks: r["tasks"]
                    .as_array()
                    .map(|a| a.iter().filter_map(|t| t.as_str().map(String::from)).collect())
                    .unwrap_or_default(),
                length,
                data_file: (index / chunks_size, index % chunks_size),
                dataset_range: (from, from + length),
                stats: stats_by_episode.remove(&index).unwrap_or_default(),
                videos: Default::default(),
                seed: r["seed"].as_u64(),
            });
            from += length;
        }
        if episodes.len() < total {
            return Err(err(
                &root.join("meta/episodes.jsonl"),
                format!("{} episodes listed but info.json counts {total}", episodes.len()),
            ));
        }
        Ok(Dataset {
            root: root.to_path_buf(),
            info,
            episodes,
            tasks: tasks.into_iter().map(|(_, t)| t).collect(),
            fovea_meta: read_fovea_meta(root)?,
            fields,
        })
    }

    /// The on-disk format.
    pub fn format(&self) -> DatasetFormat {
        DatasetFormat::parse(self.info["codebase_version"].as_str().unwrap_or_default()).unwrap_or_default()
    }

    /// The spec the dataset was written with.
    pub fn spec(&self) -> DatasetSpec {
        let image = |c: &Camera| self.fields.features.get(&features::image(c.name()));
        let cameras: Vec<Camera> = Camera::ALL.into_iter().filter(|c| image(c).is_some()).collect();
        let first = cameras.first().and_then(image);
        let video = first.is_some_and(|f| f.dtype == "video");
        // Checked at open: an image feature's shape is (height, width, channels).
        let (w, h) = first.map_or((0, 0), |f| (f.shape[1] as u32, f.shape[0] as u32));
        DatasetSpec {
            format: self.format(),
            fps: self.fields.fps,
            robot_type: self.fields.robot_type.clone().unwrap_or_default(),
            cameras,
            image_size: (w, h),
            video,
            scene_version: self.fovea_meta.scene_version.clone(),
            env_state_names: self.env_state_names(),
            task: self.fovea_meta.task,
            action_noise: self.fovea_meta.action_noise,
        }
    }

    /// The simulated task that recorded the dataset, if it says.
    pub fn task(&self) -> Option<Task> {
        self.fovea_meta.task
    }

    /// Names of the `observation.environment_state` components as info.json declares them
    /// (`s0`, `s1`, … where it gives only a shape, as the original's datasets do).
    pub fn env_state_names(&self) -> Vec<String> {
        let f = &self.info["features"][features::ENVIRONMENT_STATE];
        if let Some(names) = f["names"].as_array() {
            return names.iter().map(|n| n.as_str().unwrap_or_default().to_string()).collect();
        }
        // No feature, no components; one without a shape does not open.
        let dim = self
            .fields
            .features
            .get(features::ENVIRONMENT_STATE)
            .and_then(|f| f.shape.first())
            .copied()
            .unwrap_or(0);
        (0..dim).map(|i| format!("s{i}")).collect()
    }

    /// The simulation scene version that recorded the dataset, if it says.
    pub fn scene_version(&self) -> Option<&str> {
        self.fovea_meta.scene_version.as_deref()
    }

    /// True when `info.json` declares the feature (`left_eye`, `observation.state`, …).
    pub fn has_feature(&self, name: &str) -> bool {
        self.info["features"].get(name).is_some()
    }

    /// `meta/stats.json`: per-feature statistics over the whole dataset (image statistics per
    /// channel).
    pub fn stats(&self) -> Result<std::collections::BTreeMap<String, FeatureStats>, DatasetError> {
        let path = self.root.join("meta/stats.json");
        let text = std::fs::read_to_string(&path)
            .map_err(|e| err(&path, format!("{e}: training normalises with these statistics (fovea and LeRobot write them with every episode)")))?;
        let v: Value = serde_json::from_str(&text).map_err(|e| err(&path, format!("not JSON: {e}")))?;
        let obj = v.as_object().ok_or_else(|| err(&path, "not a JSON object"))?;
        Ok(obj
            .iter()
            .map(|(key, s)| {
                let count = flatten(&s["count"]).first().copied().unwrap_or(0.0) as u64;
                let stats = FeatureStats {
                    min: flatten(&s["min"]),
                    max: flatten(&s["max"]),
                    mean: flatten(&s["mean"]),
                    std: flatten(&s["std"]),
                    count,
                };
                (key.clone(), stats)
            })
            .collect())
    }

    /// Total frames committed.
    pub fn total_frames(&self) -> u64 {
        self.episodes.last().map_or(0, |e| e.dataset_range.1)
    }

    fn data_path(&self, e: &EpisodeRecord) -> PathBuf {
        self.root.join(self.format().data_file(e.episode_index, e.data_file))
    }

    fn episode(&self, episode_index: u64) -> Result<&EpisodeRecord, DatasetError> {
        self.episodes.iter().find(|e| e.episode_index == episode_index).ok_or_else(|| {
            err(&self.root, format!("no episode {episode_index} (the dataset has {})", self.episodes.len()))
        })
    }

    /// The frames of one episode, images decoded, in frame order.
    pub fn read_frames(&self, episode_index: u64) -> Result<Vec<Frame>, DatasetError> {
        let mut by_episode = self.read_file_frames(&[self.episode(episode_index)?], true)?;
        Ok(by_episode.remove(&episode_index).unwrap_or_default())
    }

    /// The frames of one episode without their images (vectors only): nothing is decoded.
    pub fn read_vectors(&self, episode_index: u64) -> Result<Vec<Frame>, DatasetError> {
        let mut by_episode = self.read_file_frames(&[self.episode(episode_index)?], false)?;
        Ok(by_episode.remove(&episode_index).unwrap_or_default())
    }

    /// The images of one frame of an episode, decoding that frame only: its row of the
    /// parquet file (PNG), or one frame of each video.
    pub fn read_frame_images(
        &self,
        episode_index: u64,
        frame: usize,
    ) -> Result<std::collections::BTreeMap<Camera, Image>, DatasetError> {
        let e = self.episode(episode_index)?;
        if frame >= e.length as usize {
            return Err(err(
                &self.root,
                format!("episode {episode_index} has {} frames, not {}", e.length, frame + 1),
            ));
        }
        let spec = self.spec();
        let mut out = std::collections::BTreeMap::new();
        if spec.video {
            for cam in &spec.cameras {
                let key = format!("observation.images.{cam}");
                let r = e.videos.get(&key).ok_or_else(|| {
                    err(&self.root, format!("episode {episode_index} has no video for {key}"))
                })?;
                let at_s = r.span_s.0 + frame as f64 / spec.fps as f64;
                let file = self.root.join(video_file(&key, r.file));
                let mut one = crate::video::decode(&file, at_s, 1, spec.image_size)?;
                out.insert(*cam, one.pop().ok_or_else(|| err(&file, format!("no frame at {at_s:.3} s")))?);
            }
            return Ok(out);
        }
        // The row: files may pack several episodes (LeRobot's writer), so find it by index.
        let path = self.data_path(e);
        let mut row = None;
        let mut seen = 0usize;
        for b in read_parquet_columns(&path, Some(&["episode_index"]))? {
            let episodes = column::<Int64Array>(&b, "episode_index", &path)?;
            let mut k = 0;
            for i in 0..b.num_rows() {
                if episodes.value(i) as u64 == episode_index {
                    if k == frame {
                        row = Some(seen + i);
                        break;
                    }
                    k += 1;
                }
            }
            if row.is_some() {
                break;
            }
            seen += b.num_rows();
        }
        let row =
            row.ok_or_else(|| err(&path, format!("no row for frame {frame} of episode {episode_index}")))?;
        let names: Vec<String> = spec.cameras.iter().map(|c| format!("observation.images.{c}")).collect();
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        let batches = read_parquet_rows(&path, &names, row, 1)?;
        let b = batches.first().ok_or_else(|| err(&path, format!("row {row} is missing")))?;
        for cam in &spec.cameras {
            let col = column::<StructArray>(b, &format!("observation.images.{cam}"), &path)?;
            let bytes = col
                .column_by_name("bytes")
                .and_then(|c| c.as_any().downcast_ref::<BinaryArray>())
                .ok_or_else(|| err(&path, format!("observation.images.{cam} has no PNG bytes")))?;
            out.insert(
                *cam,
                decode_png(bytes.value(0)).map_err(|m| err(&path, format!("{cam} frame {frame}: {m}")))?,
            );
        }
        Ok(out)
    }

    /// The frames of every episode, in episode order; each data file is read once even when
    /// it holds many episodes (LeRobot's writer packs them).
    pub fn for_each_episode(
        &self,
        mut f: impl FnMut(&EpisodeRecord, Vec<Frame>) -> Result<(), DatasetError>,
    ) -> Result<(), DatasetError> {
        let mut k = 0;
        while k < self.episodes.len() {
            let path = self.data_path(&self.episodes[k]);
            let mut end = k + 1;
            while end < self.episodes.len() && self.data_path(&self.episodes[end]) == path {
                end += 1;
            }
            let group: Vec<&EpisodeRecord> = self.episodes[k..end].iter().collect();
            let mut frames = self.read_file_frames(&group, true)?;
            for e in group {
                f(e, frames.remove(&e.episode_index).unwrap_or_default())?;
            }
            k = end;
        }
        Ok(())
    }

    /// Decodes the frames of `episodes`, which must share one data file.
    fn read_file_frames(
        &self,
        episodes: &[&EpisodeRecord],
        with_images: bool,
    ) -> Result<std::collections::HashMap<u64, Vec<Frame>>, DatasetError> {
        let Some(first) = episodes.first() else { return Ok(Default::default()) };
        let path = self.data_path(first);
        let spec = self.spec();
        let mut out: std::collections::HashMap<u64, Vec<Frame>> =
            episodes.iter().map(|e| (e.episode_index, Vec::with_capacity(e.length as usize))).collect();
        // Video features: each episode's span of its MP4, decoded up front.
        let mut decoded: std::collections::HashMap<(u64, Camera), Vec<Image>> = Default::default();
        let spec = DatasetSpec { cameras: if with_images { spec.cameras } else { vec![] }, ..spec };
        if spec.video {
            for e in episodes {
                for cam in &spec.cameras {
                    let key = format!("observation.images.{cam}");
                    let r = e.videos.get(&key).ok_or_else(|| {
                        err(&self.root, format!("episode {} has no video for {key}", e.episode_index))
                    })?;
                    let file = self.root.join(video_file(&key, r.file));
                    let frames = crate::video::decode(&file, r.span_s.0, e.length as usize, spec.image_size)?;
                    decoded.insert((e.episode_index, *cam), frames);
                }
            }
        }
        let batches = if with_images {
            read_parquet(&path)?
        } else {
            let image_columns: Vec<String> =
                self.spec().cameras.iter().map(|c| format!("observation.images.{c}")).collect();
            let names = parquet_column_names(&path)?;
            let keep: Vec<&str> =
                names.iter().map(String::as_str).filter(|n| !image_columns.iter().any(|c| c == n)).collect();
            read_parquet_columns(&path, Some(&keep))?
        };
        for b in batches {
            let episode = column::<Int64Array>(&b, "episode_index", &path)?;
            let mut images = Vec::new();
            for cam in spec.cameras.iter().filter(|_| !spec.video) {
                let col = column::<StructArray>(&b, &format!("observation.images.{cam}"), &path)?;
                let bytes = col
                    .column_by_name("bytes")
                    .and_then(|c| c.as_any().downcast_ref::<BinaryArray>())
                    .ok_or_else(|| err(&path, format!("observation.images.{cam} has no PNG bytes")))?;
                images.push((*cam, bytes.clone()));
            }
            let mut vectors = Vec::new();
            let schema = b.schema();
            for field in schema.fields() {
                if let Some(list) = b
                    .column_by_name(field.name())
                    .and_then(|c| c.as_any().downcast_ref::<FixedSizeListArray>())
                {
                    if let Some(key) = vector_feature_key(field.name()) {
                        vectors.push((key, list.clone()));
                    }
                }
            }
            for row in 0..b.num_rows() {
                let index = episode.value(row) as u64;
                let Some(frames) = out.get_mut(&index) else { continue };
                let mut frame = Frame { images: Default::default(), vectors: Default::default() };
                for cam in spec.cameras.iter().filter(|_| spec.video) {
                    let image =
                        decoded.get(&(index, *cam)).and_then(|v| v.get(frames.len())).ok_or_else(|| {
                            err(&path, format!("episode {index} has more frames than its {cam} video"))
                        })?;
                    frame.images.insert(*cam, image.clone());
                }
                for (cam, bytes) in &images {
                    frame.images.insert(
                        *cam,
                        decode_png(bytes.value(row))
                            .map_err(|m| err(&path, format!("{cam} frame {row}: {m}")))?,
                    );
                }
                for (key, list) in &vectors {
                    let v = list.value(row);
                    let v = v
                        .as_any()
                        .downcast_ref::<Float32Array>()
                        .ok_or_else(|| err(&path, format!("'{key}' is not float32")))?;
                    frame.vectors.insert(key, v.values().to_vec());
                }
                frames.push(frame);
            }
        }
        Ok(out)
    }

    /// Files under `data/` that no committed episode refers to (left by an interrupted run).
    pub fn orphans(&self) -> Vec<PathBuf> {
        let mut known: std::collections::HashSet<PathBuf> =
            self.episodes.iter().map(|e| self.data_path(e)).collect();
        for e in &self.episodes {
            known.extend(e.videos.iter().map(|(key, r)| self.root.join(video_file(key, r.file))));
        }
        // data/chunk-*/FILE and videos/KEY/chunk-*/FILE.
        let mut chunk_dirs: Vec<PathBuf> = list_dirs(&self.root.join("data"));
        for key_dir in list_dirs(&self.root.join("videos")) {
            chunk_dirs.extend(list_dirs(&key_dir));
        }
        let mut out = Vec::new();
        for chunk in chunk_dirs {
            let Ok(files) = std::fs::read_dir(&chunk) else { continue };
            for f in files.flatten() {
                // Hidden files are the temporaries of an interrupted atomic write: no reader
                // looks at them, and `remove_orphans` deletes them too.
                let hidden = f.file_name().to_string_lossy().starts_with('.');
                if !hidden && f.path().is_file() && !known.contains(&f.path()) {
                    out.push(f.path());
                }
            }
        }
        out.sort();
        out
    }

    /// Temporary files of interrupted atomic writes, anywhere under `data/` and `meta/`.
    pub fn temporaries(&self) -> Vec<PathBuf> {
        /// `.NAME.tmpPID…` of a process that still runs (an episode's spool lives as long
        /// as the episode: a second writer or `validate --repair` must not take it away).
        fn written_by_a_live_process(name: &str) -> bool {
            let pid: String = name
                .rsplit(".tmp")
                .next()
                .unwrap_or_default()
                .chars()
                .take_while(char::is_ascii_digit)
                .collect();
            !pid.is_empty() && pid != std::process::id().to_string() && Path::new("/proc").join(&pid).exists()
        }
        fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
            let Ok(entries) = std::fs::read_dir(dir) else { return };
            for e in entries.flatten() {
                let p = e.path();
                if p.is_dir() {
                    walk(&p, out);
                } else if e.file_name().to_string_lossy().starts_with('.')
                    && e.file_name().to_string_lossy().contains(".tmp")
                    && !written_by_a_live_process(&e.file_name().to_string_lossy())
                {
                    out.push(p);
                }
            }
        }
        let mut out = Vec::new();
        for dir in ["data", "meta", "videos"] {
            walk(&self.root.join(dir), &mut out);
        }
        out
    }

    /// Deletes [`Dataset::orphans`] and [`Dataset::temporaries`].
    pub fn remove_orphans(&self) -> Result<usize, DatasetError> {
        let mut orphans = self.orphans();
        orphans.extend(self.temporaries());
        for p in &orphans {
            std::fs::remove_file(p).map_err(|e| err(p, e.to_string()))?;
        }
        Ok(orphans.len())
    }

    /// Checks the dataset; returns what is wrong (empty when it is valid).
    pub fn validate(&self) -> Vec<String> {
        let mut problems = Vec::new();
        let mut expected_from = 0;
        for e in &self.episodes {
            if e.dataset_range.0 != expected_from || e.dataset_range.1 - e.dataset_range.0 != e.length {
                problems.push(format!(
                    "episode {}: frame range {:?} does not follow on from {expected_from} with length {}",
                    e.episode_index, e.dataset_range, e.length
                ));
            }
            expected_from = e.dataset_range.1;
        }
        // A data file may hold several episodes (LeRobot's writer packs them): read each file
        // once and count its frames per episode.
        let mut by_file: std::collections::BTreeMap<PathBuf, Vec<&EpisodeRecord>> = Default::default();
        for e in &self.episodes {
            by_file.entry(self.data_path(e)).or_default().push(e);
        }
        for (path, episodes) in by_file {
            let batches = match read_parquet_columns(&path, Some(&["episode_index"])) {
                Ok(b) => b,
                Err(x) => {
                    let ids: Vec<u64> = episodes.iter().map(|e| e.episode_index).collect();
                    problems.push(format!("episodes {ids:?}: {x}"));
                    continue;
                }
            };
            let mut counts: std::collections::HashMap<u64, u64> = Default::default();
            for b in &batches {
                match column::<Int64Array>(b, "episode_index", &path) {
                    Ok(c) => c.values().iter().for_each(|v| *counts.entry(*v as u64).or_default() += 1),
                    Err(x) => problems.push(x.to_string()),
                }
            }
            for e in episodes {
                let got = counts.get(&e.episode_index).copied().unwrap_or(0);
                if got != e.length {
                    problems.push(format!(
                        "episode {}: {} holds {got} of its frames, the episode table says {}",
                        e.episode_index,
                        path.display(),
                        e.length
                    ));
                }
            }
        }
        for e in &self.episodes {
            for (key, r) in &e.videos {
                let file = self.root.join(video_file(key, r.file));
                if !file.is_file() {
                    problems.push(format!(
                        "episode {}: video {} is missing",
                        e.episode_index,
                        file.display()
                    ));
                }
            }
        }
        let total_frames = self.info["total_frames"].as_u64().unwrap_or(u64::MAX);
        if total_frames != expected_from {
            problems
                .push(format!("info.json counts {total_frames} frames, the episodes hold {expected_from}"));
        }
        if self.info["total_tasks"].as_u64() != Some(self.tasks.len() as u64) {
            problems.push(format!(
                "info.json counts {} tasks, tasks.parquet holds {}",
                self.info["total_tasks"],
                self.tasks.len()
            ));
        }
        if !self.root.join("meta/stats.json").is_file() {
            problems.push("meta/stats.json is missing (LeRobot's trainer needs it)".into());
        }
        for o in self.orphans() {
            problems.push(format!("{} belongs to no committed episode (interrupted run; `fovea dataset validate --repair` removes it)", o.display()));
        }
        problems
    }
}

/// The sub-folders of `dir` (none if it does not exist).
fn list_dirs(dir: &Path) -> Vec<PathBuf> {
    std::fs::read_dir(dir)
        .map(|r| r.flatten().map(|e| e.path()).filter(|p| p.is_dir()).collect())
        .unwrap_or_default()
}

/// All numbers of a nested JSON array, in order (image stats are stored as (3, 1, 1)).
fn flatten(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(flatten).collect(),
        Value::Number(n) => n.as_f64().into_iter().collect(),
        _ => vec![],
    }
}

/// Decodes an RGB (or RGBA/grey, converted) 8-bit PNG.
pub fn decode_png(bytes: &[u8]) -> Result<Image, String> {
    let mut decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder.read_info().map_err(|e| format!("not a PNG ({e})"))?;
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).map_err(|e| format!("corrupt PNG ({e})"))?;
    let (w, h) = (info.width, info.height);
    let data = &buf[..info.buffer_size()];
    let rgb = match info.color_type {
        png::ColorType::Rgb => data.to_vec(),
        png::ColorType::Rgba => data.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        png::ColorType::Grayscale => data.iter().flat_map(|g| [*g, *g, *g]).collect(),
        png::ColorType::GrayscaleAlpha => data.chunks(2).flat_map(|p| [p[0], p[0], p[0]]).collect(),
        other => return Err(format!("unsupported PNG colour type {other:?}")),
    };
    Ok(Image { width: w, height: h, rgb })
}
