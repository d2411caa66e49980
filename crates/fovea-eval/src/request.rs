//! One evaluation request resolved into jobs: which checkpoints (a checkpoint folder, a run's
//! latest or every checkpoint, a weights file, or the scripted expert), which weights, which
//! task (the training data's), and where each evaluation is written. What `fovea eval`,
//! `fovea train --eval-every` and the ablation grid share.

use crate::evaluate::{
    default_eval_dir, evaluate_checkpoint, evaluate_expert, EvalError, EvalOptions, EvalSummary,
};
use crate::metrics::EpisodeResult;
use fovea_policy::train::{latest_checkpoint, list_checkpoints, read_run_info, run_dir_of, Weights};
use fovea_policy::weights_file;
use fovea_sim::{Task, TaskVariant};
use std::path::{Path, PathBuf};

/// What an evaluation runs.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalAgent {
    /// A checkpoint folder (`RUN/checkpoints/STEP`), a run folder or a weights file.
    Checkpoint(PathBuf),
    /// The scripted expert through the same rollout path.
    Expert,
}

/// An evaluation as a user asks for it; [`EvalRequest::plan`] resolves it.
#[derive(Clone, Debug)]
pub struct EvalRequest {
    /// What to evaluate.
    pub agent: EvalAgent,
    /// The task asked for (`None`: the training data's; thread-needle for the expert).
    pub task: Option<Task>,
    /// The weights asked for (`None`: EMA, or the one a weights file holds).
    pub weights: Option<Weights>,
    /// Every checkpoint of the run, each into its own folder.
    pub all_checkpoints: bool,
    /// Output folder (`None`: `RUN/eval/STEP`, with the seed range or shard in its name).
    pub out: Option<PathBuf>,
    /// Seeds, task variants, rollout settings; its task and weights are set by the plan.
    pub options: EvalOptions,
}

/// One evaluation to run.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalJob {
    /// The checkpoint or weights file (`None`: the expert).
    pub checkpoint: Option<PathBuf>,
    /// Where it is written.
    pub out: PathBuf,
    /// A short name for progress lines (the step, or `expert`).
    pub label: String,
}

/// A resolved request.
#[derive(Clone, Debug)]
pub struct EvalPlan {
    /// The options every job runs with (task and weights resolved).
    pub options: EvalOptions,
    /// The evaluations, in order.
    pub jobs: Vec<EvalJob>,
    /// What the user should know (tuning seeds that overlap the published ones, data of
    /// another scene version).
    pub warnings: Vec<String>,
}

impl EvalRequest {
    /// The request for `agent` with `options` and every other choice left to the plan.
    pub fn new(agent: EvalAgent, options: EvalOptions) -> Self {
        EvalRequest { agent, task: None, weights: None, all_checkpoints: false, out: None, options }
    }

