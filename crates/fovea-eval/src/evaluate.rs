//! Evaluating a checkpoint (or the scripted expert) over task variants into a folder:
//!
//! ```text
//! OUT/
//!   eval.json        what is evaluated (checkpoint, step, weights, episodes per variant)
//!   episodes.jsonl   one line per finished rollout (appended; an interrupted run resumes)
//!   summary.json     aggregates per task variant with Wilson 95 % intervals
//!   eval_info.json   the same outcomes in LeRobot's terms (lerobot/scripts/eval.py)
//!   media/VARIANT-SEED-frames.png, media/VARIANT-SEED-crops.png, media/VARIANT-SEED.mp4
//! ```
//! The default folder of checkpoint `RUN/checkpoints/STEP` is `RUN/eval/STEP`. A sharded
//! evaluation (`--shard K/N`, one part of every seed list per job-array element) writes the
//! same folder for its part; [`merge_evaluations`] joins the parts into the folder the
//! unsharded run would have written.

use crate::lerobot_info::lerobot_eval_info;
use crate::media::{crop_history_strip, episode_video, frame_strip};
use crate::metrics::{aggregate, Aggregate, EpisodeResult};
use crate::provenance::{with_producer, Provenance};
use crate::rollout::{run_rollouts, Agent, Batching, ExpertAgent, PolicyAgent, RolloutConfig, RolloutError};
use crate::seeds::{seeds, Shard};
use fovea_policy::train::{load_policy, TrainError, Weights};
use fovea_sim::{Task, TaskVariant, VisualProfile};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Why an evaluation stopped.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// Loading the checkpoint failed.
    #[error(transparent)]
    Checkpoint(#[from] TrainError),
    /// A rollout failed.
    #[error(transparent)]
    Rollout(#[from] RolloutError),
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong, kept as its cause (shown in the message too).
        #[source]
        source: fovea_data::format::BoxedError,
    },
    /// The request does not fit what is on disk.
    #[error("{0}")]
    Config(String),
}

pub(crate) fn file_err(path: &Path, e: impl Into<fovea_data::format::BoxedError>) -> EvalError {
    EvalError::File { path: path.to_path_buf(), source: e.into() }
}

/// What to evaluate and how.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    /// Task variants, in order.
    pub task_variants: Vec<TaskVariant>,
    /// Rollouts per variant (the first ones of its published seed list).
    pub episodes: usize,
    /// Evaluate these seeds (inclusive) in every variant instead of the published lists:
    /// tuning seeds, kept apart from the published test seeds.
    pub seed_range: Option<(u64, u64)>,
    /// Evaluate only this part of every seed list (a job-array element).
    pub shard: Option<Shard>,
    /// Environments, image size, media (PNG strips), episode length.
    pub rollout: RolloutConfig,
    /// Rollouts per task variant (the first seeds of its whole list) recorded as MP4 videos.
    pub videos: usize,
    /// Actions executed per predicted chunk (8).
    pub execute: usize,
    /// Temporal ensembling of overlapping chunks with weights exp(−m·i) (ACT: m = 0.01).
    pub ensemble: Option<f64>,
    /// Euler steps of the flow at sampling, overriding the policy's (6).
    pub flow_steps: Option<usize>,
    /// Scale of the flow's initial noise (1: trained; 0: deterministic).
    pub noise_scale: Option<f32>,
    /// EMA (default) or live weights.
    pub weights: Weights,
    /// How the policy's chunk predictions are grouped into calls (default: one call per
    /// rollout, so that a rollout does not depend on what runs beside it).
    pub batching: Batching,
    /// Device for the policy.
    pub device: tch::Device,
}

impl EvalOptions {
    /// The seeds evaluated in `variant`: the range, or the first `episodes` published ones;
    /// of those, the shard's part.
    pub fn seed_list(&self, variant: TaskVariant) -> Vec<u64> {
        let all: Vec<u64> = match self.seed_range {
            Some((start, end)) => (start..=end).collect(),
            None => seeds(variant, self.episodes),
        };
        match self.shard {
            Some(shard) => shard.select(&all),
            None => all,
        }
    }

