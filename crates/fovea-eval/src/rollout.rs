//! Rollouts: several environments side by side (SPEC §6: the reference runs 10), one agent
//! acting for all of them so that a policy's inference is batched across environments.
//!
//! The same loop runs the trained policy ([`PolicyAgent`]) and the scripted expert
//! ([`ExpertAgent`]); the expert's known success rate validates the loop itself.

use crate::metrics::EpisodeResult;
use crate::predict::{predict, ChunkCall, ChunkPrediction, PredictionPool};
pub use crate::predict::{Annotation, PredictError};
use fovea_data::windows::resize_bilinear;
use fovea_policy::model::FrameEncoding;
use fovea_policy::Policy;
use fovea_sim::expert::GazingExpert;
use fovea_sim::gaze::GazeConfig;
use fovea_sim::robot::ACTION_DIM;
use fovea_sim::{Camera, Env, EnvConfig, Image, Observation, SimError, Task, TaskVariant, VisualProfile};
use std::collections::VecDeque;

/// What went wrong in a rollout.
#[derive(Debug, thiserror::Error)]
pub enum RolloutError {
    /// The simulation refused.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// A recorded dataset could not be read.
    #[error(transparent)]
    Dataset(#[from] fovea_data::format::DatasetError),
    /// The policy's prediction threads failed.
    #[error(transparent)]
    Predict(#[from] PredictError),
    /// Anything else, said plainly.
    #[error("{0}")]
    Other(String),
}

/// How a policy's chunk predictions are grouped into calls of the network.
///
/// A rollout is chaotic: contact dynamics amplify a last-bit difference in one action into
/// another episode. libtorch's kernels (GEMM blocking, convolution algorithms) are chosen by
/// the shapes they see, so with [`Batching::AcrossEnvs`] a rollout's numbers depend on how many
/// environments needed a chunk at the same step — on `--envs`, the shard and which episodes
/// already ended. [`Batching::PerRollout`] calls the network once per rollout (batch 1, the
/// rollout's own frames only, on one intra-op thread; calls of several rollouts run side by
/// side on the agent's prediction threads), so a rollout depends only on its weights, task
/// variant and seed (docs/eval.md § Reproducibility).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Batching {
    /// One call per rollout that needs a chunk: invariant to what runs beside it (default).
    #[default]
    PerRollout,
    /// One call over every environment that needs a chunk at the step: fewer, larger calls;
    /// what every evaluation written before the mode was recorded used.
    AcrossEnvs,
}

impl Batching {
    /// Every mode, for help texts.
    pub const ALL: [Batching; 2] = [Batching::PerRollout, Batching::AcrossEnvs];

    /// The name on the command line and in eval.json.
    pub fn name(self) -> &'static str {
        match self {
            Batching::PerRollout => "per-rollout",
            Batching::AcrossEnvs => "across-envs",
        }
    }

    /// What evaluation folders written before the mode was recorded used.
    pub fn before_it_was_recorded() -> Batching {
        Batching::AcrossEnvs
    }
}

impl std::fmt::Display for Batching {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Batching {
    type Err = RolloutError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Batching::ALL.into_iter().find(|b| b.name() == s).ok_or_else(|| {
            RolloutError::Other(format!("unknown batching '{s}': per-rollout (invariant) or across-envs"))
        })
    }
}

/// How rollouts run.
#[derive(Clone, Debug)]
pub struct RolloutConfig {
    /// The task. Default: thread-needle.
    pub task: Task,
    /// Environments side by side.
    pub envs: usize,
    /// Rendered image size (width, height): the training dataset's (SPEC: 320×240); the
    /// policy resizes it to its own input as the training loader did.
    pub image_size: (u32, u32),
    /// Episodes (the first ones of each task variant's whole seed list, whichever shard or
    /// resumption runs them) whose frames are kept for media.
    pub media_episodes: usize,
    /// Steps per episode; `None` = the task's (91 policy steps for thread-needle).
    pub max_steps: Option<u32>,
    /// How the scene is drawn (default `cpu`, what the datasets are rendered with).
    pub visual: VisualProfile,
    /// Threads the environments' physics runs on at once (`Env::step_many`; 0: one per core).
    /// Any number gives the same rollouts.
    pub sim_threads: usize,
}

