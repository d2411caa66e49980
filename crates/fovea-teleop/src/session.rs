//! One teleoperation session: the simulation, the mapping, the episode being recorded and the
//! dataset it goes to. No networking here — the server feeds it messages and ticks; tests can
//! drive it directly. Not `Send` (it owns the simulation's OpenGL context): it lives on the
//! server's simulation thread.
//!
//! Recording (SPEC §3, §4): while engaged, each env step (25 Hz) records the observation that
//! was on display as frame `f`, the joint targets computed from the latest control message, and
//! the end-effector poses; gaze samples carry the id of the frame each eye displayed and are
//! synchronised to the recorded frames by [`fovea_data::gaze::synchronize`] when the episode
//! is saved. Frame ids count every frame the server sent since it started, so a stale sample
//! can never be attributed to a frame of another episode.

use crate::latency::RoundTrips;
use crate::mapping::{MappingConfig, TeleopMapping, CAMERA_SITE, TCP_SITES};
use crate::protocol::{
    Command, Control, EndEffectors, EpisodeState, Eye, Feedback, GazeSource, ImageInfo, LatencyStats,
    ServerMessage, WorldPose, PROTOCOL_VERSION,
};
use crate::TeleopError;
use fovea_data::format::{DatasetFormat, Frame};
use fovea_data::gaze::{synchronize, GazeSample};
use fovea_data::recorder::{Recorder, RecordingConfig};
use fovea_sim::camera::pixel_to_normalized;
use fovea_sim::expert::site_transform;
use fovea_sim::image::write_atomic;
use fovea_sim::robot::Arm;
use fovea_sim::{geometry, Camera, Env, EnvConfig, Observation, Task, TaskVariant};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;
use std::time::Instant;

/// An eye whose displayed frame is more than this many frames behind the newest one sent is
/// out of sync (3 frames = 120 ms at 25 Hz).
pub const MAX_FRAMES_BEHIND: u32 = 3;

/// The per-episode teleoperation record kept beside the dataset (one JSON line per saved
/// episode; LeRobot ignores the file).
pub const TELEOP_EPISODES_FILE: &str = "meta/teleop_episodes.jsonl";

/// Settings of a session.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionConfig {
    /// The task.
    pub task: Task,
    /// Task variant of every episode.
    pub variant: TaskVariant,
    /// Dataset folder (created, or appended to).
    pub out: PathBuf,
    /// Stereo image size (width, height), pixels: streamed and stored.
    pub image_size: (u32, u32),
    /// JPEG quality 1..=100 of the stream.
    pub jpeg_quality: u8,
    /// Save episodes that did not reach the task's highest reward too.
    pub keep_failed: bool,
    /// Seed of the first episode; default: after the dataset's highest seed.
    pub seed_start: Option<u64>,
    /// Step budget per episode (25 Hz); default: the task's duration.
    pub max_steps: Option<u32>,
    /// Dataset format.
    pub format: DatasetFormat,
    /// How hand motion maps to the grippers.
    pub mapping: MappingConfig,
}

impl SessionConfig {
    /// Thread-needle in distribution into `out`, 320×240 stereo, JPEG quality 85.
    pub fn new(out: PathBuf) -> Self {
        SessionConfig {
            task: Task::THREAD_NEEDLE,
            variant: TaskVariant::InDistribution,
            out,
            image_size: (320, 240),
            jpeg_quality: 85,
            keep_failed: false,
            seed_start: None,
            max_steps: None,
            format: DatasetFormat::V3_0,
            mapping: MappingConfig::default(),
        }
    }
}

/// Who is connected.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ClientInfo {
    /// The `client` of its hello.
    pub name: String,
    /// Where its gaze comes from.
    pub gaze_source: GazeSource,
    /// Shows both eyes.
    pub stereo: bool,
}