    /// Rollouts over all task variants.
    pub fn total_rollouts(&self) -> usize {
        self.task_variants.iter().map(|&v| self.seed_list(v).len()).sum()
    }
}

impl Default for EvalOptions {
    fn default() -> Self {
        EvalOptions {
            task_variants: vec![TaskVariant::InDistribution, TaskVariant::Distractors, TaskVariant::Adverse],
            episodes: 50,
            seed_range: None,
            shard: None,
            rollout: RolloutConfig::default(),
            videos: 0,
            execute: 8,
            ensemble: None,
            flow_steps: None,
            noise_scale: None,
            weights: Weights::Ema,
            batching: Batching::default(),
            device: tch::Device::cuda_if_available(),
        }
    }
}

/// `eval.json`: what the folder evaluates. A resumed evaluation must match it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalInfo {
    /// The task (evaluations written before tasks were recorded are thread-needle's).
    #[serde(default)]
    pub task: Task,
    /// Checkpoint folder, or `expert`.
    pub agent: String,
    /// Training step of the checkpoint (0 for the expert).
    pub step: u64,
    /// Policy variant (`crop+8obs`, ...) or `expert`.
    pub policy_variant: String,
    /// Preset of the policy.
    pub preset: String,
    /// The checkpoint's weights evaluated; `None` (`-`) for the scripted expert.
    #[serde(with = "weights_or_dash")]
    pub weights: Option<Weights>,
    /// Actions executed per chunk.
    pub execute: usize,
    /// `START..END` when a seed range was evaluated instead of the published lists.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<String>,
    /// Temporal-ensemble weight m, when ensembling.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ensemble: Option<f64>,
    /// Euler steps at sampling, when not the policy's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flow_steps: Option<usize>,
    /// Scale of the flow's initial noise, when not 1.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_scale: Option<f32>,
    /// The visual profile, when not `cpu` (evaluations written before it was recorded are
    /// `cpu`'s).
    #[serde(default, skip_serializing_if = "is_cpu")]
    pub visual: VisualProfile,
    /// `K/N` when the folder holds one part of a sharded evaluation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<String>,
    /// For a shard: the whole evaluation it is part of, so that a merge can check that the
    /// parts cover it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard_of: Option<ShardPlan>,
    /// How the policy's calls were batched (evaluations written before it was recorded:
    /// `across-envs`; the expert's actions are each rollout's own: `per-rollout`).
    #[serde(default = "Batching::before_it_was_recorded")]
    pub batching: Batching,
    /// The binaries (version, commit, device, threads) whose rollouts the folder holds, the
    /// first one first; empty in folders written before it was recorded. Not part of what a
    /// resumed evaluation must match: a resumption by another binary adds itself here.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub produced_by: Vec<Provenance>,
}

impl EvalInfo {
    /// What a resumed evaluation or a shard must match: everything but the producers.
    fn what_is_evaluated(&self) -> EvalInfo {
        EvalInfo { produced_by: vec![], ..self.clone() }
    }

    /// Why this evaluation (A) and `b` may not be comparable rollout by rollout although
    /// they share seeds: another binary, batching, weights, execution, sampling or visual
    /// profile. Empty when a paired test compares the agents alone (docs/eval.md §
    /// Reproducibility); `fovea compare` and `fovea endpoints` print each one as a note.
    pub fn comparability_notes(&self, b: &EvalInfo) -> Vec<String> {
        let a = self;
        let mut notes = Vec::new();
        if let Some(why) = crate::provenance::producers_differ(&a.produced_by, &b.produced_by) {
            notes.push(format!("not one binary: {why}"));
        }
        if a.batching != b.batching {
            notes.push(format!(
                "A's policy calls were batched {} and B's {}: their rollouts follow different numerics",
                a.batching, b.batching
            ));
        }
        let weights = |i: &EvalInfo| i.weights.map_or("-", |w| w.name());
        if a.weights != b.weights {
            notes.push(format!("A ran its {} weights and B its {}", weights(a), weights(b)));
        }
        if a.execute != b.execute {
            notes.push(format!("A executed {} actions per chunk and B {}", a.execute, b.execute));
        }
        if (a.ensemble, a.flow_steps, a.noise_scale) != (b.ensemble, b.flow_steps, b.noise_scale) {
            notes.push(
                "A and B sampled their actions otherwise (ensembling, flow steps or noise scale)".into(),
            );
        }
        if a.visual != b.visual {
            notes.push(format!(
                "A rendered the {} visual profile and B the {}",
                a.visual.name(),
                b.visual.name()
            ));
        }
        notes
    }
}

