//! Arguments shared by several subcommands.

use anyhow::Result;
use clap::builder::{PossibleValue, TypedValueParser};
use clap::Args;
use fovea_policy::train::Weights;
use fovea_policy::PolicyVariant;
use fovea_sim::{Camera, Task, TaskVariant};
use std::marker::PhantomData;
use std::str::FromStr;

/// A value parser for one of fovea's identities: the value arrives typed (parsed by the
/// library's `FromStr`, whose error names the valid values), and `--help` lists the names the
/// library gives, so that help cannot go stale when a task or variant is added.
pub struct Named<T> {
    names: fn() -> Vec<&'static str>,
    parsed: PhantomData<fn() -> T>,
}

impl<T> Clone for Named<T> {
    fn clone(&self) -> Self {
        Named { names: self.names, parsed: PhantomData }
    }
}

impl<T> TypedValueParser for Named<T>
where
    T: FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Display,
{
    type Value = T;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<T, clap::Error> {
        // "a, b" splits into "a" and " b": spaces around a name are no part of it.
        let text = value.to_string_lossy();
        let text = text.trim();
        text.parse::<T>().map_err(|e| {
            let arg = arg
                .and_then(clap::Arg::get_long)
                .map_or_else(|| "the value".to_string(), |l| format!("'--{l}'"));
            clap::Error::raw(
                clap::error::ErrorKind::InvalidValue,
                format!("invalid value '{text}' for {arg}: {e}\n"),
            )
            .with_cmd(cmd)
        })
    }

    fn possible_values(&self) -> Option<Box<dyn Iterator<Item = PossibleValue> + '_>> {
        Some(Box::new((self.names)().into_iter().map(PossibleValue::new)))
    }
}

/// `--task`: the registry's tasks.
pub fn task_parser() -> Named<Task> {
    Named { names: || Task::all().map(Task::name).collect(), parsed: PhantomData }
}

/// `--task-variant(s)`: the four variants.
pub fn task_variant_parser() -> Named<TaskVariant> {
    Named { names: || TaskVariant::ALL.map(TaskVariant::name).to_vec(), parsed: PhantomData }
}

/// `--policy-variant`: the paper's six listed (any `[crop+|downscaled+|state+]Nobs` parses).
pub fn policy_variant_parser() -> Named<PolicyVariant> {
    Named { names: || PolicyVariant::PAPER.to_vec(), parsed: PhantomData }
}

/// `--weights`: `ema` or `live`.
pub fn weights_parser() -> Named<Weights> {
    Named { names: || Weights::ALL.map(Weights::name).to_vec(), parsed: PhantomData }
}

/// Which cameras to render, and at what size.
#[derive(Args, Clone)]
pub struct CameraArgs {
    /// Cameras: `all` or a comma-separated list (zed_cam_left, zed_cam_right, wrist_cam_left,
    /// wrist_cam_right, overhead_cam, worms_eye_cam). The policy needs zed_cam_left.
    #[arg(long, default_value = "all")]
    pub cameras: String,
    /// Image width, pixels.
    #[arg(long, default_value_t = 320)]
    pub width: u32,
    /// Image height, pixels.
    #[arg(long, default_value_t = 240)]
    pub height: u32,
}

impl CameraArgs {
    /// The parsed camera list.
    pub fn camera_list(&self) -> Result<Vec<Camera>> {
        Ok(Camera::parse_list(&self.cameras)?)
    }

    /// (width, height).
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }
}

/// A subcommand's arguments from the flags given, every other one at its `#[arg]` default.
#[cfg(test)]
pub fn args_from<T: clap::Args + clap::FromArgMatches>(
    flags: impl IntoIterator<Item = impl Into<std::ffi::OsString> + Clone>,
) -> Result<T> {
    let command = T::augment_args(clap::Command::new("fovea").no_binary_name(true));
    Ok(T::from_arg_matches(&command.try_get_matches_from(flags)?)?)
}

/// Progress of a long command: a bar on a terminal; without one (a log file, a batch job) a
/// line on stderr every `every` items and at the end, with the rate and the time left.
pub struct Progress {
    bar: indicatif::ProgressBar,
    tty: bool,
    label: String,
    unit: &'static str,
    total: u64,
    every: u64,
    started: std::time::Instant,
}

