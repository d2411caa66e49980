//! # fovea-view
//!
//! `fovea view PATH`: a read-only browser viewer, served over HTTP on loopback, for
//!
//! - a **dataset** (LeRobot v2.1/v3.0, fovea's or the published AV-ALOHA ones): the episode
//!   list; each frame of each camera with the gaze dot of each eye; state, action and gaze
//!   curves over time; the reward-stage timeline, replayed in the simulation from the recorded
//!   joint and environment states (datasets do not store rewards);
//! - an **evaluation folder** (`fovea eval`'s): the success table with Wilson intervals, the
//!   per-episode list with its highest stage, and each episode's videos or strips.
//!
//! The page is `web/view.html` + `web/view.js`, compiled in. The JSON it reads:
//!
//! ```text
//! GET /api/target                          {"kind": "dataset"|"evaluation", ...}
//! GET /api/episode/E                       one dataset episode: series, names, stages
//! GET /api/episode/E/frame/F/CAMERA.png    one decoded frame
//! GET /media/NAME                          a file of an evaluation's media/ folder (Range requests: 206)
//! ```
//!
//! Gaze is normalised to [−1, 1], x right, y down, on the pixel-centre convention of the
//! policy (−1 is the image's left edge): pixel x = (g + 1) / 2 · width (SPEC §3).
#![warn(missing_docs)]

use axum::extract::{Path as UrlPath, State};
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use fovea_data::format::Frame;
use fovea_data::reader::Dataset;
use fovea_sim::{Camera, Env, EnvConfig, Task};
use serde_json::{json, Value};
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

const PAGE_HTML: &str = include_str!("../../../web/view.html");
const PAGE_JS: &str = include_str!("../../../web/view.js");