/// One line of [`TELEOP_EPISODES_FILE`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TeleopEpisode {
    /// Index in the dataset.
    pub episode_index: u64,
    /// Reset seed.
    pub seed: u64,
    /// Task variant.
    pub variant: String,
    /// The client's name.
    pub client: String,
    /// Where the gaze came from (`head-ray` episodes have no eye tracking).
    pub gaze_source: GazeSource,
    /// The right eye's gaze was not sent and copies the left eye's (mono clients).
    pub right_eye_from_left: bool,
    /// Frames recorded.
    pub frames: usize,
    /// Frames that carry a gaze sample of their own (the rest are interpolated).
    pub gaze_labelled_frames: usize,
    /// Reached the task's highest reward.
    pub success: bool,
    /// Highest reward stage.
    pub max_reward: u8,
    /// Frame-id round trips during the episode.
    pub latency: LatencyStats,
    /// Recorded frames during which an eye was out of sync.
    pub out_of_sync_frames: usize,
    /// Wall-clock duration from engage to save, seconds.
    pub wall_s: f64,
}

/// What a tick or a message asks the server to send.
pub type Outbox = Vec<ServerMessage>;

/// The session.
pub struct Session {
    config: SessionConfig,
    env: Env,
    writer: Recorder,
    mapping: TeleopMapping,
    seed: u64,
    state: EpisodeState,
    /// The observation on display (the next one to be recorded).
    observation: Observation,
    /// JPEGs of `observation` (left, right), encoded once however often they are sent.
    jpeg: Option<[Vec<u8>; 2]>,
    next_frame_id: u32,
    /// Id under which `observation` was last sent.
    frame_id: Option<u32>,
    control: Option<Control>,
    /// Frame ids of the recorded frames; the frames themselves are in the recorder, their
    /// images already out of memory (fovea_data::spool), their gaze set at save.
    recorded: Vec<u32>,
    gaze: [Vec<GazeSample>; 2],
    round_trips: RoundTrips,
    out_of_sync: [bool; 2],
    out_of_sync_frames: usize,
    reward: u8,
    max_reward: u8,
    success: bool,
    engaged_at: Option<Instant>,
    saved: u64,
    client: Option<ClientInfo>,
    status: String,
    control_at: Option<Instant>,
}

fn world_pose(env: &Env, site: &str) -> Result<WorldPose, TeleopError> {
    let (position, m) = env.site_pose(site)?;
    Ok(WorldPose { position, orientation: geometry::mat_to_quat(&m) })
}

impl Session {
    /// Opens (or creates) the dataset and resets the first episode.
    pub fn new(config: SessionConfig) -> Result<Self, TeleopError> {
        if !(1..=100).contains(&config.jpeg_quality) {
            return Err(TeleopError::Config(format!(
                "JPEG quality must be 1..=100, got {}",
                config.jpeg_quality
            )));
        }
        let cameras = vec![Camera::ZedLeft, Camera::ZedRight];
        let recording = RecordingConfig {
            task: config.task,
            cameras: cameras.clone(),
            image_size: config.image_size,
            format: config.format,
            video: false,
            action_noise: None,
        };
        let writer = Recorder::open(&config.out, &recording, config.seed_start)?;
        let mut env_config = EnvConfig { task: config.task, ..EnvConfig::recording() }
            .with_cameras(cameras)
            .with_image_size(config.image_size.0, config.image_size.1);
        env_config.max_steps = config.max_steps;
        let mut env = Env::new(env_config)?;
        let seed = writer.next_seed();
        let observation = env.reset(seed, config.variant)?;
        let mapping = TeleopMapping::new(&env, &observation.state, config.mapping)?;
        Ok(Session {
            config,
            env,
            writer,
            mapping,
            seed,
            state: EpisodeState::Waiting,
            observation,
            jpeg: None,
            // 0 means "no frame yet" to the headset app (its LeftTimestamp before the first
            // frame), so no frame carries it.
            next_frame_id: 1,
            frame_id: None,
            control: None,
            recorded: Vec::new(),
            gaze: [Vec::new(), Vec::new()],
            round_trips: RoundTrips::default(),
            out_of_sync: [false; 2],
            out_of_sync_frames: 0,
            reward: 0,
            max_reward: 0,
            success: false,
            engaged_at: None,
            saved: 0,
            client: None,
            status: "connect a client".into(),
            control_at: None,
        })
    }

    /// Episode state.
    pub fn state(&self) -> EpisodeState {
        self.state
    }