/// eval.json's `weights`: `ema` or `live`, `-` for the scripted expert (which has none).
mod weights_or_dash {
    use fovea_policy::train::Weights;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(w: &Option<Weights>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(w.map_or("-", Weights::name))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<Weights>, D::Error> {
        match String::deserialize(d)?.as_str() {
            "-" => Ok(None),
            name => Weights::parse(name).map(Some).map_err(serde::de::Error::custom),
        }
    }
}

fn is_cpu(v: &VisualProfile) -> bool {
    *v == VisualProfile::Cpu
}

/// What a sharded evaluation evaluates as a whole.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardPlan {
    /// Task variants, in order.
    pub variants: Vec<String>,
    /// Rollouts per variant: the first `episodes` published seeds (unless `seeds`).
    pub episodes: usize,
    /// `START..END` when a seed range is evaluated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seeds: Option<String>,
}

impl EvalOptions {
    fn shard_plan(&self) -> Option<ShardPlan> {
        self.shard.map(|_| ShardPlan {
            variants: self.task_variants.iter().map(|v| v.name().to_string()).collect(),
            episodes: self.episodes,
            seeds: self.seed_range.map(|(a, b)| format!("{a}..{b}")),
        })
    }
}

impl EvalInfo {
    /// The `eval.json` of the evaluation folder `dir`.
    pub fn read(dir: &Path) -> Result<EvalInfo, EvalError> {
        let path = dir.join("eval.json");
        if !path.is_file() {
            let why = format!("{} is not an evaluation folder (run fovea eval into it)", dir.display());
            return Err(EvalError::Config(why));
        }
        let text = std::fs::read_to_string(&path).map_err(|e| file_err(&path, e))?;
        serde_json::from_str(&text).map_err(|e| file_err(&path, e))
    }
}

/// `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalSummary {
    /// What was evaluated.
    pub info: EvalInfo,
    /// Per task variant.
    pub aggregates: Vec<Aggregate>,
}

/// The aggregates as a table, a line per task variant under a heading line.
impl std::fmt::Display for EvalSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} (step {}, {} weights): {:<16} {:>9} {:>16} {:>15}",
            self.info.policy_variant,
            self.info.step,
            self.info.weights.map_or("-", Weights::name),
            "variant",
            "success",
            "95 % interval",
            "mean max reward"
        )?;
        for a in &self.aggregates {
            write!(
                f,
                "\n    {:<16} {:>3}/{:<3} {:>5.1} %  [{:>5.1}, {:>5.1}] %  {:>10.2}",
                a.variant,
                a.successes,
                a.episodes,
                100.0 * a.success_rate,
                100.0 * a.ci_low,
                100.0 * a.ci_high,
                a.mean_max_reward
            )?;
            if a.physics_resets > 0 {
                write!(
                    f,
                    "\n    {:<16} {} rollout(s) ended by a physics reset (MuJoCo found the state diverging)",
                    "", a.physics_resets
                )?;
            }
        }
        Ok(())
    }
}

/// Where `fovea eval` writes by default: `RUN/eval/STEP` for a checkpoint folder
/// `RUN/checkpoints/STEP`, `eval/NAME` (in the working folder) for a weights file `NAME.safetensors`.
pub fn default_eval_dir(checkpoint: &Path) -> PathBuf {
    if fovea_policy::weights_file::is_weights_file(checkpoint) {
        return PathBuf::from("eval").join(checkpoint.file_stem().unwrap_or_default());
    }
    let step = checkpoint.file_name().map(|s| s.to_os_string()).unwrap_or_default();
    match checkpoint.parent().and_then(Path::parent) {
        Some(run) => run.join("eval").join(step),
        None => PathBuf::from("eval").join(step),
    }
}

