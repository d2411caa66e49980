//! Progress of fovea's long work on a terminal: a bar with rate and ETA while stderr is a
//! terminal; without one (a log file, a batch job) lines on stderr at a fixed share of the
//! work, with the rate and the time left. One drawer per kind of work: [`Progress`] (episodes,
//! rollouts), [`TrainProgress`] (a training's [`Event`]s), [`RolloutProgress`] (an
//! evaluation's rollouts with its successes) and [`RunDrawer`] (an ablation's or the demo's
//! [`AblationEvent`]s). Drawing never fails: a bar's style is a constant of this module.

use crate::ablation::AblationEvent;
use crate::evaluate::EvalError;
use crate::evaluate::EvalSummary;
use crate::metrics::EpisodeResult;
use crate::request::EvalPlan;
use fovea_policy::train::Event;
use indicatif::{HumanDuration, ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A bar's style from its template: the templates are constants of this module (a test parses
/// each), so the plain bar is only a guard against a future typo, not a path that runs.
fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// The template of [`Progress`] for items called `unit`.
fn items_template(unit: &str) -> String {
    format!("{{prefix:>8}} [{{bar:30}}] {{pos}}/{{len}} {unit}  {{per_sec}}  eta {{eta}}  {{msg}}")
}

/// The template of [`TrainProgress`].
const TRAIN_TEMPLATE: &str = "{prefix:>8} [{bar:30}] {pos}/{len} steps  {msg}  eta {eta}";

/// Whether stderr is a terminal (bars) or not (lines).
fn stderr_is_terminal() -> bool {
    std::io::stderr().is_terminal()
}

/// Progress over a count of items.
pub struct Progress {
    bar: ProgressBar,
    tty: bool,
    label: String,
    unit: &'static str,
    total: u64,
    every: u64,
    started: Instant,
}

impl Progress {
    /// Progress over `total` items (`unit`: "episodes", "rollouts"), a line every 2 % of
    /// them (at least every item, at most every 50) when there is no terminal.
    pub fn new(label: &str, total: u64, unit: &'static str) -> Self {
        let tty = stderr_is_terminal();
        let bar = if tty { ProgressBar::new(total) } else { ProgressBar::hidden() };
        bar.set_style(style(&items_template(unit)));
        bar.set_prefix(label.to_string());
        Progress {
            bar,
            tty,
            label: label.to_string(),
            unit,
            total,
            every: (total / 50).clamp(1, 50),
            started: Instant::now(),
        }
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
                HumanDuration(Duration::from_secs_f64(left))
            );
        }
    }

    /// One scripted demonstration run: the bar moves when it was kept.
    pub fn collected(&self, p: &fovea_data::collect::CollectProgress) {
        if p.was_kept {
            self.update(
                p.kept,
                p.kept,
                &format!("seed {}, expert success {}/{}", p.seed, p.succeeded, p.tried),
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
    bar: ProgressBar,
    lines: bool,
    quiet: bool,
    label: String,
    preset: String,
    device: tch::Device,
    out: PathBuf,
}

impl TrainProgress {
    /// Progress of the `preset` run of `label` on `device` into `out`.
    pub fn new(label: &str, preset: &str, device: tch::Device, out: &Path, quiet: bool) -> Self {
        let tty = stderr_is_terminal();
        let bar = if quiet || !tty { ProgressBar::hidden() } else { ProgressBar::new(0) };
        bar.set_style(style(TRAIN_TEMPLATE));
        bar.set_prefix(label.to_string());
        TrainProgress {
            bar,
            lines: !tty,
            quiet,
            label: label.into(),
            preset: preset.into(),
            device,
            out: out.into(),
        }
    }

    /// Shows one training event.
    pub fn event(&self, e: &Event<'_>) {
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
                        HumanDuration(Duration::from_secs_f64(left as f64 / m.steps_per_s.max(1e-9)))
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

    /// Ends the bar.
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
    pub fn new(label: &str, total: usize) -> Self {
        RolloutProgress { bar: Progress::new(label, total as u64, "rollouts"), successes: 0, ran: 0 }
    }

    /// One rollout finished; `done` of the evaluation's are.
    pub fn episode(&mut self, r: &EpisodeResult, done: usize) {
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

/// Runs every job of an evaluation plan with a progress bar each, printing its warnings first
/// (stderr) and each job's table and folder after it (stdout).
pub fn run_plan(plan: &EvalPlan) -> Result<Vec<EvalSummary>, EvalError> {
    for warning in &plan.warnings {
        eprintln!("warning: {warning}");
    }
    let mut summaries = Vec::new();
    for job in &plan.jobs {
        let mut progress = RolloutProgress::new(&job.label, plan.options.total_rollouts());
        let s = plan.run_job(job, |r, done, _total| progress.episode(r, done));
        progress.finish();
        let s = s?;
        println!("{s}");
        println!("episodes, summary and media: {}", job.out.display());
        summaries.push(s);
    }
    Ok(summaries)
}

/// Draws the progress of collection, training and evaluation as the ablation grid and the
/// demo report it: a bar per phase, each evaluation's table (stdout) when it ends.
pub struct RunDrawer {
    preset: String,
    device: tch::Device,
    collect: Option<Progress>,
    train: Option<TrainProgress>,
    eval: Option<RolloutProgress>,
    /// The folder of the evaluation running.
    eval_out: Option<PathBuf>,
}

impl RunDrawer {
    /// A drawer for runs of `preset` on `device`.
    pub fn new(preset: &str, device: tch::Device) -> Self {
        RunDrawer { preset: preset.into(), device, collect: None, train: None, eval: None, eval_out: None }
    }

    /// Draws one event.
    pub fn draw(&mut self, e: AblationEvent<'_>) {
        match e {
            AblationEvent::Collecting { episodes, dataset } => {
                println!("collecting {episodes} scripted demonstrations into {}", dataset.display());
                self.collect = Some(Progress::new("collect", episodes, "episodes"));
            }
            AblationEvent::Collected(p) => {
                if let Some(bar) = &self.collect {
                    bar.collected(p);
                }
            }
            AblationEvent::Training { policy_variant, run } => {
                if let Some(bar) = self.collect.take() {
                    bar.finish();
                }
                println!("== {policy_variant}: training → {}", run.display());
                let label = policy_variant.to_string();
                self.train = Some(TrainProgress::new(&label, &self.preset, self.device, run, false));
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
                self.eval = Some(RolloutProgress::new(&job.label, rollouts));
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
                println!("{summary}");
                if let Some(out) = self.eval_out.take() {
                    println!("episodes, summary and media: {}", out.display());
                }
            }
        }
    }

    /// Ends every bar.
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
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_template_parses() {
        for unit in ["episodes", "rollouts"] {
            assert!(ProgressStyle::with_template(&items_template(unit)).is_ok(), "{unit}");
        }
        assert!(ProgressStyle::with_template(TRAIN_TEMPLATE).is_ok());
    }
}