impl Progress {
    /// Progress over `total` items (`unit`: "episodes", "rollouts"), a line every 2 % of
    /// them (at least every item, at most every 50) when there is no terminal.
    pub fn new(label: &str, total: u64, unit: &'static str) -> Result<Self> {
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let bar = if tty { indicatif::ProgressBar::new(total) } else { indicatif::ProgressBar::hidden() };
        bar.set_style(
            indicatif::ProgressStyle::with_template(&format!(
                "{{prefix:>8}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{per_sec}}  eta {{eta}}  {{msg}}"
            ))?
            .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        Ok(Progress {
            bar,
            tty,
            label: label.to_string(),
            unit,
            total,
            every: (total / 50).clamp(1, 50),
            started: std::time::Instant::now(),
        })
    }

    /// `done` items finished (`ran` of them by this invocation, for the rate); `message`
    /// says what the last one did.
    pub fn update(&self, done: u64, ran: u64, message: &str) {
        self.bar.set_position(done);
        self.bar.set_message(message.to_string());
        let total = self.total;
        if !self.tty && (done.is_multiple_of(self.every) || done == total) {
            let secs = self.started.elapsed().as_secs_f64();
            let per_min = 60.0 * ran as f64 / secs.max(1e-9);
            let left = total.saturating_sub(done) as f64 / (per_min / 60.0).max(1e-9);
            eprintln!(
                "{} {done}/{total} {}  {per_min:.1}/min  eta {}  {message}",
                self.label,
                self.unit,
                indicatif::HumanDuration(std::time::Duration::from_secs_f64(left))
            );
        }
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// A training's progress: a bar on a terminal; without one (or with `quiet`) the start, a line
/// every 1 % of the steps (10 to 500) and at each validation, with rate and ETA, and each
/// checkpoint.
pub struct TrainProgress {
    bar: indicatif::ProgressBar,
    lines: bool,
    quiet: bool,
    label: String,
    preset: String,
    device: tch::Device,
    out: std::path::PathBuf,
}

impl TrainProgress {
    /// Progress of the `preset` run of `label` on `device` into `out`.
    pub fn new(
        label: &str,
        preset: &str,
        device: tch::Device,
        out: &std::path::Path,
        quiet: bool,
    ) -> Result<Self> {
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let bar =
            if quiet || !tty { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix:>8} [{bar:30}] {pos}/{len} steps  {msg}  eta {eta}",
            )?
            .progress_chars("=> "),
        );
        bar.set_prefix(label.to_string());
        Ok(TrainProgress {
            bar,
            lines: !tty,
            quiet,
            label: label.into(),
            preset: preset.into(),
            device,
            out: out.into(),
        })
    }

    /// Shows one training event.
    pub fn event(&self, e: &fovea_policy::train::Event<'_>) {
        use fovea_policy::train::Event;
        match e {
            Event::Start { step, total, parameters } => {
                self.bar.set_length(*total);
                self.bar.set_position(*step);
                self.bar.reset_eta();
                let line = format!(
                    "{} {} ({}, {:.1} M parameters) on {:?} at step {step} of {total} → {}",
                    if *step == 0 { "training" } else { "resuming" },
                    self.label,
                    self.preset,
                    *parameters as f64 / 1e6,
                    self.device,
                    self.out.display()
                );
                if self.quiet || self.lines {
                    eprintln!("{line}");
                } else {
                    self.bar.println(line);
                }
            }
            Event::Step(m) => {
                let total = self.bar.length().unwrap_or(m.step);
                let every = (total / 100).clamp(10, 500);
                if self.lines && !self.quiet && (m.step.is_multiple_of(every) || m.val_loss.is_some()) {
                    let left = total.saturating_sub(m.step);
                    eprintln!(
                        "step {}/{total}  loss {:.4} (flow {:.4} gaze {:.4}){}  lr {:.1e}  {:.2} steps/s  eta {}",
                        m.step,
                        m.loss,
                        m.flow_loss,
                        m.gaze_loss,
                        m.val_loss.map_or(String::new(), |v| format!("  val {v:.4}")),
                        m.lr,
                        m.steps_per_s,
                        indicatif::HumanDuration(std::time::Duration::from_secs_f64(
                            left as f64 / m.steps_per_s.max(1e-9)
                        ))
                    );
                }
                self.bar.set_position(m.step);
                self.bar.set_message(format!(
                    "loss {:.4} (flow {:.4} gaze {:.4})  lr {:.1e}  {:.2} steps/s",
                    m.loss, m.flow_loss, m.gaze_loss, m.lr, m.steps_per_s
                ));
            }
            Event::Checkpoint(path) => {
                if self.quiet || self.lines {
                    eprintln!("checkpoint {}", path.display());
                }
            }
        }
    }

    /// Runs `f` with the bar hidden (for output of its own).
    pub fn suspend<R>(&self, f: impl FnOnce() -> R) -> R {
        self.bar.suspend(f)
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish();
    }
}

/// An evaluation's progress over its rollouts, with the successes so far.
pub struct RolloutProgress {
    bar: Progress,
    successes: usize,
    ran: u64,
}

impl RolloutProgress {
    /// Progress over `total` rollouts labelled `label` (the step, or `expert`).
    pub fn new(label: &str, total: usize) -> Result<Self> {
        Ok(RolloutProgress { bar: Progress::new(label, total as u64, "rollouts")?, successes: 0, ran: 0 })
    }