/// Why the viewer could not open its target or serve it.
#[derive(Debug, thiserror::Error)]
pub enum ViewError {
    /// The path is not something the viewer shows; the message says what is.
    #[error("{path}: {message}")]
    Target {
        /// The path given.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// The dataset could not be read.
    #[error(transparent)]
    Data(#[from] fovea_data::format::DatasetError),
    /// The replay of the reward stages failed.
    #[error(transparent)]
    Sim(#[from] fovea_sim::SimError),
    /// An evaluation file could not be read.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The server could not listen.
    #[error("{0}")]
    Network(String),
}

/// What `fovea view` shows.
pub enum Target {
    /// A dataset (`meta/info.json`).
    Dataset(Box<Dataset>),
    /// An evaluation folder (`summary.json` + `episodes.jsonl`).
    Evaluation(PathBuf),
}

/// Opens `path` as a dataset or an evaluation folder.
pub fn open(path: &Path) -> Result<Target, ViewError> {
    if path.join("meta/info.json").is_file() {
        return Ok(Target::Dataset(Box::new(Dataset::open(path)?)));
    }
    if path.join("summary.json").is_file() && path.join("episodes.jsonl").is_file() {
        return Ok(Target::Evaluation(path.to_path_buf()));
    }
    Err(ViewError::Target {
        path: path.to_path_buf(),
        message: "neither a dataset (meta/info.json) nor an evaluation folder (summary.json and \
                  episodes.jsonl): name a folder written by `fovea collect` or `fovea eval`"
            .into(),
    })
}

fn read_json(path: &Path) -> Result<Value, ViewError> {
    let text =
        std::fs::read_to_string(path).map_err(|source| ViewError::File { path: path.into(), source })?;
    serde_json::from_str(&text)
        .map_err(|e| ViewError::Target { path: path.into(), message: format!("not JSON ({e})") })
}

/// `/api/target`: what the page lists.
pub fn describe(target: &Target) -> Result<Value, ViewError> {
    match target {
        Target::Dataset(d) => {
            let spec = d.spec();
            let episodes: Vec<Value> = d
                .episodes
                .iter()
                .map(|e| json!({"index": e.episode_index, "length": e.length, "seed": e.seed, "tasks": e.tasks}))
                .collect();
            Ok(json!({
                "kind": "dataset",
                "root": d.root.display().to_string(),
                "fps": spec.fps,
                "task": spec.task,
                "scene_version": spec.scene_version,
                "cameras": spec.cameras.iter().map(|c| c.name()).collect::<Vec<_>>(),
                "image_size": spec.image_size,
                "video": spec.video,
                "episodes": episodes,
            }))
        }
        Target::Evaluation(dir) => {
            let episodes_path = dir.join("episodes.jsonl");
            let text = std::fs::read_to_string(&episodes_path)
                .map_err(|source| ViewError::File { path: episodes_path, source })?;
            // A torn last line (an evaluation still running, or interrupted) is left out.
            let episodes: Vec<Value> = text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
            // Regular files only, and not the hidden temporaries of an evaluation still running.
            let mut media: Vec<String> = std::fs::read_dir(dir.join("media"))
                .map(|entries| {
                    entries
                        .filter_map(|e| e.ok())
                        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
                        .filter_map(|e| e.file_name().into_string().ok())
                        .filter(|n| !n.starts_with('.'))
                        .collect()
                })
                .unwrap_or_default();
            media.sort();
            let eval = dir.join("eval.json");
            let summary = read_json(&dir.join("summary.json"))?;
            let max_stage =
                summary["info"]["task"].as_str().and_then(|t| t.parse::<Task>().ok()).map(|t| t.max_reward());
            Ok(json!({
                "kind": "evaluation",
                "root": dir.display().to_string(),
                "summary": summary,
                "max_stage": max_stage,
                "eval": if eval.is_file() { read_json(&eval)? } else { Value::Null },
                "episodes": episodes,
                "media": media,
            }))
        }
    }
}

/// The reward stage of each frame, replayed: the scene put into each frame's recorded joint
/// and environment state (at rest) and the task's reward computed there, in frame order so
/// that latched conditions (threaded) carry over as in the episode itself. The same layout
/// seed as the recording when the dataset knows it.
pub fn replay_stages(task: Task, seed: Option<u64>, frames: &[Frame]) -> Result<Vec<u8>, ViewError> {
    let mut env = Env::new(EnvConfig { task, cameras: vec![], ..Default::default() })?;
    env.reset(seed.unwrap_or(0), fovea_sim::TaskVariant::InDistribution)?;
    let mut stages = Vec::with_capacity(frames.len());
    for f in frames {
        let (Some(state), Some(env_state)) = (
            f.vectors.get(fovea_data::features::STATE),
            f.vectors.get(fovea_data::features::ENVIRONMENT_STATE),
        ) else {
            return Err(ViewError::Target {
                path: PathBuf::new(),
                message: "the frames lack observation.state or observation.environment_state".into(),
            });
        };
        env.set_state(state, env_state)?;
        stages.push(env.reward_now()?);
    }
    Ok(stages)
}

/// `/api/episode/E`: the episode's vector series (frame-major), their component names from
/// `info.json`, and the replayed reward stages (`null` with `stage_note` where they cannot be).
pub fn episode_json(dataset: &Dataset, episode_index: u64, frames: &[Frame]) -> Value {
    let record = dataset.episodes.iter().find(|e| e.episode_index == episode_index);
    let mut series = serde_json::Map::new();
    let mut names = serde_json::Map::new();
    if let Some(first) = frames.first() {
        for key in first.vectors.keys() {
            let rows: Vec<&Vec<f32>> = frames.iter().filter_map(|f| f.vectors.get(key)).collect();
            series.insert(key.to_string(), json!(rows));
            names.insert(key.to_string(), dataset.info["features"][key]["names"].clone());
        }
    }
    let task = dataset.task();
    let max_stage = task.map(Task::max_reward);
    let (stages, note) = match task {
        Some(task) => match replay_stages(task, record.and_then(|r| r.seed), frames) {
            Ok(s) => (json!(s), Value::Null),
            Err(e) => (Value::Null, json!(format!("no reward replay: {e}"))),
        },
        None => (
            Value::Null,
            json!("no reward replay: the dataset does not say which simulated task recorded it"),
        ),
    };
    json!({
        "index": episode_index,
        "length": frames.len(),
        "fps": dataset.spec().fps,
        "seed": record.and_then(|r| r.seed),
        "series": series,
        "names": names,
        "stages": stages,
        "max_stage": max_stage,
        "stage_note": note,
    })
}

/// Frames whose decoded images are kept (each camera of a frame is asked for separately).
const DECODED_FRAMES_KEPT: usize = 8;

struct ViewState {
    target: Target,
    /// The last episode's frames without images (vectors only: ~0.5 KB a frame).
    vectors: Mutex<Option<(u64, Arc<Vec<Frame>>)>>,
    /// The last frames decoded, newest last: one frame is decoded at a time, never an episode.
    images: Mutex<std::collections::VecDeque<DecodedFrame>>,
}

type ImagesOfFrame = std::collections::BTreeMap<Camera, fovea_sim::Image>;
/// (episode, frame) and its images.
type DecodedFrame = ((u64, usize), Arc<ImagesOfFrame>);

impl ViewState {
    fn dataset(&self) -> Result<&Dataset, ViewError> {
        match &self.target {
            Target::Dataset(d) => Ok(d),
            Target::Evaluation(_) => {
                Err(ViewError::Target { path: PathBuf::new(), message: "not a dataset".into() })
            }
        }
    }

    fn vectors(&self, episode: u64) -> Result<Arc<Vec<Frame>>, ViewError> {
        let d = self.dataset()?;
        let mut cache = self.vectors.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, frames)) = cache.as_ref().filter(|(e, _)| *e == episode) {
            return Ok(frames.clone());
        }
        let frames = Arc::new(d.read_vectors(episode)?);
        *cache = Some((episode, frames.clone()));
        Ok(frames)
    }

    fn images(&self, episode: u64, frame: usize) -> Result<Arc<ImagesOfFrame>, ViewError> {
        let d = self.dataset()?;
        if let Some((_, hit)) =
            self.images.lock().unwrap_or_else(|e| e.into_inner()).iter().find(|(k, _)| *k == (episode, frame))
        {
            return Ok(hit.clone());
        }
        // Decoded outside the lock: other frames' requests do not wait for this one.
        let images = Arc::new(d.read_frame_images(episode, frame)?);
        let mut cache = self.images.lock().unwrap_or_else(|e| e.into_inner());
        cache.push_back(((episode, frame), images.clone()));
        while cache.len() > DECODED_FRAMES_KEPT {
            cache.pop_front();
        }
        Ok(images)
    }
}

fn json_response(v: &Value) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], v.to_string()).into_response()
}