    /// Episodes saved so far.
    pub fn saved(&self) -> u64 {
        self.saved
    }

    /// The reply to a hello.
    pub fn welcome(&self, fps: f64, lockstep: bool) -> ServerMessage {
        ServerMessage::Welcome {
            protocol: PROTOCOL_VERSION,
            task: self.config.task.name().into(),
            max_reward: self.config.task.max_reward(),
            image: ImageInfo { width: self.config.image_size.0, height: self.config.image_size.1 },
            fps,
            lockstep,
            keep_failed: self.config.keep_failed,
        }
    }

    /// Announces the episode being prepared.
    pub fn episode_message(&self) -> ServerMessage {
        ServerMessage::Episode {
            index: self.writer.writer().episodes().len() as u64,
            seed: self.seed,
            variant: self.config.variant.name().into(),
            max_steps: self.env.config().episode_steps(),
        }
    }

    /// A client connected.
    pub fn connect(&mut self, client: ClientInfo) {
        self.status = format!("{} connected: engage to start", client.name);
        self.client = Some(client);
        self.round_trips.reset();
        self.control = None;
        self.out_of_sync = [false; 2];
    }

    /// The client left: an episode in progress is lost (only that one) and starts again.
    pub fn disconnect(&mut self) -> Result<(), TeleopError> {
        self.client = None;
        self.control = None;
        if self.state != EpisodeState::Waiting {
            self.restart(self.seed)?;
        }
        self.status = "client left: the episode in progress was discarded".into();
        Ok(())
    }

    fn restart(&mut self, seed: u64) -> Result<(), TeleopError> {
        self.seed = seed;
        self.observation = self.env.reset(seed, self.config.variant)?;
        self.mapping = TeleopMapping::new(&self.env, &self.observation.state, self.config.mapping)?;
        self.jpeg = None;
        self.state = EpisodeState::Waiting;
        self.recorded.clear();
        self.writer.discard_episode();
        self.gaze = [Vec::new(), Vec::new()];
        self.round_trips.take_episode();
        self.out_of_sync_frames = 0;
        (self.reward, self.max_reward, self.success) = (0, 0, false);
        self.engaged_at = None;
        // The old episode's last frame id must not label the new episode's first frame.
        self.frame_id = None;
        self.control = None;
        Ok(())
    }

    /// A control message arrived at `at`. Returns true when it acknowledges the newest frame
    /// while the episode runs (a lockstep server steps then).
    pub fn control(&mut self, control: Control, at: Instant) -> Result<bool, TeleopError> {
        if let Some(id) = control.displayed.left {
            self.round_trips.displayed(id, at);
        }
        let (w, h) = self.config.image_size;
        for (k, (point, shown)) in
            [(control.gaze.left, control.displayed.left), (control.gaze.right, control.displayed.right)]
                .into_iter()
                .enumerate()
        {
            // Only frames that were sent can be displayed; an operator cannot look off the
            // display, so points outside the image are held at its edge.
            if let (Some(p), Some(id)) = (point, shown.filter(|id| self.frame_id.is_some_and(|f| *id <= f))) {
                let n = pixel_to_normalized(p, (w, h));
                let point = [n[0].clamp(-1.0, 1.0) as f32, n[1].clamp(-1.0, 1.0) as f32];
                self.gaze[k].push(GazeSample { frame_id: id as u64, point });
            }
        }
        if let Some(newest) = self.frame_id {
            let stereo = self.client.as_ref().is_none_or(|c| c.stereo);
            let behind =
                |shown: Option<u32>| shown.is_none_or(|id| newest.saturating_sub(id) > MAX_FRAMES_BEHIND);
            let mismatch = stereo && control.displayed.left != control.displayed.right;
            self.out_of_sync = [
                behind(control.displayed.left) || mismatch,
                stereo && (behind(control.displayed.right) || mismatch),
            ];
        }
        match (self.state, control.engaged) {
            (EpisodeState::Waiting | EpisodeState::Paused, true) => {
                // Samples for frames shown before engaging label nothing that will be recorded.
                if let Some(now) = self.frame_id {
                    let first = self.recorded.first().map_or(now, |f| *f) as u64;
                    for g in &mut self.gaze {
                        g.retain(|s| s.frame_id >= first);
                    }
                }
                self.mapping.engage(&self.env, &control)?;
                self.engaged_at.get_or_insert(at);
                self.state = EpisodeState::Running;
                self.status = "recording".into();
            }
            (EpisodeState::Running, false) => {
                self.mapping.disengage();
                self.state = EpisodeState::Paused;
                self.status = "paused: engage again to continue (poses re-anchor)".into();
            }
            _ => {}
        }
        let acknowledges_newest = control.displayed.left.is_some() && control.displayed.left == self.frame_id;
        self.control = Some(control);
        self.control_at = Some(at);
        Ok(acknowledges_newest && self.state == EpisodeState::Running)
    }