/// Reads `episodes.jsonl`, dropping a torn last line (an interrupted append).
pub fn read_episodes(path: &Path) -> Vec<EpisodeResult> {
    std::fs::read_to_string(path)
        .map(|t| t.lines().filter_map(|l| serde_json::from_str(l).ok()).collect())
        .unwrap_or_default()
}

/// Evaluates the policy of a checkpoint (or of a run's latest checkpoint).
pub fn evaluate_checkpoint(
    checkpoint: &Path,
    out: &Path,
    options: &EvalOptions,
    on_episode: impl FnMut(&EpisodeResult, usize, usize),
) -> Result<EvalSummary, EvalError> {
    let (mut policy, info) = load_policy(checkpoint, options.weights, options.device)?;
    if let Some(n) = options.flow_steps {
        if n == 0 {
            return Err(EvalError::Config("--flow-steps must be at least 1".into()));
        }
        policy.config.flow_steps = n;
    }
    let (h, w) = policy.config.image_size;
    let (rw, rh) = options.rollout.image_size;
    // The fovea's footprint in the rendered frame's pixels.
    let fovea_px = policy.config.variant.uses_gaze().then(|| {
        let (fh, fw) = policy.config.fovea;
        ((fw as f64 * rw as f64 / w as f64) as i32, (fh as f64 * rh as f64 / h as f64) as i32)
    });
    let eval_info = EvalInfo {
        task: options.rollout.task,
        agent: checkpoint.display().to_string(),
        step: info.step,
        policy_variant: policy.config.variant.to_string(),
        preset: policy.config.preset.clone(),
        weights: Some(options.weights),
        execute: options.execute,
        seeds: options.seed_range.map(|(a, b)| format!("{a}..{b}")),
        ensemble: options.ensemble,
        flow_steps: options.flow_steps,
        noise_scale: options.noise_scale,
        visual: options.rollout.visual,
        shard: options.shard.map(|s| s.to_string()),
        shard_of: options.shard_plan(),
        batching: options.batching,
        produced_by: vec![Provenance::current(Some(options.device))],
    };
    let mut agent = PolicyAgent::new(policy, options.rollout.envs, options.execute)?
        .with_ensemble(options.ensemble)?
        .with_noise_scale(options.noise_scale.unwrap_or(1.0))?
        .with_batching(options.batching);
    run_eval(&mut agent, eval_info, out, options, fovea_px, on_episode)
}

/// Evaluates the scripted expert through the same rollout path.
pub fn evaluate_expert(
    out: &Path,
    options: &EvalOptions,
    on_episode: impl FnMut(&EpisodeResult, usize, usize),
) -> Result<EvalSummary, EvalError> {
    let info = EvalInfo {
        task: options.rollout.task,
        agent: "expert".into(),
        step: 0,
        policy_variant: "expert".into(),
        preset: "-".into(),
        weights: None,
        execute: 1,
        seeds: options.seed_range.map(|(a, b)| format!("{a}..{b}")),
        ensemble: None,
        flow_steps: None,
        noise_scale: None,
        visual: options.rollout.visual,
        shard: options.shard.map(|s| s.to_string()),
        shard_of: options.shard_plan(),
        batching: Batching::PerRollout,
        produced_by: vec![Provenance::current(None)],
    };
    let mut agent = ExpertAgent::new(options.rollout.envs);
    run_eval(&mut agent, info, out, options, None, on_episode)
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), EvalError> {
    let text = serde_json::to_string_pretty(value).expect("serialisable");
    fovea_sim::image::write_atomic(path, text.as_bytes()).map_err(|e| file_err(path, e))
}