fn not_found(message: String) -> Response {
    (StatusCode::NOT_FOUND, message).into_response()
}

/// What the page asked for does not exist (404), or reading it failed (500).
fn error_response(e: ViewError) -> Response {
    match e {
        ViewError::Target { .. } => not_found(e.to_string()),
        other => failed(other),
    }
}

fn failed(e: impl std::fmt::Display) -> Response {
    (StatusCode::INTERNAL_SERVER_ERROR, e.to_string()).into_response()
}

async fn target_handler(State(s): State<Arc<ViewState>>) -> Response {
    match tokio::task::spawn_blocking(move || describe(&s.target)).await {
        Ok(Ok(v)) => json_response(&v),
        Ok(Err(e)) => failed(e),
        Err(e) => failed(e),
    }
}

async fn episode_handler(State(s): State<Arc<ViewState>>, UrlPath(episode): UrlPath<u64>) -> Response {
    let work = move || -> Result<Value, ViewError> {
        let frames = s.vectors(episode)?;
        Ok(episode_json(s.dataset()?, episode, &frames))
    };
    match tokio::task::spawn_blocking(work).await {
        Ok(Ok(v)) => json_response(&v),
        Ok(Err(e)) => error_response(e),
        Err(e) => failed(e),
    }
}

async fn frame_handler(
    State(s): State<Arc<ViewState>>,
    UrlPath((episode, frame, file)): UrlPath<(u64, usize, String)>,
) -> Response {
    let Some(camera) = file.strip_suffix(".png").and_then(|c| c.parse::<Camera>().ok()) else {
        return not_found(format!("{file}: ask for CAMERA.png, e.g. zed_cam_left.png"));
    };
    let work = move || -> Result<Option<Vec<u8>>, ViewError> {
        Ok(s.images(episode, frame)?.get(&camera).map(|i| i.encode_png()))
    };
    match tokio::task::spawn_blocking(work).await {
        Ok(Ok(Some(png))) => ([(header::CONTENT_TYPE, "image/png")], png).into_response(),
        Ok(Ok(None)) => not_found(format!("episode {episode} has no frame {frame} of {camera}")),
        Ok(Err(e)) => error_response(e),
        Err(e) => failed(e),
    }
}

/// The content type of a media file by its extension.
fn media_type(name: &str) -> &'static str {
    match name.rsplit('.').next().unwrap_or_default() {
        "png" => "image/png",
        "jpg" | "jpeg" => "image/jpeg",
        "gif" => "image/gif",
        "mp4" => "video/mp4",
        "json" => "application/json",
        _ => "application/octet-stream",
    }
}