    /// Pauses a running episode whose last control message is older than `max_age` at `now`
    /// (a frozen tab, a headset taken off with the grip held): the robot must not keep
    /// following a stale pose. Returns true when it paused.
    pub fn pause_if_stale(&mut self, now: Instant, max_age: std::time::Duration) -> bool {
        let stale = self.control_at.is_none_or(|t| now.saturating_duration_since(t) > max_age);
        if self.state == EpisodeState::Running && stale {
            self.mapping.disengage();
            self.state = EpisodeState::Paused;
            self.status = format!("paused: no control message for {} ms; engage again", max_age.as_millis());
            return true;
        }
        false
    }

    /// One env step from the latest control (only while running; otherwise nothing).
    pub fn step(&mut self) -> Result<(), TeleopError> {
        let (EpisodeState::Running, Some(control), Some(frame_id)) =
            (self.state, &self.control, self.frame_id)
        else {
            return Ok(());
        };
        let action = self.mapping.action(control);
        let ee_poses = [
            site_transform(&self.env, Arm::Left.pose_site())?,
            site_transform(&self.env, Arm::Right.pose_site())?,
            site_transform(&self.env, Arm::Camera.pose_site())?,
        ];
        let step = self.env.step(&action)?;
        let observation = std::mem::replace(&mut self.observation, step.observation);
        // Gaze is synchronised at save and set then.
        let frame = Frame::recorded(observation, &action, [0.0; 2], [0.0; 2], &ee_poses);
        if let Err(e) = self.writer.add_frame(frame) {
            // The client learns of the new episode from the next feedback's status and step.
            self.restart(self.seed + 1)?;
            self.status = format!("recording failed ({e}): the episode is dropped; engage for a new one");
            return Ok(());
        }
        self.recorded.push(frame_id);
        self.out_of_sync_frames += self.out_of_sync.iter().any(|b| *b) as usize;
        self.jpeg = None;
        self.reward = step.reward;
        self.max_reward = self.max_reward.max(step.reward);
        self.success |= step.success;
        if step.done {
            self.state = EpisodeState::Done;
            self.mapping.disengage();
            self.status = if step.success {
                format!("success (reward {}): save, or redo", self.config.task.max_reward())
            } else if self.config.keep_failed {
                format!(
                    "time is up at stage {}/{}: save (failures are kept), or redo",
                    self.max_reward,
                    self.config.task.max_reward()
                )
            } else {
                format!("time is up at stage {}/{}: redo", self.max_reward, self.config.task.max_reward())
            };
        }
        Ok(())
    }

    /// The observation on display goes out again under a new frame id, sent at `at`.
    /// Returns the id (never 0).
    pub fn advance_frame(&mut self, at: Instant) -> u32 {
        let id = self.next_frame_id;
        self.next_frame_id = self.next_frame_id.checked_add(1).unwrap_or(1);
        self.frame_id = Some(id);
        self.round_trips.sent(id, at);
        id
    }

    /// The images on display (left, right eye).
    pub fn displayed_images(&self) -> [&fovea_sim::Image; 2] {
        [&self.observation.images[&Camera::ZedLeft], &self.observation.images[&Camera::ZedRight]]
    }