    /// Resolves the request; refuses what cannot work (another task than the training data's,
    /// a run without checkpoints, live weights from a file that holds EMA ones).
    pub fn plan(&self) -> Result<EvalPlan, EvalError> {
        let mut options = self.options.clone();
        let mut warnings = Vec::new();
        if let Some(v) = options.seed_range.and_then(crate::seeds::overlaps_published) {
            warnings.push(format!(
                "--seeds overlaps the published {v} test seeds (docs/eval.md): do not tune on them"
            ));
        }
        options.rollout.task = self.task.unwrap_or_default();
        let path = match &self.agent {
            EvalAgent::Expert => {
                let out = self.out.clone().ok_or_else(|| EvalError::Config("--expert needs --out".into()))?;
                options.weights = self.weights.unwrap_or(Weights::Ema);
                let jobs = vec![EvalJob { checkpoint: None, out, label: "expert".into() }];
                keep_the_tasks_variants(&mut options, &mut warnings)?;
                return Ok(EvalPlan { options, jobs, warnings });
            }
            EvalAgent::Checkpoint(path) => path,
        };
        let file = weights_file::is_weights_file(path).then(|| weights_file::read_info(path)).transpose()?;
        options.weights = match (&file, self.weights) {
            (Some(f), Some(asked)) if asked != f.weights => {
                return Err(EvalError::Config(format!(
                    "{} holds {} weights only (leave out --weights)",
                    path.display(),
                    f.weights
                )))
            }
            (Some(f), _) => f.weights,
            (None, asked) => asked.unwrap_or_default(),
        };
        let run = if file.is_some() { None } else { run_dir_of(path) };
        let trained_on = match (&file, &run) {
            (Some(f), _) => Some((f.dataset.clone(), path.clone())),
            (None, Some(run)) => Some((read_run_info(run)?.dataset, run.clone())),
            (None, None) => None,
        };
        if let Some((dataset, source)) = trained_on {
            options.rollout.image_size = dataset.image_size;
            let trained = dataset.task;
            if self.task.is_some_and(|asked| asked != trained) {
                return Err(EvalError::Config(format!(
                    "{} was trained on {trained} data; it cannot be evaluated on {} (leave out --task to use {trained})",
                    source.display(),
                    options.rollout.task
                )));
            }
            options.rollout.task = trained;
            let what = format!("the training data of {}", source.display());
            warnings.extend(fovea_sim::scene_version_mismatch(&what, dataset.scene_version.as_deref()));
        }
        let checkpoints: Vec<PathBuf> = if self.all_checkpoints {
            let run = run.ok_or_else(|| {
                EvalError::Config("--all-checkpoints needs a run folder (with run.json)".into())
            })?;
            let all = list_checkpoints(&run);
            if all.is_empty() {
                return Err(EvalError::Config(format!(
                    "{} has no checkpoints yet: train it first (fovea train)",
                    run.display()
                )));
            }
            all
        } else if file.is_some() || path.join("checkpoint.json").is_file() {
            vec![path.clone()]
        } else {
            match run.as_ref().and_then(|r| latest_checkpoint(r)) {
                Some(c) => vec![c],
                None => {
                    return Err(EvalError::Config(format!(
                        "{} is neither a checkpoint folder nor a run with checkpoints (train it first: fovea train)",
                        path.display()
                    )))
                }
            }
        };
        let jobs = checkpoints
            .into_iter()
            .map(|ckpt| {
                let out = match (&self.out, self.all_checkpoints) {
                    (Some(o), false) => o.clone(),
                    (Some(o), true) => o.join(ckpt.file_name().unwrap_or_default()),
                    (None, _) => default_out(&ckpt, &options),
                };
                let label = ckpt.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
                EvalJob { checkpoint: Some(ckpt), out, label }
            })
            .collect();
        keep_the_tasks_variants(&mut options, &mut warnings)?;
        Ok(EvalPlan { options, jobs, warnings })
    }
}

/// Drops the task variants the task lacks (color-cubes has no adverse object), with a
/// warning; refuses a request left with none.
fn keep_the_tasks_variants(options: &mut EvalOptions, warnings: &mut Vec<String>) -> Result<(), EvalError> {
    let task = options.rollout.task;
    let (kept, dropped): (Vec<TaskVariant>, Vec<TaskVariant>) =
        options.task_variants.iter().partition(|v| task.has_variant(**v));
    let known = || task.variants().iter().map(|v| v.name()).collect::<Vec<_>>().join(", ");
    if !dropped.is_empty() {
        let names: Vec<&str> = dropped.iter().map(|v| v.name()).collect();
        warnings.push(format!(
            "{task} has no {} variant (the original has none): skipped; its variants: {}",
            names.join(", "),
            known()
        ));
    }
    if kept.is_empty() {
        return Err(EvalError::Config(format!(
            "none of the task variants asked for exists in {task}; its variants: {}",
            known()
        )));
    }
    options.task_variants = kept;
    Ok(())
}

impl EvalPlan {
    /// Runs one job, reporting each finished rollout as (result, done, total).
    pub fn run_job(
        &self,
        job: &EvalJob,
        on_episode: impl FnMut(&EpisodeResult, usize, usize),
    ) -> Result<EvalSummary, EvalError> {
        match &job.checkpoint {
            Some(ckpt) => evaluate_checkpoint(ckpt, &job.out, &self.options, on_episode),
            None => evaluate_expert(&job.out, &self.options, on_episode),
        }
    }
}

/// `RUN/eval/STEP`, with `-seeds-START-END` and `-shard-K-of-N` appended when they apply.
fn default_out(checkpoint: &Path, options: &EvalOptions) -> PathBuf {
    let dir = default_eval_dir(checkpoint);
    let mut name = dir.file_name().unwrap_or_default().to_string_lossy().to_string();
    if let Some((start, end)) = options.seed_range {
        name += &format!("-seeds-{start}-{end}");
    }
    if let Some(shard) = options.shard {
        name += &format!("-shard-{}-of-{}", shard.index, shard.count);
    }
    dir.with_file_name(name)
}