impl Default for RolloutConfig {
    fn default() -> Self {
        RolloutConfig {
            task: Task::default(),
            envs: 10,
            image_size: (320, 240),
            media_episodes: 2,
            max_steps: None,
            visual: VisualProfile::Cpu,
            sim_threads: 0,
        }
    }
}

/// The frames of one recorded episode.
#[derive(Clone, Debug)]
pub struct EpisodeMedia {
    /// Task variant.
    pub variant: TaskVariant,
    /// Reset seed.
    pub seed: u64,
    /// The rendered image before each step, with the agent's annotation at that step.
    pub frames: Vec<(Image, Annotation)>,
}

/// Acts for a set of environment slots.
pub trait Agent {
    /// A new episode starts in `slot` with observation `first`.
    fn begin(&mut self, slot: usize, env: &Env, seed: u64, first: &Observation) -> Result<(), RolloutError>;
    /// One action per entry of `slots`, for environments `envs[slots[k]]` showing `obs[k]`.
    fn act(
        &mut self,
        envs: &[Env],
        slots: &[usize],
        obs: &[&Observation],
    ) -> Result<Vec<[f32; ACTION_DIM]>, RolloutError>;
    /// The observation after the step of `slot`.
    fn observe(&mut self, _slot: usize, _obs: &Observation) {}
    /// What `slot`'s agent showed at its last action (for media).
    fn annotation(&self, _slot: usize) -> Annotation {
        Annotation::default()
    }
    /// How `slot`'s agent acted in its episode so far (policies).
    fn action_stats(&self, _slot: usize) -> Option<crate::metrics::ActionStats> {
        None
    }
}

struct Running {
    seed: u64,
    obs: Observation,
    max_reward: u8,
    sum_reward: u64,
    steps: u32,
    media: Option<EpisodeMedia>,
}