    /// The WebSocket messages of the next frame (both eyes, or the left only for a mono
    /// client), sent at `at` under a new frame id.
    pub fn next_frame(&mut self, at: Instant) -> Result<Vec<Vec<u8>>, TeleopError> {
        if self.jpeg.is_none() {
            let q = self.config.jpeg_quality;
            let [left, right] = self.displayed_images();
            self.jpeg = Some([crate::jpeg::encode(left, q)?, crate::jpeg::encode(right, q)?]);
        }
        let id = self.advance_frame(at);
        let stereo = self.client.as_ref().is_none_or(|c| c.stereo);
        let jpeg = self.jpeg.as_ref().expect("encoded above");
        let mut out = vec![crate::protocol::encode_frame(id, Eye::Left, &jpeg[0])];
        if stereo {
            out.push(crate::protocol::encode_frame(id, Eye::Right, &jpeg[1]));
        }
        Ok(out)
    }

    /// The task being recorded.
    pub fn task(&self) -> Task {
        self.config.task
    }

    /// The status message.
    pub fn feedback(&self) -> Result<Feedback, TeleopError> {
        Ok(Feedback {
            state: self.state,
            status: self.status.clone(),
            episode_index: self.writer.writer().episodes().len() as u64,
            seed: self.seed,
            step: self.recorded.len() as u32,
            max_steps: self.env.config().episode_steps(),
            reward: self.reward,
            max_reward: self.max_reward,
            recorded_frames: self.recorded.len(),
            saved_episodes: self.saved,
            out_of_sync_left: self.out_of_sync[0],
            out_of_sync_right: self.out_of_sync[1],
            latency: self.round_trips.window_stats(),
            end_effectors: EndEffectors {
                left: world_pose(&self.env, TCP_SITES[0])?,
                right: world_pose(&self.env, TCP_SITES[1])?,
                camera: world_pose(&self.env, CAMERA_SITE)?,
            },
            rejected_messages: 0,
            joint_state: self.env.joint_state()?.to_vec(),
            environment_state: self.env.environment_state()?,
        })
    }

    /// Save or redo. A refusal comes back as an `Error` message; the episode is kept as it is.
    pub fn command(&mut self, command: Command) -> Result<Outbox, TeleopError> {
        match command {
            Command::Redo => {
                self.restart(self.seed + 1)?;
                self.status = "redo: a new episode, engage to start".into();
                Ok(vec![self.episode_message()])
            }
            Command::Save => self.save(),
        }
    }

    fn refuse(code: &str, message: String) -> Outbox {
        vec![ServerMessage::Error { code: code.into(), message }]
    }