/// Evaluations of a training's checkpoints as they are written (`fovea train --eval-every N`):
/// each checkpoint whose step is a multiple of `every`, into its default folder.
#[derive(Clone, Debug)]
pub struct CheckpointEvaluations {
    every: u64,
    options: EvalOptions,
}

impl CheckpointEvaluations {
    /// Every `every` steps (≥ 1), with `options`.
    pub fn new(every: u64, options: EvalOptions) -> Result<Self, EvalError> {
        if every == 0 {
            return Err(EvalError::Config("--eval-every must be at least 1 step".into()));
        }
        Ok(CheckpointEvaluations { every, options })
    }

    /// The plan for the checkpoint folder just written (`RUN/checkpoints/STEP`), when its step
    /// is one to evaluate.
    pub fn plan_for(&self, checkpoint: &Path) -> Option<Result<EvalPlan, EvalError>> {
        let step: u64 = checkpoint.file_name()?.to_str()?.parse().ok()?;
        step.is_multiple_of(self.every).then(|| {
            EvalRequest::new(EvalAgent::Checkpoint(checkpoint.to_path_buf()), self.options.clone()).plan()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeds::Shard;

    #[test]
    fn default_folders_name_the_seed_range_and_the_shard() {
        let ckpt = Path::new("runs/a/checkpoints/000100");
        let mut options = EvalOptions::default();
        assert_eq!(default_out(ckpt, &options), Path::new("runs/a/eval/000100"));
        options.seed_range = Some((500000, 500099));
        options.shard = Some(Shard { index: 2, count: 4 });
        assert_eq!(
            default_out(ckpt, &options),
            Path::new("runs/a/eval/000100-seeds-500000-500099-shard-2-of-4")
        );
    }

    #[test]
    fn requests_that_cannot_work_are_refused_before_any_rollout() {
        let expert = EvalRequest::new(EvalAgent::Expert, EvalOptions::default());
        assert!(expert.plan().unwrap_err().to_string().contains("--out"));
        let plan = EvalRequest { out: Some("e".into()), ..expert }.plan().unwrap();
        assert_eq!(plan.jobs, vec![EvalJob { checkpoint: None, out: "e".into(), label: "expert".into() }]);
        let nowhere = std::env::temp_dir().join(format!("fovea-request-{}", std::process::id()));
        let missing = EvalRequest::new(EvalAgent::Checkpoint(nowhere), EvalOptions::default());
        assert!(missing.plan().unwrap_err().to_string().contains("train it first"));
        let tuning = EvalOptions { seed_range: Some((1_000_000, 1_000_010)), ..EvalOptions::default() };
        let plan = EvalRequest { out: Some("e".into()), ..EvalRequest::new(EvalAgent::Expert, tuning) }
            .plan()
            .unwrap();
        assert!(plan.warnings.iter().any(|w| w.contains("do not tune on them")), "{:?}", plan.warnings);
        assert!(Weights::parse("best").unwrap_err().to_string().contains("ema or live"));
    }

    #[test]
    fn variants_the_task_lacks_are_skipped_with_a_warning() {
        use fovea_sim::TaskVariant;
        let expert = |variants: Vec<TaskVariant>| EvalRequest {
            out: Some("e".into()),
            task: Some(Task::COLOR_CUBES),
            ..EvalRequest::new(
                EvalAgent::Expert,
                EvalOptions { task_variants: variants, ..EvalOptions::default() },
            )
        };
        // The default list holds adverse, which color-cubes lacks.
        let plan = expert(EvalOptions::default().task_variants).plan().unwrap();
        assert_eq!(plan.options.task_variants, vec![TaskVariant::InDistribution, TaskVariant::Distractors]);
        assert!(
            plan.warnings.iter().any(|w| w.contains("color-cubes has no adverse variant")),
            "{:?}",
            plan.warnings
        );
        let err = expert(vec![TaskVariant::Adverse]).plan().unwrap_err().to_string();
        assert!(err.contains("in-distribution, distractors, lighting"), "{err}");
    }
}
