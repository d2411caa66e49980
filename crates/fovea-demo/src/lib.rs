//! The demo (`fovea demo`, the README's main command): the whole loop at small scale, as typed
//! steps ([`DemoStep`]) that report what they do as events ([`DemoEvent`]); the CLI only
//! draws them. Every task variant rendered from every camera; scripted demonstrations with
//! synthetic gaze collected into a LeRobot dataset and validated; one episode teleoperated
//! through the teleop server by the scripted bot; a policy trained on the demonstrations; its
//! checkpoints evaluated over the task variants; the report with the paper's figures; and a
//! few rollouts, with videos, of the published crop+8obs weights of the CPU protocol.
//!
//! ```text
//! OUT/
//!   VARIANT/                 every camera's image of the reset, layout.json, contact sheet
//!   all_variants.png         the variants (rows) by the cameras (columns)
//!   dataset/                 the scripted demonstrations (LeRobot v3.0)
//!   demonstration_with_gaze.png
//!   teleop/                  the bot's episode recorded through the teleop server
//!   runs/VARIANT/            the training run, its evaluations under eval/
//!   report/report.md         the report
//!   published-crop+8obs/     the published weights' rollouts (videos in media/)
//! ```

#![warn(missing_docs)]

use fovea_data::collect::{CollectError, CollectSummary, ScriptedCollection};
use fovea_data::format::{DatasetError, DatasetFormat};
use fovea_data::reader::Dataset;
use fovea_data::recorder::RecordingConfig;
use fovea_eval::ablation::AblationEvent;
use fovea_eval::evaluate::{EvalError, EvalOptions, EvalSummary};
use fovea_eval::report::{load_run, write_report, ReportError};
use fovea_eval::request::{EvalAgent, EvalRequest};
use fovea_policy::request::TrainRequest;
use fovea_policy::run::{Summary, TrainError};
use fovea_policy::PolicyVariant;
use fovea_sim::bench::{BenchReport, SimBench};
use fovea_sim::snapshot::render_reset;
use fovea_sim::{Camera, Image, SimError, Task, TaskVariant, VisualProfile};
use fovea_teleop::protocol::LatencyStats;
use fovea_teleop::TeleopError;
use std::path::{Path, PathBuf};

/// What the demo does, and at what size.
#[derive(Clone, Debug)]
pub struct DemoConfig {
    /// Output folder.
    pub out: PathBuf,
    /// The task of every step.
    pub task: Task,
    /// Reset seed of the rendered scenes.
    pub seed: u64,
    /// Scripted demonstrations to collect.
    pub episodes: u64,
    /// Image size of the rendered scenes and the demonstrations (both stereo cameras).
    pub image_size: (u32, u32),
    /// The policy variant trained.
    pub policy_variant: PolicyVariant,
    /// Its size preset.
    pub preset: String,
    /// Training steps; a checkpoint (and its evaluation) at half of them and at the end.
    pub steps: u64,
    /// Evaluation rollouts per task variant of each checkpoint.
    pub eval_episodes: usize,
    /// Episodes the bot teleoperates through the server.
    pub teleop_episodes: u64,
    /// The published crop+8obs weights of the CPU protocol; evaluated when the file exists and
    /// was trained on `task`.
    pub published_weights: PathBuf,
    /// Rollouts per task variant of the published weights, each with a video.
    pub published_episodes: usize,
}

impl DemoConfig {
    /// The README's demo: thread-needle, ten demonstrations at 320×240, a `cpu`-preset
    /// crop+8obs policy trained for 2 000 steps, ten rollouts per task variant, and three of
    /// the published weights (`docs/results/cpu-protocol/weights/crop+8obs.safetensors`,
    /// relative to the repository's root, where the README runs it).
    pub fn readme(out: PathBuf) -> Self {
        DemoConfig {
            out,
            task: Task::THREAD_NEEDLE,
            seed: 7,
            episodes: 10,
            image_size: (320, 240),
            policy_variant: PolicyVariant::parse("crop+8obs").expect("a paper variant"),
            preset: "cpu".into(),
            steps: 2000,
            eval_episodes: 10,
            teleop_episodes: 1,
            published_weights: "docs/results/cpu-protocol/weights/crop+8obs.safetensors".into(),
            published_episodes: 3,
        }
    }
}