    fn save(&mut self) -> Result<Outbox, TeleopError> {
        if self.recorded.is_empty() {
            return Ok(Self::refuse(
                "not_done",
                "nothing recorded yet: engage and perform the task first".into(),
            ));
        }
        if !self.success && !self.config.keep_failed {
            return Ok(Self::refuse(
                "not_done",
                format!(
                    "the episode reached stage {}/{top}, not {top}: keep going, or redo (start the server with --keep-failed to keep failures)",
                    self.max_reward,
                    top = self.config.task.max_reward()
                ),
            ));
        }
        let ids: Vec<u64> = self.recorded.iter().map(|&f| f as u64).collect();
        let left = match synchronize(&self.gaze[0], &ids) {
            Ok(g) => g,
            Err(e) => return Ok(Self::refuse("no_gaze", format!("{e}; redo the episode"))),
        };
        // A mono client sends no right-eye gaze: the right eye then repeats the left's.
        let (right, right_from_left) = match synchronize(&self.gaze[1], &ids) {
            Ok(g) => (g, false),
            Err(_) => (left.clone(), true),
        };
        let labelled = {
            let known: std::collections::HashSet<u64> = self.gaze[0].iter().map(|s| s.frame_id).collect();
            ids.iter().filter(|id| known.contains(id)).count()
        };
        let frames = self.recorded.len();
        for (k, (l, r)) in left.into_iter().zip(right).enumerate() {
            let set = self
                .writer
                .set_pending_vector(k, fovea_data::features::LEFT_EYE, &l)
                .and_then(|()| self.writer.set_pending_vector(k, fovea_data::features::RIGHT_EYE, &r));
            if let Err(e) = set {
                return Ok(Self::refuse("internal", format!("the gaze could not be stored ({e}); redo")));
            }
        }
        let episode_index = match self.writer.finish_episode(self.seed) {
            Ok(i) => i,
            // The writer rolls a half-written episode back and keeps it pending when its
            // images are safe (a full disk while writing the parquet): then it can be saved again.
            // The episode is over either way: it records nothing more (a frame added to an
            // episode that waits for its retry would be refused and drop it).
            Err(e) if self.writer.pending_frames() == frames => {
                self.state = EpisodeState::Done;
                self.mapping.disengage();
                self.status = "saving failed: free the disk, then save again (or redo)".into();
                return Ok(Self::refuse(
                    "internal",
                    format!(
                        "writing the episode failed ({e}); free the disk or fix the folder, then save again"
                    ),
                ));
            }
            Err(e) => {
                self.restart(self.seed + 1)?;
                self.status = "the last episode was lost: engage for a new one".into();
                let mut out =
                    Self::refuse("internal", format!("the episode is lost ({e}); free the disk, then redo"));
                out.push(self.episode_message());
                return Ok(out);
            }
        };
        let latency = self.round_trips.take_episode();
        let client = self.client.clone().unwrap_or(ClientInfo {
            name: "unknown".into(),
            gaze_source: GazeSource::Mouse,
            stereo: false,
        });
        let record = TeleopEpisode {
            episode_index,
            seed: self.seed,
            variant: self.config.variant.name().into(),
            client: client.name,
            gaze_source: client.gaze_source,
            right_eye_from_left: right_from_left,
            frames,
            gaze_labelled_frames: labelled,
            success: self.success,
            max_reward: self.max_reward,
            latency,
            out_of_sync_frames: self.out_of_sync_frames,
            wall_s: self.engaged_at.map_or(0.0, |t| t.elapsed().as_secs_f64()),
        };
        if let Err(e) = self.append_record(&record) {
            // The episode itself is in the dataset; only its teleop line is missing.
            tracing::warn!("episode {episode_index} saved, but {TELEOP_EPISODES_FILE} was not updated: {e}");
        }
        self.saved += 1;
        let success = self.success;
        self.restart(self.seed + 1)?;
        self.status = format!("saved episode {episode_index} ({frames} frames): engage for the next one");
        Ok(vec![ServerMessage::Saved { episode_index, frames, success, latency }, self.episode_message()])
    }

    /// Rewrites the per-episode teleop file with one more line (atomically).
    fn append_record(&self, record: &TeleopEpisode) -> Result<(), TeleopError> {
        let path = self.config.out.join(TELEOP_EPISODES_FILE);
        let text = read_or_empty(&path)?;
        // Lines of episodes the dataset no longer has (rolled back after a crash) are dropped.
        let keep: Vec<&str> = text
            .lines()
            .filter(|l| {
                serde_json::from_str::<TeleopEpisode>(l).is_ok_and(|r| r.episode_index < record.episode_index)
            })
            .collect();
        let mut out = keep.join("\n");
        if !out.is_empty() {
            out.push('\n');
        }
        out.push_str(&serde_json::to_string(record).expect("serialisable"));
        out.push('\n');
        write_atomic(&path, out.as_bytes())?;
        Ok(())
    }
}

/// Reads [`TELEOP_EPISODES_FILE`] of a dataset (empty when there is none).
pub fn read_teleop_episodes(dataset: &std::path::Path) -> Result<Vec<TeleopEpisode>, TeleopError> {
    let path = dataset.join(TELEOP_EPISODES_FILE);
    read_or_empty(&path)?
        .lines()
        .map(|l| {
            serde_json::from_str(l)
                .map_err(|e| TeleopError::Config(format!("{}: bad line: {e}", path.display())))
        })
        .collect()
}

/// A text file's contents; empty when it does not exist yet.
fn read_or_empty(path: &std::path::Path) -> Result<String, TeleopError> {
    match std::fs::read_to_string(path) {
        Ok(t) => Ok(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(String::new()),
        Err(e) => Err(TeleopError::Io(path.display().to_string(), e)),
    }
}
