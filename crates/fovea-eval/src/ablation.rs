//! The ablation grid of SPEC §5 from one file: collect the dataset if it is missing, train every
//! policy variant, evaluate its checkpoints over the task variants, write the report. Every
//! part is resumable: finished trainings and evaluations are skipped, interrupted ones continue.

use crate::evaluate::{EvalError, EvalOptions, EvalSummary};
use crate::metrics::EpisodeResult;
use crate::report::{load_run, write_report, ReportError};
use crate::request::{EvalAgent, EvalJob, EvalRequest};
use fovea_data::collect::{CollectError, CollectProgress, ScriptedCollection};
use fovea_data::format::DatasetFormat;
use fovea_data::reader::Dataset;
use fovea_data::recorder::RecordingConfig;
use fovea_policy::request::TrainRequest;
use fovea_policy::train::{list_checkpoints, Event, TrainError};
use fovea_policy::PolicyVariant;
use fovea_sim::{Camera, Task, TaskVariant};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Why an ablation stopped; what finished before stays on disk and is skipped on a rerun.
#[derive(Debug, thiserror::Error)]
pub enum AblationError {
    /// The ablation file cannot work; the message says what would.
    #[error("{0}")]
    Config(String),
    /// Collecting the dataset failed.
    #[error("collecting the dataset")]
    Collect(#[from] CollectError),
    /// A training failed.
    #[error("training {policy_variant}")]
    Train {
        /// The run's policy variant.
        policy_variant: PolicyVariant,
        /// Why.
        #[source]
        source: TrainError,
    },
    /// An evaluation failed.
    #[error("evaluating {policy_variant}")]
    Eval {
        /// The run's policy variant.
        policy_variant: PolicyVariant,
        /// Why.
        #[source]
        source: EvalError,
    },
    /// The report could not be written.
    #[error("writing the report")]
    Report(#[from] ReportError),
}

/// The ablation file (TOML; docs/eval.md, configs/ablation-cpu.toml).
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AblationConfig {
    /// Training dataset (collected first if missing and `collect_episodes` is set).
    pub dataset: PathBuf,
    /// Scripted demonstrations to collect when the dataset is missing (0: never collect).
    #[serde(default)]
    pub collect_episodes: u64,
    /// Task of the collected demonstrations (evaluation uses the dataset's task).
    #[serde(default)]
    pub task: Task,
    /// Output folder: one run folder per policy variant, and `report/`.
    pub out: PathBuf,
    /// Size preset of every run.
    #[serde(default = "default_preset")]
    pub preset: String,
    /// Policy variants (the paper's ablation names).
    #[serde(alias = "variants")]
    pub policy_variants: Vec<String>,
    /// Training steps per run (default: the preset's).
    pub steps: Option<u64>,
    /// Batch size (default: the preset's).
    pub batch_size: Option<usize>,
    /// Checkpoint (and evaluation) interval, steps.
    pub checkpoint_every: Option<u64>,
    /// Evaluate only every k-th checkpoint (and always the last).
    #[serde(default = "one")]
    pub evaluate_every_checkpoint: usize,
    /// Train on the first N episodes.
    pub episodes: Option<usize>,
    /// Task variants to evaluate on.
    #[serde(default = "default_task_variants", alias = "eval_variants")]
    pub task_variants: Vec<String>,
    /// Rollouts per task variant and checkpoint.
    #[serde(default = "default_eval_episodes")]
    pub eval_episodes: usize,
    /// Environments side by side.
    #[serde(default = "default_envs")]
    pub envs: usize,
    /// Training seed.
    #[serde(default)]
    pub seed: u64,
    /// auto, cpu or cuda.
    #[serde(default = "default_device")]
    pub device: String,
}

fn default_preset() -> String {
    "cpu".into()
}
fn one() -> usize {
    1
}
fn default_task_variants() -> Vec<String> {
    vec!["in-distribution".into(), "distractors".into(), "adverse".into()]
}
fn default_eval_episodes() -> usize {
    50
}
fn default_envs() -> usize {
    10
}
fn default_device() -> String {
    "auto".into()
}

/// What an ablation reports while it runs (the CLI draws bars and lines from it).
pub enum AblationEvent<'a> {
    /// The dataset is missing and is being collected.
    Collecting {
        /// Episodes asked for.
        episodes: u64,
        /// Where.
        dataset: &'a Path,
    },
    /// A demonstration was run.
    Collected(&'a CollectProgress),
    /// A run starts (or resumes, or is found finished).
    Training {
        /// Its policy variant.
        policy_variant: PolicyVariant,
        /// Its folder.
        run: &'a Path,
    },
    /// Training progress.
    Train(Event<'a>),
    /// An evaluation starts.
    Evaluating {
        /// Its checkpoint and folder.
        job: &'a EvalJob,
        /// Rollouts it runs.
        rollouts: usize,
    },
    /// A rollout finished: its result, rollouts done, rollouts in all.
    Rollout(&'a EpisodeResult, usize, usize),
    /// An evaluation finished.
    Evaluated(&'a EvalSummary),
}

impl AblationConfig {
    /// Parses and checks an ablation file's text (`origin` names it in errors).
    pub fn parse(text: &str, origin: &str) -> Result<Self, AblationError> {
        let c: AblationConfig =
            toml::from_str(text).map_err(|e| AblationError::Config(format!("{origin}: {e}")))?;
        if c.policy_variants.is_empty() {
            return Err(AblationError::Config(format!(
                "{origin}: `policy_variants` is empty: list at least one of {}",
                PolicyVariant::PAPER.join(", ")
            )));
        }
        c.policy_variants()?;
        c.task_variants()?;
        Ok(c)
    }

    /// Reads and checks an ablation file.
    pub fn load(path: &Path) -> Result<Self, AblationError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| AblationError::Config(format!("reading {}: {e}", path.display())))?;
        Self::parse(&text, &path.display().to_string())
    }

    fn policy_variants(&self) -> Result<Vec<PolicyVariant>, AblationError> {
        self.policy_variants
            .iter()
            .map(|v| PolicyVariant::parse(v).map_err(|e| AblationError::Config(e.to_string())))
            .collect()
    }

    fn task_variants(&self) -> Result<Vec<TaskVariant>, AblationError> {
        self.task_variants
            .iter()
            .map(|v| v.parse::<TaskVariant>().map_err(|e| AblationError::Config(e.to_string())))
            .collect()
    }

    /// Runs the grid; returns the path of report.md.
    pub fn run(&self, mut on_event: impl FnMut(AblationEvent<'_>)) -> Result<PathBuf, AblationError> {
        let device =
            fovea_policy::parse_device(&self.device).map_err(|e| AblationError::Config(e.to_string()))?;
        let task_variants = self.task_variants()?;
        if !self.dataset.join("meta/info.json").is_file() {
            if self.collect_episodes == 0 {
                return Err(AblationError::Config(format!(
                    "dataset {} does not exist; collect it (fovea collect scripted) or set collect_episodes",
                    self.dataset.display()
                )));
            }
            on_event(AblationEvent::Collecting { episodes: self.collect_episodes, dataset: &self.dataset });
            // The demo's recording: both stereo cameras at 320×240, in distribution.
            let recording = RecordingConfig {
                task: self.task,
                cameras: vec![Camera::ZedLeft, Camera::ZedRight],
                image_size: (320, 240),
                format: DatasetFormat::V3_0,
                video: false,
                action_noise: None,
            };
            ScriptedCollection::new(recording, self.collect_episodes)
                .run(&self.dataset, |p| on_event(AblationEvent::Collected(p)))?;
        }
        let mut runs = Vec::new();
        for policy_variant in self.policy_variants()? {
            let run_dir = self.out.join(policy_variant.to_string());
            let mut t =
                TrainRequest::new(self.dataset.clone(), policy_variant, &self.preset, run_dir.clone());
            t.steps = self.steps;
            t.batch_size = self.batch_size;
            t.checkpoint_every = self.checkpoint_every;
            t.episodes = self.episodes;
            t.seed = self.seed;
            t.device = device;
            t.resume = run_dir.join("run.json").is_file();
            on_event(AblationEvent::Training { policy_variant, run: &run_dir });
            t.run(|e| on_event(AblationEvent::Train(e)))
                .map_err(|source| AblationError::Train { policy_variant, source })?;
            let eval_err = |source| AblationError::Eval { policy_variant, source };
            let checkpoints = list_checkpoints(&run_dir);
            let k = self.evaluate_every_checkpoint.max(1);
            for (i, ckpt) in checkpoints.iter().enumerate() {
                if !(i + 1).is_multiple_of(k) && i + 1 != checkpoints.len() {
                    continue;
                }
                let mut options = EvalOptions {
                    task_variants: task_variants.clone(),
                    episodes: self.eval_episodes,
                    device,
                    ..Default::default()
                };
                options.rollout.envs = self.envs;
                let plan = EvalRequest::new(EvalAgent::Checkpoint(ckpt.clone()), options)
                    .plan()
                    .map_err(eval_err)?;
                for job in &plan.jobs {
                    on_event(AblationEvent::Evaluating { job, rollouts: plan.options.total_rollouts() });
                    let summary = plan
                        .run_job(job, |r, done, total| on_event(AblationEvent::Rollout(r, done, total)))
                        .map_err(eval_err)?;
                    on_event(AblationEvent::Evaluated(&summary));
                }
            }
            runs.push(load_run(&run_dir)?);
        }
        let out = self.out.join("report");
        std::fs::create_dir_all(&out).map_err(|e| crate::report::file_err(&out, e))?;
        // Figure 6 needs both stereo cameras.
        let strip = out.join("demonstration_with_gaze.png");
        let demonstration = match Dataset::open(&self.dataset) {
            Ok(d) if d.spec().cameras.contains(&Camera::ZedRight) => {
                let image = crate::media::demonstration_strip(&d, 0, 8)
                    .map_err(|e| crate::report::file_err(&self.dataset, e))?;
                image.save_png(&strip).map_err(|e| crate::report::file_err(&strip, e))?;
                Some(strip)
            }
            _ => None,
        };
        Ok(write_report(&runs, &out, demonstration.as_deref(), &[])?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ablation_files_name_both_kinds_of_variant_and_old_keys_still_parse() {
        let text = "dataset = 'd'\nout = 'o'\npolicy_variants = ['crop+8obs', '1obs']\ntask_variants = ['distractors']\n";
        let c = AblationConfig::parse(text, "a.toml").unwrap();
        assert_eq!(c.policy_variants().unwrap().len(), 2);
        assert_eq!(c.task_variants().unwrap(), vec![TaskVariant::Distractors]);
        assert_eq!((c.preset.as_str(), c.eval_episodes, c.envs), ("cpu", 50, 10));
        // The keys of files written before the rename.
        let old = "dataset = 'd'\nout = 'o'\nvariants = ['1obs']\neval_variants = ['adverse']\n";
        assert_eq!(
            AblationConfig::parse(old, "old.toml").unwrap().task_variants().unwrap(),
            vec![TaskVariant::Adverse]
        );
        // Bad input names the file and what would work.
        let bad = |text: &str| AblationConfig::parse(text, "bad.toml").unwrap_err().to_string();
        assert!(bad("dataset = 'd'\nout = 'o'\npolicy_variants = []\n").contains("crop+8obs"));
        assert!(
            bad("dataset = 'd'\nout = 'o'\npolicy_variants = ['zoom+1obs']\n").contains("unknown variant")
        );
        assert!(bad("dataset = 'd'\nout = 'o'\npolicy_variants = ['1obs']\ntask_variants = ['moon']\n")
            .contains("in-distribution"));
        assert!(bad("dataset = 'd'\nout = 'o'\npolicy_variants = ['1obs']\nstepz = 3\n").contains("bad.toml"));
    }
}