/// The byte range `bytes=START-END`, `bytes=START-` or `bytes=-SUFFIX` of a `len`-byte file,
/// as an inclusive (first, last); `None` when it is malformed or lies outside the file (one
/// range only, as browsers ask for media).
pub fn byte_range(header: &str, len: u64) -> Option<(u64, u64)> {
    let spec = header.trim().strip_prefix("bytes=")?;
    if spec.contains(',') || len == 0 {
        return None;
    }
    let (first, last) = spec.split_once('-')?;
    let (first, last) = match (first.trim(), last.trim()) {
        ("", suffix) => {
            let n: u64 = suffix.parse().ok()?;
            (len.saturating_sub(n), len - 1)
        }
        (first, "") => (first.parse().ok()?, len - 1),
        (first, last) => (first.parse().ok()?, last.parse::<u64>().ok()?.min(len - 1)),
    };
    (first <= last && first < len).then_some((first, last))
}

/// A media file's response to a request with the `Range` header `range`: the whole file
/// (200), the asked part (206 with Content-Range), or 416 when the range does not fit, so
/// that browsers can seek in the rollout videos.
fn ranged(bytes: Vec<u8>, content_type: &'static str, range: Option<&str>) -> Response {
    let len = bytes.len() as u64;
    let Some(range) = range else {
        return ([(header::CONTENT_TYPE, content_type), (header::ACCEPT_RANGES, "bytes")], bytes)
            .into_response();
    };
    match byte_range(range, len) {
        Some((first, last)) => (
            StatusCode::PARTIAL_CONTENT,
            [
                (header::CONTENT_TYPE, content_type.to_string()),
                (header::ACCEPT_RANGES, "bytes".into()),
                (header::CONTENT_RANGE, format!("bytes {first}-{last}/{len}")),
            ],
            bytes[first as usize..=last as usize].to_vec(),
        )
            .into_response(),
        None => (StatusCode::RANGE_NOT_SATISFIABLE, [(header::CONTENT_RANGE, format!("bytes */{len}"))])
            .into_response(),
    }
}

async fn media_handler(
    State(s): State<Arc<ViewState>>,
    UrlPath(name): UrlPath<String>,
    headers: axum::http::HeaderMap,
) -> Response {
    let Target::Evaluation(dir) = &s.target else {
        return not_found("only an evaluation folder has media".into());
    };
    // A plain file name of media/, nothing above it.
    if name.contains('/') || name.contains('\\') || name.starts_with('.') {
        return not_found(format!("{name}: not a file of media/"));
    }
    let path = dir.join("media").join(&name);
    match tokio::task::spawn_blocking(move || std::fs::read(path)).await {
        Ok(Ok(bytes)) => {
            let range = headers.get(header::RANGE).and_then(|v| v.to_str().ok());
            ranged(bytes, media_type(&name), range)
        }
        Ok(Err(e)) => not_found(format!("media/{name}: {e}")),
        Err(e) => failed(e),
    }
}

/// A running viewer.
pub struct Viewer {
    addr: SocketAddr,
    thread: std::thread::JoinHandle<()>,
}

impl Viewer {
    /// Opens `path` and serves it on `addr` (port 0: any free one).
    pub fn start(path: &Path, addr: SocketAddr) -> Result<Viewer, ViewError> {
        let state = Arc::new(ViewState {
            target: open(path)?,
            vectors: Mutex::new(None),
            images: Mutex::new(Default::default()),
        });
        let listener = std::net::TcpListener::bind(addr)
            .map_err(|e| ViewError::Network(format!("cannot listen on {addr}: {e} (is the port in use?)")))?;
        listener.set_nonblocking(true).map_err(|e| ViewError::Network(e.to_string()))?;
        let addr = listener.local_addr().map_err(|e| ViewError::Network(e.to_string()))?;
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("fovea-view")
            .enable_all()
            .build()
            .map_err(|e| ViewError::Network(e.to_string()))?;
        let thread = std::thread::Builder::new()
            .name("fovea-view-serve".into())
            .spawn(move || {
                runtime.block_on(async move {
                    let listener = match tokio::net::TcpListener::from_std(listener) {
                        Ok(l) => l,
                        Err(e) => return tracing::error!("viewer listener: {e}"),
                    };
                    let app = Router::new()
                        .route("/", get(|| async { Html(PAGE_HTML) }))
                        .route(
                            "/view.js",
                            get(|| async {
                                ([(header::CONTENT_TYPE, "text/javascript; charset=utf-8")], PAGE_JS)
                            }),
                        )
                        .route("/api/target", get(target_handler))
                        .route("/api/episode/{episode}", get(episode_handler))
                        .route("/api/episode/{episode}/frame/{frame}/{file}", get(frame_handler))
                        .route("/media/{name}", get(media_handler))
                        .with_state(state);
                    if let Err(e) = axum::serve(listener, app).await {
                        tracing::error!("viewer: {e}");
                    }
                })
            })
            .map_err(|e| ViewError::Network(e.to_string()))?;
        Ok(Viewer { addr, thread })
    }