    /// One rollout finished; `done` of the evaluation's are.
    pub fn episode(&mut self, r: &fovea_eval::metrics::EpisodeResult, done: usize) {
        self.successes += r.success as usize;
        self.ran += 1;
        let message = format!(
            "{} seed {} → {}; {} successes this run",
            r.variant,
            r.seed,
            if r.success { "success" } else { "fail" },
            self.successes
        );
        self.bar.update(done as u64, self.ran, &message);
    }

    /// Removes the bar.
    pub fn finish(&self) {
        self.bar.finish();
    }
}

/// Prints an evaluation's aggregates as a table.
pub fn print_summary(s: &fovea_eval::evaluate::EvalSummary) {
    println!(
        "{} (step {}, {} weights): {:<16} {:>9} {:>16} {:>15}",
        s.info.policy_variant,
        s.info.step,
        s.info.weights.map_or("-", Weights::name),
        "variant",
        "success",
        "95 % interval",
        "mean max reward"
    );
    for a in &s.aggregates {
        println!(
            "    {:<16} {:>3}/{:<3} {:>5.1} %  [{:>5.1}, {:>5.1}] %  {:>10.2}",
            a.variant,
            a.successes,
            a.episodes,
            100.0 * a.success_rate,
            100.0 * a.ci_low,
            100.0 * a.ci_high,
            a.mean_max_reward
        );
        if a.physics_resets > 0 {
            println!(
                "    {:<16} {} rollout(s) ended by a physics reset (MuJoCo found the state diverging)",
                "", a.physics_resets
            );
        }
    }
}

/// Runs every job of an evaluation plan with a progress bar each, printing its warnings first
/// and each job's table after it.
pub fn run_plan(plan: &fovea_eval::request::EvalPlan) -> Result<Vec<fovea_eval::evaluate::EvalSummary>> {
    for warning in &plan.warnings {
        eprintln!("warning: {warning}");
    }
    let mut summaries = Vec::new();
    for job in &plan.jobs {
        let mut progress = RolloutProgress::new(&job.label, plan.options.total_rollouts())?;
        let s = plan.run_job(job, |r, done, _total| progress.episode(r, done));
        progress.finish();
        let s = s?;
        print_summary(&s);
        println!("episodes, summary and media: {}", job.out.display());
        summaries.push(s);
    }
    Ok(summaries)
}

/// What a scripted collection did, in two lines.
pub fn print_collected(s: &fovea_data::collect::CollectSummary, out: &std::path::Path) {
    let p = s.progress;
    println!(
        "expert success {}/{} ({:.1} %); kept {} episode(s), {} in the dataset ({} frames) at {}",
        p.succeeded,
        p.tried,
        100.0 * p.succeeded as f64 / p.tried.max(1) as f64,
        p.kept,
        s.dataset_episodes,
        s.dataset_frames,
        out.display()
    );
    println!("{:.2} episodes/minute", 60.0 * p.tried as f64 / s.elapsed_s);
}

/// What a training run cost, in one line.
pub fn print_trained(summary: &fovea_policy::train::Summary, out: &std::path::Path) {
    println!(
        "trained {} steps in {:.0} s ({:.2} steps/s) on {}; peak memory {:.2} GiB ({}); run: {}",
        summary.steps,
        summary.wall_time_s,
        summary.steps_per_s,
        summary.device,
        summary.peak_memory_bytes as f64 / (1u64 << 30) as f64,
        summary.memory_kind,
        out.display()
    );
}

/// Draws the progress of collection, training and evaluation as the ablation grid and the
/// demo report it: a bar per phase, each evaluation's table when it ends. A bar that cannot be
/// drawn must not stop the work: the first such error is kept for the end ([`RunDrawer::finish`]).
pub struct RunDrawer {
    preset: String,
    device: tch::Device,
    collect: Option<Progress>,
    train: Option<TrainProgress>,
    eval: Option<RolloutProgress>,
    /// The folder of the evaluation running.
    eval_out: Option<std::path::PathBuf>,
    failure: Option<anyhow::Error>,
}

impl RunDrawer {
    /// A drawer for runs of `preset` on `device`.
    pub fn new(preset: &str, device: tch::Device) -> Self {
        RunDrawer {
            preset: preset.into(),
            device,
            collect: None,
            train: None,
            eval: None,
            eval_out: None,
            failure: None,
        }
    }