/// Runs `agent` on `seeds` of `variant`, `config.envs` at a time; `on_episode` gets each
/// finished episode (in completion order) and, for the seeds in `media_seeds`, its media.
pub fn run_rollouts(
    agent: &mut dyn Agent,
    variant: TaskVariant,
    seeds: &[u64],
    media_seeds: &[u64],
    config: &RolloutConfig,
    mut on_episode: impl FnMut(EpisodeResult, Option<EpisodeMedia>) -> Result<(), RolloutError>,
) -> Result<(), RolloutError> {
    let n_envs = config.envs.clamp(1, seeds.len().max(1));
    let (w, h) = config.image_size;
    let mut env_cfg = EnvConfig { task: config.task, visual: config.visual, ..EnvConfig::policy() }
        .with_cameras(vec![Camera::ZedLeft])
        .with_image_size(w, h);
    if let Some(m) = config.max_steps {
        env_cfg = env_cfg.with_max_steps(m);
    }
    let mut envs: Vec<Env> = (0..n_envs).map(|_| Env::new(env_cfg.clone())).collect::<Result<_, _>>()?;
    let sim_threads = match config.sim_threads {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let mut running: Vec<Option<Running>> = (0..n_envs).map(|_| None).collect();
    let mut next = 0;
    loop {
        // Fill idle slots with the next seeds.
        for slot in 0..n_envs {
            if running[slot].is_none() && next < seeds.len() {
                let seed = seeds[next];
                next += 1;
                let obs = envs[slot].reset(seed, variant)?;
                agent.begin(slot, &envs[slot], seed, &obs)?;
                let media =
                    media_seeds.contains(&seed).then(|| EpisodeMedia { variant, seed, frames: vec![] });
                running[slot] = Some(Running { seed, obs, max_reward: 0, sum_reward: 0, steps: 0, media });
            }
        }
        let slots: Vec<usize> = (0..n_envs).filter(|&s| running[s].is_some()).collect();
        if slots.is_empty() {
            return Ok(());
        }
        let obs: Vec<&Observation> =
            slots.iter().map(|&s| &running[s].as_ref().expect("running").obs).collect();
        let actions = agent.act(&envs, &slots, &obs)?;
        let annotations: Vec<Option<Annotation>> = slots
            .iter()
            .map(|&slot| {
                running[slot].as_ref().and_then(|r| r.media.as_ref()).map(|_| agent.annotation(slot))
            })
            .collect();
        let steps = {
            let mut active: Vec<&mut Env> =
                envs.iter_mut().enumerate().filter(|(i, _)| running[*i].is_some()).map(|(_, e)| e).collect();
            let refs: Vec<&[f32]> = actions.iter().map(|a| &a[..]).collect();
            Env::step_many(&mut active, &refs, sim_threads)?
        };
        for ((&slot, step), annotation) in slots.iter().zip(steps).zip(annotations) {
            let r = running[slot].as_mut().expect("running");
            if let (Some(m), Some(a)) = (r.media.as_mut(), annotation) {
                m.frames.push((r.obs.images[&Camera::ZedLeft].clone(), a));
            }
            r.max_reward = r.max_reward.max(step.reward);
            r.sum_reward += step.reward as u64;
            r.steps += 1;
            agent.observe(slot, &step.observation);
            r.obs = step.observation;
            if step.done {
                let r = running[slot].take().expect("running");
                let result = EpisodeResult {
                    variant,
                    seed: r.seed,
                    success: step.success,
                    max_reward: r.max_reward,
                    sum_reward: r.sum_reward,
                    steps: r.steps,
                    gaze_error: None,
                    actions: agent.action_stats(slot),
                    physics_reset: step.physics_reset,
                };
                on_episode(result, r.media)?;
            }
        }
    }
}

/// The scripted expert with its synthetic gaze driving the camera arm, as in collection.
pub struct ExpertAgent {
    gaze_config: GazeConfig,
    slots: Vec<Option<GazingExpert>>,
}

impl ExpertAgent {
    /// An expert for up to `envs` slots.
    pub fn new(envs: usize) -> Self {
        ExpertAgent { gaze_config: GazeConfig::default(), slots: (0..envs).map(|_| None).collect() }
    }
}

impl Agent for ExpertAgent {
    fn begin(&mut self, slot: usize, env: &Env, seed: u64, _first: &Observation) -> Result<(), RolloutError> {
        self.slots[slot] = Some(GazingExpert::new(env, seed, self.gaze_config)?);
        Ok(())
    }

    fn act(
        &mut self,
        envs: &[Env],
        slots: &[usize],
        _obs: &[&Observation],
    ) -> Result<Vec<[f32; ACTION_DIM]>, RolloutError> {
        slots
            .iter()
            .map(|&slot| {
                let expert = self.slots[slot].as_mut().expect("begin before act");
                Ok(expert.step(&envs[slot])?.1)
            })
            .collect()
    }
}

struct PolicySlot {
    /// (T) frames at the policy's image size, (H, W, 3) bytes each, oldest first.
    images: VecDeque<Vec<u8>>,
    /// (T) each frame's image-branch encoding (one row) once computed: a new observation
    /// is encoded once and reused by the next T − 1 chunks.
    encoded: VecDeque<Option<FrameEncoding>>,
    /// (T) joint states.
    states: VecDeque<[f32; ACTION_DIM]>,
    /// (T) environment states (kept for `state+Nobs` policies).
    env_states: VecDeque<Vec<f32>>,
    /// For each coming step, the actions predicted for it, oldest prediction first.
    pending: VecDeque<Vec<[f32; ACTION_DIM]>>,
    /// Steps executed since the last chunk was predicted.
    since_query: usize,
    stats: crate::metrics::ActionStats,
    annotation: Annotation,
    /// The episode's own noise source (seeded by its reset seed).
    rng: rand_chacha::ChaCha8Rng,
}

/// Standard normal samples (Box–Muller), deterministic for the generator's state.
pub fn gaussian(rng: &mut impl rand::Rng, n: usize) -> Vec<f32> {
    (0..n)
        .map(|_| {
            let u1: f64 = 1.0 - rng.gen::<f64>(); // (0, 1]: ln is finite
            let u2: f64 = rng.gen();
            ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
        })
        .collect()
}

/// The action executed at a step from the predictions made for it (oldest first): the newest
/// one, or with temporal ensembling (ACT) the average weighted by exp(−m·i), i = 0 for the
/// oldest.
pub fn combine_predictions(predictions: &[[f32; ACTION_DIM]], ensemble: Option<f64>) -> [f32; ACTION_DIM] {
    let Some(m) = ensemble else {
        return *predictions.last().expect("at least one prediction");
    };
    let weights: Vec<f64> = (0..predictions.len()).map(|i| (-m * i as f64).exp()).collect();
    let total: f64 = weights.iter().sum();
    let mut out = [0.0f32; ACTION_DIM];
    for (p, w) in predictions.iter().zip(&weights) {
        for (o, x) in out.iter_mut().zip(p) {
            *o += (*x as f64 * w / total) as f32;
        }
    }
    out
}

/// A trained policy: observation history per slot, action chunks predicted per rollout (calls
/// side by side on the pool's threads) or in one batch over the slots that need one
/// ([`Batching`]), a new chunk every `execute` steps (8 of 16, SPEC §5).
/// Each step executes the newest prediction made for it, or with `ensemble` the weighted
/// average of all of them (ACT's temporal ensembling; `execute` 1 predicts every step). At an
/// episode's start the history is filled with copies of the first observation. Each frame is
/// encoded once and its encoding kept for the chunks whose history holds it.
pub struct PolicyAgent {
    policy: Policy,
    execute: usize,
    ensemble: Option<f64>,
    noise_scale: f32,
    /// Encode every history frame at every chunk (the uncached path; for comparisons).
    reencode: bool,
    batching: Batching,
    /// Calls run side by side with [`Batching::PerRollout`], each on one intra-op thread:
    /// torch's thread count when the agent was made (`--threads`), at most one per slot, one on
    /// a GPU. Any number gives the same rollouts.
    prediction_threads: usize,
    /// Started at the first per-rollout call.
    pool: Option<PredictionPool>,
    slots: Vec<Option<PolicySlot>>,
}

impl PolicyAgent {
    /// An agent for up to `envs` slots.
    pub fn new(policy: Policy, envs: usize, execute: usize) -> Result<Self, RolloutError> {
        if execute == 0 || execute as i64 > policy.config.chunk {
            return Err(RolloutError::Other(format!(
                "execute {execute} actions per chunk: must be 1..={}",
                policy.config.chunk
            )));
        }
        Ok(PolicyAgent {
            policy,
            execute,
            ensemble: None,
            noise_scale: 1.0,
            reencode: false,
            batching: Batching::default(),
            prediction_threads: tch::get_num_threads().max(1) as usize,
            pool: None,
            slots: (0..envs).map(|_| None).collect(),
        })
    }

    /// Temporal ensembling with weights exp(−m·i), i = 0 for the oldest prediction (ACT uses
    /// m = 0.01, which weighs older predictions slightly more; a negative m favours the
    /// newest); `None`: off.
    pub fn with_ensemble(mut self, m: Option<f64>) -> Result<Self, RolloutError> {
        if m.is_some_and(|m| !m.is_finite()) {
            return Err(RolloutError::Other("the temporal-ensemble weight m must be a finite number".into()));
        }
        self.ensemble = m;
        Ok(self)
    }

    /// Scales the flow's initial noise (1: the trained distribution; 0: a deterministic
    /// sample from zero noise).
    pub fn with_noise_scale(mut self, scale: f32) -> Result<Self, RolloutError> {
        if !scale.is_finite() || scale < 0.0 {
            return Err(RolloutError::Other("the noise scale must be a finite number ≥ 0".into()));
        }
        self.noise_scale = scale;
        Ok(self)
    }

    /// Re-encode every frame of the history at every chunk instead of reusing the frames'
    /// encodings: the same actions (within float tolerance), slower; for comparisons.
    pub fn with_reencoding(mut self, reencode: bool) -> Self {
        self.reencode = reencode;
        self
    }

    /// How chunk predictions are grouped into calls of the network (default: per rollout).
    pub fn with_batching(mut self, batching: Batching) -> Self {
        self.batching = batching;
        self
    }

    /// The policy.
    pub fn policy(&self) -> &Policy {
        &self.policy
    }

    fn frame(&self, obs: &Observation) -> Vec<u8> {
        let (h, w) = self.policy.config.image_size;
        let img = &obs.images[&Camera::ZedLeft];
        if (img.width, img.height) == (w as u32, h as u32) {
            img.rgb.clone()
        } else {
            resize_bilinear(img, w as u32, h as u32).rgb
        }
    }
}

impl PolicyAgent {
    /// Takes the inputs of one network call for the slots `need` out of them: the history
    /// frames not encoded yet (normally each slot's newest), states and each slot's own noise.
    fn take_call(&mut self, need: &[usize]) -> Result<ChunkCall, RolloutError> {
        let cfg = &self.policy.config;
        let t = cfg.variant.history;
        let e = cfg.env_state_dim as usize;
        let per_chunk = (cfg.chunk * cfg.action_dim) as usize;
        for slot in need.iter().map(|&s| self.slots[s].as_ref().expect("slot")).filter(|_| e > 0) {
            if let Some(seen) = slot.env_states.iter().map(Vec::len).find(|&n| n != e) {
                return Err(RolloutError::Other(format!(
                    "the policy sees {e} environment-state values but the task's environment state has {seen}"
                )));
            }
        }
        let mut call = ChunkCall {
            slots: need.to_vec(),
            encoded: Vec::with_capacity(need.len()),
            missing: vec![],
            missing_bytes: vec![],
            states: Vec::with_capacity(need.len() * t * ACTION_DIM),
            env_states: Vec::with_capacity(need.len() * t * e),
            noise: Vec::with_capacity(need.len() * per_chunk),
        };
        let (reencode, scale, images) = (self.reencode, self.noise_scale, cfg.variant.uses_images());
        for (row, &s) in need.iter().enumerate() {
            let slot = self.slots[s].as_mut().expect("slot");
            if images {
                for (j, encoded) in slot.encoded.iter_mut().enumerate() {
                    if reencode {
                        *encoded = None;
                    }
                    if encoded.is_none() {
                        call.missing.push((row, j));
                        call.missing_bytes.extend_from_slice(&slot.images[j]);
                    }
                }
            }
            call.encoded.push(std::mem::take(&mut slot.encoded));
            slot.states.iter().for_each(|x| call.states.extend_from_slice(x));
            if e > 0 {
                slot.env_states.iter().for_each(|x| call.env_states.extend_from_slice(x));
            }
            call.noise.extend(gaussian(&mut slot.rng, per_chunk).into_iter().map(|x| x * scale));
        }
        Ok(call)
    }

    /// Hands a call's predictions to its slots: the frames' encodings back, the chunk into
    /// the pending actions, the annotation for media.
    fn give_prediction(&mut self, prediction: ChunkPrediction) {
        let rows = prediction
            .slots
            .iter()
            .zip(prediction.encoded)
            .zip(prediction.chunks)
            .zip(prediction.annotations);
        for (((&s, encoded), chunk), annotation) in rows {
            let slot = self.slots[s].as_mut().expect("slot");
            slot.encoded = encoded;
            let planned = slot.pending.front().and_then(|p| p.last()).copied();
            slot.stats.count_chunk(planned.as_ref().map(|p| &p[..]), &chunk[..ACTION_DIM]);
            for (j, a) in chunk.chunks_exact(ACTION_DIM).enumerate() {
                if slot.pending.len() <= j {
                    slot.pending.push_back(Vec::new());
                }
                slot.pending[j].push(a.try_into().expect("21 values"));
            }
            slot.since_query = 0;
            slot.annotation = annotation;
        }
    }
}

impl Agent for PolicyAgent {
    fn begin(&mut self, slot: usize, _env: &Env, seed: u64, first: &Observation) -> Result<(), RolloutError> {
        use rand::SeedableRng;
        let t = self.policy.config.variant.history;
        let frame = self.frame(first);
        self.slots[slot] = Some(PolicySlot {
            images: std::iter::repeat_n(frame, t).collect(),
            encoded: (0..t).map(|_| None).collect(),
            states: std::iter::repeat_n(first.state, t).collect(),
            env_states: std::iter::repeat_n(first.environment_state.clone(), t).collect(),
            pending: VecDeque::new(),
            since_query: usize::MAX,
            stats: Default::default(),
            annotation: Annotation::default(),
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        });
        Ok(())
    }

    fn act(
        &mut self,
        _envs: &[Env],
        slots: &[usize],
        _obs: &[&Observation],
    ) -> Result<Vec<[f32; ACTION_DIM]>, RolloutError> {
        let need: Vec<usize> = slots
            .iter()
            .copied()
            .filter(|&s| {
                let slot = self.slots[s].as_ref().expect("begin before act");
                slot.since_query >= self.execute || slot.pending.is_empty()
            })
            .collect();
        match self.batching {
            Batching::PerRollout if need.is_empty() => {}
            Batching::PerRollout => {
                if self.pool.is_none() {
                    // More threads than slots would never all be busy; on a GPU the calls queue
                    // on the device anyway, and each copy of the weights costs device memory.
                    let threads = if self.policy.device().is_cuda() { 1 } else { self.prediction_threads };
                    self.pool = Some(PredictionPool::new(&self.policy, threads.min(self.slots.len()))?);
                }
                let calls = need.iter().map(|&s| self.take_call(&[s])).collect::<Result<Vec<_>, _>>()?;
                for prediction in self.pool.as_ref().expect("started").run(calls)? {
                    self.give_prediction(prediction);
                }
            }
            Batching::AcrossEnvs if need.is_empty() => {}
            Batching::AcrossEnvs => {
                let call = self.take_call(&need)?;
                let prediction = predict(&self.policy, call);
                self.give_prediction(prediction);
            }
        }
        let ensemble = self.ensemble;
        Ok(slots
            .iter()
            .map(|&s| {
                let slot = self.slots[s].as_mut().expect("slot");
                slot.since_query += 1;
                let action =
                    combine_predictions(&slot.pending.pop_front().expect("a predicted action"), ensemble);
                slot.stats.count_grippers(&action);
                action
            })
            .collect())
    }

    fn observe(&mut self, slot: usize, obs: &Observation) {
        let frame = self.frame(obs);
        let s = self.slots[slot].as_mut().expect("slot");
        s.images.pop_front();
        s.images.push_back(frame);
        s.encoded.pop_front();
        s.encoded.push_back(None);
        s.states.pop_front();
        s.states.push_back(obs.state);
        s.env_states.pop_front();
        s.env_states.push_back(obs.environment_state.clone());
    }

    fn annotation(&self, slot: usize) -> Annotation {
        self.slots[slot].as_ref().map(|s| s.annotation.clone()).unwrap_or_default()
    }

    fn action_stats(&self, slot: usize) -> Option<crate::metrics::ActionStats> {
        self.slots[slot].as_ref().map(|s| s.stats.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporal_ensembling_by_hand() {
        let a = |x: f32| [x; ACTION_DIM];
        // Without ensembling the newest prediction wins.
        assert_eq!(combine_predictions(&[a(1.0), a(3.0)], None), a(3.0));
        // m = 0: the plain mean.
        assert_eq!(combine_predictions(&[a(1.0), a(3.0)], Some(0.0)), a(2.0));
        // m = ln 2: weights 1, ½ for the oldest and the newer → (1·1 + ½·4)/1.5 = 2.
        let v = combine_predictions(&[a(1.0), a(4.0)], Some(std::f64::consts::LN_2));
        assert!((v[0] - 2.0).abs() < 1e-6, "{}", v[0]);
        // m = −ln 2 favours the newest: weights 1, 2 → (1 + 8)/3 = 3.
        let v = combine_predictions(&[a(1.0), a(4.0)], Some(-std::f64::consts::LN_2));
        assert!((v[0] - 3.0).abs() < 1e-6, "{}", v[0]);
    }
}