    /// The bound address.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Serves until the process ends.
    pub fn wait(self) {
        let _ = self.thread.join();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn byte_ranges_by_hand() {
        assert_eq!(byte_range("bytes=0-99", 1000), Some((0, 99)));
        assert_eq!(byte_range("bytes=900-", 1000), Some((900, 999)));
        assert_eq!(byte_range("bytes=-100", 1000), Some((900, 999)));
        // An end past the file is cut to it; a start past it does not fit.
        assert_eq!(byte_range("bytes=990-2000", 1000), Some((990, 999)));
        assert_eq!(byte_range("bytes=1000-", 1000), None);
        for bad in ["bytes=5-2", "bytes=a-b", "items=0-1", "bytes=0-1,5-6", "bytes=-"] {
            assert_eq!(byte_range(bad, 1000), None, "{bad}");
        }
    }

    #[test]
    fn a_ranged_request_gets_its_part_and_the_file_length() {
        let file: Vec<u8> = (0..10).collect();
        let whole = ranged(file.clone(), "video/mp4", None);
        assert_eq!(whole.status(), StatusCode::OK);
        assert_eq!(whole.headers()[header::ACCEPT_RANGES], "bytes");
        let part = ranged(file.clone(), "video/mp4", Some("bytes=2-4"));
        assert_eq!(part.status(), StatusCode::PARTIAL_CONTENT);
        assert_eq!(part.headers()[header::CONTENT_RANGE], "bytes 2-4/10");
        let outside = ranged(file, "video/mp4", Some("bytes=20-"));
        assert_eq!(outside.status(), StatusCode::RANGE_NOT_SATISFIABLE);
        assert_eq!(outside.headers()[header::CONTENT_RANGE], "bytes */10");
    }

    #[test]
    fn media_types_by_extension() {
        assert_eq!(media_type("in-distribution-900000.mp4"), "video/mp4");
        assert_eq!(media_type("strip.png"), "image/png");
        assert_eq!(media_type("noext"), "application/octet-stream");
    }

    /// Frame t holds the observation the robot acted on, so its replayed stage is the reward
    /// of the step before it; the step that reaches success follows the last recorded frame.
    #[test]
    fn replayed_stages_are_the_recorded_episodes_rewards_one_frame_later() {
        let mut env = Env::new(EnvConfig { cameras: vec![], ..Default::default() }).unwrap();
        let (mut frames, mut rewards) = (vec![], vec![]);
        let summary = fovea_sim::expert::run_scripted_episode(
            &mut env,
            3,
            fovea_sim::TaskVariant::InDistribution,
            Default::default(),
            (64, 48),
            |f| {
                let vectors = [
                    (fovea_data::features::STATE, f.observation.state.to_vec()),
                    (fovea_data::features::ENVIRONMENT_STATE, f.observation.environment_state.clone()),
                ];
                frames.push(Frame { images: Default::default(), vectors: vectors.into_iter().collect() });
                rewards.push(f.reward);
                Ok(())
            },
        )
        .unwrap();
        assert!(summary.success, "seed 3 is one the expert solves");
        let stages = replay_stages(Task::THREAD_NEEDLE, Some(3), &frames).unwrap();
        assert_eq!(stages[0], 0);
        let agree = stages[1..].iter().zip(&rewards).filter(|(s, r)| s == r).count();
        // Float32 states put back at rest: contacts at a threshold may flip on a frame or two.
        assert!(
            agree * 100 >= 97 * (stages.len() - 1),
            "{agree} of {}: {stages:?} vs {rewards:?}",
            stages.len() - 1
        );
        assert_eq!(stages.iter().max(), Some(&4), "threaded is seen; success only after the last frame");
    }

    #[test]
    fn a_folder_that_is_neither_is_refused_with_what_to_name() {
        let dir = std::env::temp_dir().join(format!("fovea-view-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let err = open(&dir).err().expect("refused").to_string();
        assert!(err.contains("fovea collect") && err.contains("fovea eval"), "{err}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