    /// Draws one event.
    pub fn draw(&mut self, e: fovea_eval::ablation::AblationEvent<'_>) {
        if let Err(err) = self.step(e) {
            self.failure.get_or_insert(err);
        }
    }

    fn step(&mut self, e: fovea_eval::ablation::AblationEvent<'_>) -> Result<()> {
        use fovea_eval::ablation::AblationEvent;
        match e {
            AblationEvent::Collecting { episodes, dataset } => {
                println!("collecting {episodes} scripted demonstrations into {}", dataset.display());
                self.collect = Some(Progress::new("collect", episodes, "episodes")?);
            }
            AblationEvent::Collected(p) => {
                if let (Some(bar), true) = (&self.collect, p.was_kept) {
                    bar.update(
                        p.kept,
                        p.kept,
                        &format!("seed {}, expert success {}/{}", p.seed, p.succeeded, p.tried),
                    );
                }
            }
            AblationEvent::Training { policy_variant, run } => {
                if let Some(bar) = self.collect.take() {
                    bar.finish();
                }
                println!("== {policy_variant}: training → {}", run.display());
                self.train = Some(TrainProgress::new(
                    &policy_variant.to_string(),
                    &self.preset,
                    self.device,
                    run,
                    false,
                )?);
            }
            AblationEvent::Train(event) => {
                if let Some(bar) = &self.train {
                    bar.event(&event);
                }
            }
            AblationEvent::Evaluating { job, rollouts } => {
                if let Some(bar) = self.train.take() {
                    bar.finish();
                }
                println!(
                    "== evaluating {} → {}",
                    job.checkpoint.as_deref().unwrap_or(job.out.as_path()).display(),
                    job.out.display()
                );
                self.eval = Some(RolloutProgress::new(&job.label, rollouts)?);
                self.eval_out = Some(job.out.clone());
            }
            AblationEvent::Rollout(r, done, _total) => {
                if let Some(bar) = &mut self.eval {
                    bar.episode(r, done);
                }
            }
            AblationEvent::Evaluated(summary) => {
                if let Some(bar) = self.eval.take() {
                    bar.finish();
                }
                print_summary(summary);
                if let Some(out) = self.eval_out.take() {
                    println!("episodes, summary and media: {}", out.display());
                }
            }
        }
        Ok(())
    }

    /// Ends every bar; says the first drawing error, if any.
    pub fn finish(&mut self) {
        if let Some(bar) = self.collect.take() {
            bar.finish();
        }
        if let Some(bar) = self.train.take() {
            bar.finish();
        }
        if let Some(bar) = self.eval.take() {
            bar.finish();
        }
        if let Some(err) = self.failure.take() {
            eprintln!("warning: progress display: {err:#}");
        }
    }
}

/// Sets torch's thread count: `threads`, or the default (one per core) when not given. Set in
/// either case, because libtorch's `set_num_threads` also fixes process-wide state — the count
/// that threads started later begin with, MKL's dynamic threading off — which an evaluation's
/// prediction threads set (fovea-eval `predict.rs`): set at start-up, it is the same before
/// and after them, so a training with evaluations and its resumption see the same settings.
pub fn set_torch_threads(threads: Option<i32>) {
    tch::set_num_threads(threads.unwrap_or_else(tch::get_num_threads).max(1));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_from_flags_take_the_defaults_of_their_attributes() {
        let t: super::super::train::TrainArgs =
            args_from(["--dataset", "d", "--policy-variant", "1obs", "--preset", "cpu", "--out", "r"])
                .unwrap();
        assert_eq!(
            (t.policy_variant.to_string().as_str(), t.preset.as_str(), t.strip_length),
            ("1obs", "cpu", 1)
        );
        assert_eq!((t.seed, t.validate_every, t.device.as_str()), (0, 1000, "auto"));
        let e: super::super::eval::EvalArgs = args_from(["--checkpoint", "c", "--episodes", "3"]).unwrap();
        assert_eq!((e.episodes, e.execute, e.media), (3, 8, 2));
        assert_eq!(
            e.task_variants,
            [TaskVariant::InDistribution, TaskVariant::Distractors, TaskVariant::Adverse]
        );
        assert!(args_from::<super::super::eval::EvalArgs>(["--episodes", "x"]).is_err());
    }
}