fn run_eval(
    agent: &mut dyn Agent,
    mut info: EvalInfo,
    out: &Path,
    options: &EvalOptions,
    fovea_px: Option<(i32, i32)>,
    mut on_episode: impl FnMut(&EpisodeResult, usize, usize),
) -> Result<EvalSummary, EvalError> {
    if options.total_rollouts() == 0 {
        return Err(EvalError::Config(
            "no rollouts to run: evaluate at least one episode of one task variant (a shard K/N needs at least N episodes)".into(),
        ));
    }
    std::fs::create_dir_all(out.join("media")).map_err(|e| file_err(out, e))?;
    let info_path = out.join("eval.json");
    let mut earlier_producers = None;
    if info_path.is_file() {
        let existing = EvalInfo::read(out)?;
        if existing.what_is_evaluated() != info.what_is_evaluated() {
            return Err(EvalError::Config(format!(
                "{} holds an evaluation of {} (step {}, {} weights); choose another --out or remove it",
                out.display(),
                existing.agent,
                existing.step,
                existing.weights.map_or("-", Weights::name)
            )));
        }
        earlier_producers = Some(existing.produced_by);
    }
    let episodes_path = out.join("episodes.jsonl");
    let mut results = read_episodes(&episodes_path);
    // Rewrite without a torn line, keeping only episodes of the requested lists.
    let wanted: Vec<(TaskVariant, u64)> = options
        .task_variants
        .iter()
        .flat_map(|&v| options.seed_list(v).into_iter().map(move |s| (v, s)))
        .collect();
    results.retain(|r| wanted.contains(&(r.variant, r.seed)));
    if let Some(earlier) = earlier_producers {
        // This binary is a producer only if it rolls out something: a rerun of a finished
        // evaluation leaves the record of who made it as it was.
        let me = std::mem::take(&mut info.produced_by);
        info.produced_by =
            if results.len() == wanted.len() { earlier } else { me.into_iter().fold(earlier, with_producer) };
    }
    write_json(&info_path, &info)?;
    let text: String =
        results.iter().map(|r| serde_json::to_string(r).expect("serialisable") + "\n").collect();
    fovea_sim::image::write_atomic(&episodes_path, text.as_bytes())
        .map_err(|e| file_err(&episodes_path, e))?;
    let mut file = std::fs::OpenOptions::new()
        .append(true)
        .open(&episodes_path)
        .map_err(|e| file_err(&episodes_path, e))?;
    let total = wanted.len();
    let mut done = results.len();
    for &variant in &options.task_variants {
        let todo: Vec<u64> = options
            .seed_list(variant)
            .into_iter()
            .filter(|s| !results.iter().any(|r| r.variant == variant && r.seed == *s))
            .collect();
        if todo.is_empty() {
            continue;
        }
        // Media of the first seeds of the whole list, whichever part runs them.
        let whole = EvalOptions { shard: None, ..options.clone() }.seed_list(variant);
        let strips = options.rollout.media_episodes;
        let media_seeds: Vec<u64> = whole.iter().take(strips.max(options.videos)).copied().collect();
        let video_rate = (fovea_sim::robot::recording_fps(), fovea_sim::ControlRate::Policy.ticks_per_step());
        run_rollouts(agent, variant, &todo, &media_seeds, &options.rollout, |result, media| {
            // Media first: an episode counts as done (and is not rerun) once its line is written.
            if let Some(m) = media {
                let position = whole.iter().position(|&s| s == m.seed).unwrap_or(usize::MAX);
                let name = format!("{}-{}", variant.name(), m.seed);
                let file = |kind: &str| out.join("media").join(format!("{name}-{kind}.png"));
                if position < strips {
                    if let Some(strip) = frame_strip(&m, 8, fovea_px) {
                        strip.save_png(&file("frames"))?;
                    }
                    if let Some(strip) = crop_history_strip(&m) {
                        strip.save_png(&file("crops"))?;
                    }
                }
                if position < options.videos {
                    let path = out.join("media").join(format!("{name}.mp4"));
                    episode_video(&m, fovea_px, video_rate, &path)
                        .map_err(|e| RolloutError::Other(e.to_string()))?;
                }
            }
            file.write_all((serde_json::to_string(&result).expect("serialisable") + "\n").as_bytes())
                .and_then(|_| file.flush())
                .map_err(|e| RolloutError::Other(format!("{}: {e}", episodes_path.display())))?;
            done += 1;
            on_episode(&result, done, total);
            results.push(result);
            Ok(())
        })?;
    }
    // Aggregate in the requested variant order.
    let mut ordered = Vec::with_capacity(results.len());
    for v in &options.task_variants {
        ordered.extend(results.iter().filter(|r| r.variant == *v).cloned());
    }
    write_outcomes(out, info, &ordered)
}