/// The demo's steps, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DemoStep {
    /// Every task variant's reset from every camera.
    Render,
    /// Scripted demonstrations with synthetic gaze.
    Collect,
    /// The dataset checked, one demonstration drawn with its gaze.
    Validate,
    /// The simulation's speed.
    SimBench,
    /// The bot's episode through the teleop server.
    Teleop,
    /// Training the policy.
    Train,
    /// Its checkpoints over the task variants.
    Evaluate,
    /// The report.
    Report,
    /// The published weights' rollouts.
    Published,
}

/// What the demo reports as it goes.
pub enum DemoEvent<'a> {
    /// A step begins.
    Step(DemoStep),
    /// One task variant's cameras are written to `dir` (`done` of `total` variants).
    Rendered {
        /// The variant.
        variant: TaskVariant,
        /// Its folder.
        dir: &'a Path,
        /// Variants done.
        done: usize,
        /// Variants in all.
        total: usize,
    },
    /// Every variant's images on one sheet: rows `variants`, columns the cameras.
    ContactSheet {
        /// The sheet.
        path: &'a Path,
        /// Its rows.
        variants: &'a [TaskVariant],
    },
    /// Collection, training and evaluation progress, as the ablation grid reports it.
    Run(AblationEvent<'a>),
    /// The demonstrations are collected.
    CollectDone {
        /// Where.
        dataset: &'a Path,
        /// What the collection did.
        summary: &'a CollectSummary,
    },
    /// The dataset is valid; `strip` shows its first demonstration with the gaze.
    Validated {
        /// The dataset.
        dataset: &'a Path,
        /// Its episodes.
        episodes: usize,
        /// Its frames.
        frames: u64,
        /// Figure 6's strip.
        strip: &'a Path,
    },
    /// Something the user should know (a task variant the task lacks, data of another scene).
    Warning(&'a str),
    /// The training data is loaded.
    TrainingData {
        /// Episodes and frames, and whether the frame cache came from its file.
        episodes: usize,
        /// Frames.
        frames: usize,
        /// Loaded from the cache file (else decoded).
        from_cache: bool,
        /// Seconds it took.
        load_s: f64,
    },
    /// The training run is complete.
    Trained(&'a Summary),
    /// The simulation's speed, one report per visual profile.
    SimBench(&'a [BenchReport]),
    /// The bot saved episode `index` through the teleop server.
    TeleopSaved {
        /// The episode.
        index: u64,
        /// Its round trips.
        latency: &'a LatencyStats,
    },
    /// The teleop dataset is complete.
    Teleoperated(&'a Path),
    /// report.md is written.
    Report(&'a Path),
    /// The published weights are not evaluated, and why.
    PublishedSkipped(String),
    /// The published weights' evaluation is written to the folder.
    Published(&'a EvalSummary, &'a Path),
}

/// Where the demo's results are.
#[derive(Clone, Debug)]
pub struct DemoSummary {
    /// Every variant by every camera.
    pub contact_sheet: PathBuf,
    /// The scripted demonstrations.
    pub dataset: PathBuf,
    /// The training run.
    pub run: PathBuf,
    /// report.md.
    pub report: PathBuf,
    /// The published weights' evaluation, if it ran.
    pub published: Option<PathBuf>,
}

/// Why the demo stopped.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// Rendering or benchmarking the simulation failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// Collecting the demonstrations failed.
    #[error(transparent)]
    Collect(#[from] CollectError),
    /// The dataset could not be read, or is not valid.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// Teleoperation through the server failed.
    #[error("teleoperation through the server")]
    Teleop(#[from] TeleopError),
    /// Training failed.
    #[error("training")]
    Train(#[from] TrainError),
    /// An evaluation failed.
    #[error("evaluating")]
    Eval(#[from] EvalError),
    /// The report could not be written.
    #[error(transparent)]
    Report(#[from] ReportError),
    /// A folder of an earlier demo could not be removed.
    #[error("removing {0}")]
    Clear(PathBuf, #[source] std::io::Error),
    /// A file or folder could not be written.
    #[error("writing {0}")]
    Write(PathBuf, #[source] std::io::Error),
    /// The published weights' file could not be read.
    #[error("reading the published weights")]
    Published(#[source] TrainError),
    /// Something the demo checks is not as it should be.
    #[error("{0}")]
    Check(String),
}

impl DemoConfig {
    /// Runs every step, reporting to `on_event`. A previous demo's dataset, runs, report and
    /// teleop folder in `out` are removed first: the demo runs from scratch.
    pub fn run(&self, mut on_event: impl FnMut(DemoEvent<'_>)) -> Result<DemoSummary, DemoError> {
        let contact_sheet = self.render(&mut on_event)?;
        let dataset = self.out.join("dataset");
        let runs = self.out.join("runs");
        for old in [dataset.clone(), runs.clone(), self.out.join("report"), self.out.join("teleop")] {
            if old.exists() {
                std::fs::remove_dir_all(&old).map_err(|e| DemoError::Clear(old.clone(), e))?;
            }
        }
        self.collect(&dataset, &mut on_event)?;
        let strip = self.validate(&dataset, &mut on_event)?;

        on_event(DemoEvent::Step(DemoStep::SimBench));
        let reports = SimBench::quick().measure(&[VisualProfile::Cpu])?;
        on_event(DemoEvent::SimBench(&reports));

        on_event(DemoEvent::Step(DemoStep::Teleop));
        let teleop = self.out.join("teleop");
        fovea_teleop::bot::record_through_server(
            self.task,
            &teleop,
            self.teleop_episodes,
            |index, latency| on_event(DemoEvent::TeleopSaved { index, latency }),
        )?;
        on_event(DemoEvent::Teleoperated(&teleop));

        let run = runs.join(self.policy_variant.to_string());
        self.train(&dataset, &run, &mut on_event)?;
        self.evaluate(&run, &mut on_event)?;

        on_event(DemoEvent::Step(DemoStep::Report));
        let report_dir = self.out.join("report");
        std::fs::create_dir_all(&report_dir).map_err(|e| DemoError::Write(report_dir.clone(), e))?;
        let report_strip = report_dir.join("demonstration_with_gaze.png");
        std::fs::copy(&strip, &report_strip).map_err(|e| DemoError::Write(report_strip.clone(), e))?;
        let report = write_report(&[load_run(&run)?], &report_dir, Some(&report_strip), &[])?;
        on_event(DemoEvent::Report(&report));

        let published = self.published(&mut on_event)?;
        Ok(DemoSummary { contact_sheet, dataset, run, report, published })
    }

    /// Every variant's reset from every camera, and the sheet of them all.
    fn render(&self, on_event: &mut impl FnMut(DemoEvent<'_>)) -> Result<PathBuf, DemoError> {
        on_event(DemoEvent::Step(DemoStep::Render));
        let variants = self.task.variants();
        let mut rows = Vec::new();
        for (k, &variant) in variants.iter().enumerate() {
            let dir = self.out.join(variant.name());
            let images = render_reset(
                self.task,
                variant,
                VisualProfile::Cpu,
                self.seed,
                &Camera::ALL,
                self.image_size,
                &dir,
                true,
            )?;
            rows.extend(images.into_iter().map(|(_, i)| i));
            on_event(DemoEvent::Rendered { variant, dir: &dir, done: k + 1, total: variants.len() });
        }
        let sheet = self.out.join("all_variants.png");
        Image::tile(&rows, Camera::ALL.len(), 4).save_png(&sheet)?;
        on_event(DemoEvent::ContactSheet { path: &sheet, variants });
        Ok(sheet)
    }

    /// The scripted demonstrations: both stereo cameras, in distribution.
    fn collect(&self, dataset: &Path, on_event: &mut impl FnMut(DemoEvent<'_>)) -> Result<(), DemoError> {
        on_event(DemoEvent::Step(DemoStep::Collect));
        on_event(DemoEvent::Run(AblationEvent::Collecting { episodes: self.episodes, dataset }));
        let recording = RecordingConfig {
            task: self.task,
            cameras: vec![Camera::ZedLeft, Camera::ZedRight],
            image_size: self.image_size,
            format: DatasetFormat::V3_0,
            video: false,
            action_noise: None,
        };
        let summary = ScriptedCollection::new(recording, self.episodes)
            .run(dataset, |p| on_event(DemoEvent::Run(AblationEvent::Collected(p))))?;
        on_event(DemoEvent::CollectDone { dataset, summary: &summary });
        Ok(())
    }

    /// Checks the dataset and draws its first demonstration with the gaze; the strip's path.
    fn validate(
        &self,
        dataset: &Path,
        on_event: &mut impl FnMut(DemoEvent<'_>),
    ) -> Result<PathBuf, DemoError> {
        on_event(DemoEvent::Step(DemoStep::Validate));
        let d = Dataset::open(dataset)?;
        let problems = d.validate();
        if !problems.is_empty() {
            return Err(DemoError::Check(format!(
                "the demo's dataset {} is not valid: {}",
                dataset.display(),
                problems.join("; ")
            )));
        }
        let strip = self.out.join("demonstration_with_gaze.png");
        fovea_eval::media::demonstration_strip(&d, 0, 8)?.save_png(&strip)?;
        on_event(DemoEvent::Validated {
            dataset,
            episodes: d.episodes.len(),
            frames: d.total_frames(),
            strip: &strip,
        });
        Ok(strip)
    }

    /// The policy, from scratch, with a checkpoint at half of the steps and at the end.
    fn train(
        &self,
        dataset: &Path,
        run: &Path,
        on_event: &mut impl FnMut(DemoEvent<'_>),
    ) -> Result<(), DemoError> {
        on_event(DemoEvent::Step(DemoStep::Train));
        let mut request =
            TrainRequest::new(dataset.to_path_buf(), self.policy_variant, &self.preset, run.to_path_buf());
        request.steps = Some(self.steps);
        request.checkpoint_every = Some((self.steps / 2).max(1));
        let (mut policy, cfg) = request.configs()?;
        let data = request.load_data(&mut policy)?;
        for warning in &data.warnings {
            on_event(DemoEvent::Warning(warning));
        }
        on_event(DemoEvent::TrainingData {
            episodes: data.dataset.episodes,
            frames: data.dataset.frames,
            from_cache: data.from_cache,
            load_s: data.load_s,
        });
        on_event(DemoEvent::Run(AblationEvent::Training { policy_variant: self.policy_variant, run }));
        let summary =
            fovea_policy::train::train(run, &data.train_data(), policy, cfg, &request.options(), |e| {
                on_event(DemoEvent::Run(AblationEvent::Train(e)))
            })?;
        on_event(DemoEvent::Trained(&summary));
        Ok(())
    }

    /// Every checkpoint of the run over the default task variants.
    fn evaluate(&self, run: &Path, on_event: &mut impl FnMut(DemoEvent<'_>)) -> Result<(), DemoError> {
        on_event(DemoEvent::Step(DemoStep::Evaluate));
        for checkpoint in fovea_policy::train::list_checkpoints(run) {
            let options = EvalOptions { episodes: self.eval_episodes, ..Default::default() };
            self.run_evaluation(EvalRequest::new(EvalAgent::Checkpoint(checkpoint), options), on_event)?;
        }
        Ok(())
    }

    /// Runs every job of `request`, reporting as the ablation grid does; the last summary.
    fn run_evaluation(
        &self,
        request: EvalRequest,
        on_event: &mut impl FnMut(DemoEvent<'_>),
    ) -> Result<Option<EvalSummary>, DemoError> {
        let plan = request.plan()?;
        for warning in &plan.warnings {
            on_event(DemoEvent::Warning(warning));
        }
        let mut last = None;
        for job in &plan.jobs {
            on_event(DemoEvent::Run(AblationEvent::Evaluating {
                job,
                rollouts: plan.options.total_rollouts(),
            }));
            let summary = plan.run_job(job, |r, done, total| {
                on_event(DemoEvent::Run(AblationEvent::Rollout(r, done, total)))
            })?;
            on_event(DemoEvent::Run(AblationEvent::Evaluated(&summary)));
            last = Some(summary);
        }
        Ok(last)
    }

    /// A few rollouts of the published weights per task variant, each with a video; the
    /// folder, or `None` where there is nothing to evaluate (said why).
    fn published(&self, on_event: &mut impl FnMut(DemoEvent<'_>)) -> Result<Option<PathBuf>, DemoError> {
        on_event(DemoEvent::Step(DemoStep::Published));
        let file = &self.published_weights;
        if !file.is_file() {
            on_event(DemoEvent::PublishedSkipped(format!(
                "no published weights at {} (run the demo from the repository's root, or name the file with --published-weights)",
                file.display()
            )));
            return Ok(None);
        }
        let trained = fovea_policy::weights_file::read_info(file).map_err(DemoError::Published)?.dataset.task;
        if trained != self.task {
            on_event(DemoEvent::PublishedSkipped(format!(
                "the published weights are for {trained}, not {}: not evaluated",
                self.task
            )));
            return Ok(None);
        }
        let out = self.out.join("published-crop+8obs");
        let options = EvalOptions {
            task_variants: TaskVariant::ALL.to_vec(),
            episodes: self.published_episodes,
            videos: self.published_episodes,
            ..Default::default()
        };
        let mut request = EvalRequest::new(EvalAgent::Checkpoint(file.clone()), options);
        request.out = Some(out.clone());
        if let Some(summary) = self.run_evaluation(request, on_event)? {
            on_event(DemoEvent::Published(&summary, &out));
        }
        Ok(Some(out))
    }
}