/// Writes `summary.json` and `eval_info.json` of `results` (in task-variant order).
fn write_outcomes(out: &Path, info: EvalInfo, results: &[EpisodeResult]) -> Result<EvalSummary, EvalError> {
    let summary = EvalSummary { info, aggregates: aggregate(results) };
    write_json(&out.join("summary.json"), &summary)?;
    // The videos present, sorted: the same list whichever run or shard made them.
    let mut videos: Vec<String> = std::fs::read_dir(out.join("media"))
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.ends_with(".mp4") && !n.starts_with('.'))
                .map(|n| format!("media/{n}"))
                .collect()
        })
        .unwrap_or_default();
    videos.sort();
    write_json(&out.join("eval_info.json"), &lerobot_eval_info(results, videos))?;
    Ok(summary)
}

/// Joins the parts of a sharded evaluation (`--shard K/N`, K = 1..=N, each in its own folder)
/// into `out`: the `eval.json`, `episodes.jsonl` (task variant by task variant, seeds
/// ascending), `summary.json`, `eval_info.json` and media the unsharded evaluation writes.
/// Refused unless the parts evaluate the same agent the same way, are the N distinct shards
/// of one N, and are complete (their seeds together are each task variant's whole list).
pub fn merge_evaluations(out: &Path, parts: &[PathBuf]) -> Result<EvalSummary, EvalError> {
    if parts.is_empty() {
        return Err(EvalError::Config("name the folders of the shards to merge".into()));
    }
    let same = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if parts.iter().any(|p| same(p, out)) {
        return Err(EvalError::Config(format!(
            "{} is one of the parts: merge into a new folder",
            out.display()
        )));
    }
    if out.exists() && std::fs::read_dir(out).map_or(true, |mut d| d.next().is_some()) {
        return Err(EvalError::Config(format!("{} exists: merge into a new folder", out.display())));
    }
    let mut infos = Vec::with_capacity(parts.len());
    for part in parts {
        infos.push(EvalInfo::read(part)?);
    }
    let mut shards = Vec::with_capacity(parts.len());
    for (part, info) in parts.iter().zip(&infos) {
        let text = info.shard.as_deref().ok_or_else(|| {
            EvalError::Config(format!("{} is not a shard (its eval.json has no shard K/N)", part.display()))
        })?;
        shards.push(Shard::parse(text).map_err(|e| EvalError::Config(format!("{}: {e}", part.display())))?);
    }
    let count = shards[0].count;
    let mut indices: Vec<usize> = shards.iter().map(|s| s.index).collect();
    indices.sort_unstable();
    if shards.iter().any(|s| s.count != count) || indices != (1..=count).collect::<Vec<_>>() {
        let have: Vec<String> = shards.iter().map(|s| s.to_string()).collect();
        return Err(EvalError::Config(format!(
            "the parts must be the shards 1/{count} … {count}/{count}, each once; got {}",
            have.join(", ")
        )));
    }
    let strip = |i: &EvalInfo| EvalInfo { shard: None, shard_of: None, ..i.what_is_evaluated() };
    let mut merged_info = strip(&infos[0]);
    merged_info.produced_by =
        infos.iter().flat_map(|i| i.produced_by.iter().cloned()).fold(vec![], with_producer);
    if let Some((part, _)) = parts.iter().zip(&infos).find(|(_, i)| strip(i) != strip(&infos[0])) {
        return Err(EvalError::Config(format!(
            "{} evaluates something else than {} (agent, weights or execution differ in eval.json)",
            part.display(),
            parts[0].display()
        )));
    }
    let plan = infos[0].shard_of.clone().ok_or_else(|| {
        EvalError::Config(format!(
            "{} records no plan of the whole evaluation (shard it again with this fovea)",
            parts[0].display()
        ))
    })?;
    if let Some((part, _)) = parts.iter().zip(&infos).find(|(_, i)| i.shard_of.as_ref() != Some(&plan)) {
        return Err(EvalError::Config(format!(
            "{} is a shard of another evaluation than {} (task variants, episodes or seeds differ)",
            part.display(),
            parts[0].display()
        )));
    }
    let part_results: Vec<Vec<EpisodeResult>> =
        parts.iter().map(|p| read_episodes(&p.join("episodes.jsonl"))).collect();
    let all: Vec<EpisodeResult> = part_results.iter().flatten().cloned().collect();
    let range = plan
        .seeds
        .as_deref()
        .map(crate::seeds::parse_range)
        .transpose()
        .map_err(|e| EvalError::Config(e.0))?;
    let mut ordered = Vec::with_capacity(all.len());
    for name in &plan.variants {
        let variant: TaskVariant =
            name.parse().map_err(|e: fovea_sim::SimError| EvalError::Config(e.to_string()))?;
        // The whole list the shards split, as the unsharded evaluation runs it.
        let list: Vec<u64> = match range {
            Some((a, b)) => (a..=b).collect(),
            None => seeds(variant, plan.episodes),
        };
        let mut of_variant: Vec<EpisodeResult> =
            all.iter().filter(|r| r.variant == variant).cloned().collect();
        of_variant.sort_by_key(|r| r.seed);
        for (part, (shard, results)) in parts.iter().zip(shards.iter().zip(&part_results)) {
            let mut mine: Vec<u64> =
                results.iter().filter(|r| r.variant == variant).map(|r| r.seed).collect();
            mine.sort_unstable();
            if mine != shard.select(&list) {
                return Err(EvalError::Config(format!(
                    "{}: shard {shard} holds {} of its {} {variant} rollouts; finish every shard first (rerun its `fovea eval … --shard K/N`: it resumes)",
                    part.display(),
                    mine.len(),
                    shard.select(&list).len()
                )));
            }
        }
        ordered.extend(of_variant);
    }
    std::fs::create_dir_all(out.join("media")).map_err(|e| file_err(out, e))?;
    for part in parts {
        let Ok(entries) = std::fs::read_dir(part.join("media")) else { continue };
        for entry in entries.flatten().filter(|e| !e.file_name().to_string_lossy().starts_with('.')) {
            let to = out.join("media").join(entry.file_name());
            std::fs::copy(entry.path(), &to).map_err(|e| file_err(&to, e))?;
        }
    }
    write_json(&out.join("eval.json"), &merged_info)?;
    let text: String =
        ordered.iter().map(|r| serde_json::to_string(r).expect("serialisable") + "\n").collect();
    let episodes_path = out.join("episodes.jsonl");
    fovea_sim::image::write_atomic(&episodes_path, text.as_bytes())
        .map_err(|e| file_err(&episodes_path, e))?;
    write_outcomes(out, merged_info, &ordered)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(json: serde_json::Value) -> EvalInfo {
        let mut base = serde_json::json!({
            "task": "thread-needle", "agent": "run", "step": 30000, "policy_variant": "crop+8obs",
            "preset": "cpu", "weights": "ema", "execute": 8, "batching": "per-rollout",
        });
        base.as_object_mut().unwrap().extend(json.as_object().unwrap().clone());
        serde_json::from_value(base).unwrap()
    }

    #[test]
    fn comparability_notes_name_each_difference_but_the_agent() {
        let a = info(serde_json::json!({}));
        // Another agent alone: nothing to note but the missing binaries of both.
        let other_agent = info(serde_json::json!({"agent": "other", "policy_variant": "8obs", "step": 5000}));
        assert_eq!(
            a.comparability_notes(&other_agent),
            vec!["not one binary: neither records the binary that produced it (written before fovea recorded it)"]
        );
        let b = info(serde_json::json!({
            "batching": "across-envs", "weights": "live", "execute": 4, "flow_steps": 10, "visual": "quality",
        }));
        let notes = a.comparability_notes(&b);
        assert_eq!(notes.len(), 6, "{notes:?}");
        assert!(notes[1].starts_with("A's policy calls were batched per-rollout and B's across-envs"));
        assert_eq!(notes[2], "A ran its ema weights and B its live");
        assert_eq!(notes[3], "A executed 8 actions per chunk and B 4");
        assert!(notes[4].contains("sampled their actions otherwise"));
        assert_eq!(notes[5], "A rendered the cpu visual profile and B the quality");
    }
}
