//! `fovea report`: the paper's tables and figures from run folders (SPEC §6–§7).
//!
//! From each run it reads `run.json`, `summary.json`, `metrics.jsonl` and every
//! `eval/STEP/summary.json`, and writes into the report folder:
//!
//! - `figure8.png` — success against training step per task variant and policy variant (the
//!   paper's grid of crop or whole frame by history; the downscaled runs are Figure 9's), with
//!   Wilson 95 % intervals (the paper's Figure 8): one line per run through the evaluations
//!   that share one protocol (seeds, rollouts, execution), beside each run's largest
//!   evaluation of its last step;
//! - `figure9.png` — the same for the paper's method (crop+8obs: the crop runs of the longest
//!   history) against the downscaled variants (Figure 9);
//! - `training_loss.png` — training loss curves;
//! - `heatmaps-RUN.png`, `crops-RUN.png` — predicted heatmaps and the history of foveal crops
//!   from the latest evaluation of each crop run (Figures 4 and 5);
//! - `report.md` — Table 1 (training time and peak memory per variant), the final success
//!   table, and the figures.

use crate::evaluate::EvalSummary;
use fovea_policy::train::{RunInfo, StepMetrics, Summary, Weights};
use fovea_policy::{ImageInput, PolicyVariant};
use fovea_sim::TaskVariant;
use plotters::prelude::*;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Errors of report generation.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A run folder is unusable.
    #[error("{0}")]
    Run(String),
    /// Drawing or writing failed.
    #[error("{path}: {source}")]
    File {
        /// The file.
        path: PathBuf,
        /// What went wrong, kept as its cause (shown in the message too).
        #[source]
        source: fovea_data::format::BoxedError,
    },
    /// The dataset of Figure 6 is unusable.
    #[error(transparent)]
    Dataset(#[from] fovea_data::format::DatasetError),
}

pub(crate) fn file_err(path: &Path, e: impl Into<fovea_data::format::BoxedError>) -> ReportError {
    ReportError::File { path: path.to_path_buf(), source: e.into() }
}

/// Everything the report uses from one run folder.
#[derive(Clone, Debug)]
pub struct RunReport {
    /// The run folder.
    pub dir: PathBuf,
    /// `run.json`.
    pub info: RunInfo,
    /// `summary.json`, if training has written one.
    pub summary: Option<Summary>,
    /// `metrics.jsonl`.
    pub metrics: Vec<StepMetrics>,
    /// `(step, evaluation, its folder)` for every evaluated checkpoint, by step.
    pub evals: Vec<(u64, EvalSummary, PathBuf)>,
}

impl RunReport {
    /// A short label: the run folder's name and its policy variant.
    pub fn label(&self) -> String {
        let name = self.dir.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        let variant = self.info.policy.variant.to_string();
        if name == variant {
            name
        } else {
            format!("{variant} ({name})")
        }
    }
}

fn read<T: serde::de::DeserializeOwned>(path: &Path) -> Option<T> {
    serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()
}

/// Reads a run folder.
pub fn load_run(dir: &Path) -> Result<RunReport, ReportError> {
    let info: RunInfo = read(&dir.join("run.json")).ok_or_else(|| {
        ReportError::Run(format!(
            "{} is not a run folder (no readable run.json): train into it with fovea train",
            dir.display()
        ))
    })?;
    let metrics = std::fs::read_to_string(dir.join("metrics.jsonl"))
        .map(|t| t.lines().filter_map(|l| serde_json::from_str(l).ok()).collect())
        .unwrap_or_default();
    let mut evals: Vec<(u64, EvalSummary, PathBuf)> = std::fs::read_dir(dir.join("eval"))
        .map(|r| {
            r.flatten()
                // A replaced evaluation (eval/superseded-NAME) is kept for the record, not reported.
                .filter(|e| !e.file_name().to_string_lossy().starts_with(SUPERSEDED))
                .filter_map(|e| {
                    let s: EvalSummary = read(&e.path().join("summary.json"))?;
                    Some((s.info.step, s, e.path()))
                })
                .collect()
        })
        .unwrap_or_default();
    sort_evaluations(&mut evals, |s| s.aggregates.iter().map(|a| a.episodes).sum());
    Ok(RunReport { dir: dir.to_path_buf(), info, summary: read(&dir.join("summary.json")), metrics, evals })
}

/// The prefix of an evaluation folder that another evaluation replaced (docs/eval.md).
pub const SUPERSEDED: &str = "superseded-";

/// Orders a run's evaluations by step, then rollouts, then folder: the table of success reads
/// the last, so it shows the largest evaluation of the last step (a run's 800 published
/// rollouts, not a 50-rollout check at the same step), whatever order the file system lists
/// the folders in.
fn sort_evaluations<S>(evals: &mut [(u64, S, PathBuf)], rollouts: impl Fn(&S) -> u64) {
    evals.sort_by(|a, b| (a.0, rollouts(&a.1), &a.2).cmp(&(b.0, rollouts(&b.1), &b.2)));
}

const PALETTE: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

static FONT: &[u8] = include_bytes!("../../../assets/fonts/DejaVuSans.ttf");

fn register_font() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // Registering a valid bundled font cannot fail; plotters then needs no system fonts.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// What makes two evaluations points of one learning curve: everything `eval.json` says but
/// which checkpoint was evaluated and who produced it — the same seeds, rollouts per task
/// variant, execution, weights and batching.
fn protocol_key(s: &EvalSummary) -> String {
    let info = crate::evaluate::EvalInfo {
        agent: String::new(),
        step: 0,
        policy_variant: String::new(),
        preset: String::new(),
        shard: None,
        shard_of: None,
        produced_by: vec![],
        ..s.info.clone()
    };
    let mut episodes: Vec<(&str, u64)> =
        s.aggregates.iter().map(|a| (a.variant.name(), a.episodes)).collect();
    episodes.sort(); // the order of --task-variants is not part of the protocol
    format!("{}{episodes:?}", serde_json::to_string(&info).unwrap_or_default())
}

/// A run's points in a success chart: its evaluations under the chart's protocol, one per
/// step, and its largest evaluation of its last step where that is another protocol (the
/// published seeds, say).
#[derive(Clone, Default)]
struct Curve<'a> {
    points: Vec<(u64, &'a EvalSummary)>,
    last: Option<(u64, &'a EvalSummary)>,
}

/// A run's line: label, colour, curve.
#[derive(Clone)]
struct Line<'a> {
    label: String,
    color: RGBColor,
    curve: Curve<'a>,
    variant: PolicyVariant,
}

/// "k/n = % [Wilson 95 %]", rounded to whole percent: a table cell.
fn success_cell(a: &crate::metrics::Aggregate) -> String {
    format!(
        "{}/{} = {:.0} [{:.0}, {:.0}]",
        a.successes,
        a.episodes,
        100.0 * a.success_rate,
        100.0 * a.ci_low,
        100.0 * a.ci_high
    )
}

/// The numbers behind the figures: per task variant a table of success by step (rows) and run
/// (columns: the lines with a curve point), [`success_cell`]s; empty without points.
fn curve_tables(lines: &[Line], task_variants: &[TaskVariant]) -> String {
    let lines: Vec<&Line> = lines.iter().filter(|l| !l.curve.points.is_empty()).collect();
    let steps: std::collections::BTreeSet<u64> =
        lines.iter().flat_map(|l| l.curve.points.iter().map(|p| p.0)).collect();
    let mut md = String::new();
    for v in task_variants {
        let cell = |l: &Line, step: u64| {
            l.curve
                .points
                .iter()
                .find(|p| p.0 == step)
                .and_then(|(_, s)| s.aggregates.iter().find(|a| &a.variant == v))
                .map_or("–".to_string(), success_cell)
        };
        let rows: Vec<String> = steps
            .iter()
            .map(|&step| (step, lines.iter().map(|l| cell(l, step)).collect::<Vec<_>>()))
            .filter(|(_, cells)| cells.iter().any(|c| c != "–"))
            .map(|(step, cells)| format!("| {step} | {} |", cells.join(" | ")))
            .collect();
        if rows.is_empty() {
            continue;
        }
        let _ = writeln!(md, "**{v}**\n");
        let labels: Vec<&str> = lines.iter().map(|l| l.label.as_str()).collect();
        let _ = writeln!(md, "| step | {} |", labels.join(" | "));
        let _ = writeln!(md, "|---|{}", "---|".repeat(lines.len()));
        let _ = writeln!(md, "{}\n", rows.join("\n"));
    }
    md
}

/// The lines of Figure 8, by index: the paper's grid of crop or whole frame by history (every
/// run but the downscaled ones, which Figure 9 shows), or every run where all are downscaled.
fn figure8_lines(variants: &[PolicyVariant]) -> Vec<usize> {
    let grid: Vec<usize> =
        (0..variants.len()).filter(|&i| variants[i].image != ImageInput::Downscaled).collect();
    if grid.is_empty() {
        (0..variants.len()).collect()
    } else {
        grid
    }
}

/// The lines of Figure 9, by index: the paper's method (the crop runs of the longest history
/// among them: crop+8obs) against every downscaled run; none without both.
fn figure9_lines(variants: &[PolicyVariant]) -> Vec<usize> {
    let crop_history = variants.iter().filter(|v| v.image == ImageInput::Fovea).map(|v| v.history).max();
    let downscaled = variants.iter().any(|v| v.image == ImageInput::Downscaled);
    let (Some(history), true) = (crop_history, downscaled) else { return vec![] };
    (0..variants.len())
        .filter(|&i| {
            let v = variants[i];
            v.image == ImageInput::Downscaled || (v.image == ImageInput::Fovea && v.history == history)
        })
        .collect()
}

/// The learning curves of runs (each run's evaluations, sorted as [`load_run`] sorts them):
/// the protocol that the most runs share, then the most (run, step) evaluations, then the most
/// rollouts, so that every line runs through evaluations on the same seeds with the same
/// execution; returns a curve per run and the protocol's description.
fn learning_curves<'a>(runs: &[&'a [(u64, EvalSummary, PathBuf)]]) -> (Vec<Curve<'a>>, String) {
    let mut points: std::collections::BTreeMap<String, (std::collections::BTreeSet<(usize, u64)>, u64)> =
        Default::default();
    for (k, evals) in runs.iter().enumerate() {
        for (step, s, _) in evals.iter() {
            let entry = points.entry(protocol_key(s)).or_default();
            entry.0.insert((k, *step));
            entry.1 += s.aggregates.iter().map(|a| a.episodes).sum::<u64>();
        }
    }
    let reach = |p: &std::collections::BTreeSet<(usize, u64)>| {
        (p.iter().map(|(run, _)| run).collect::<std::collections::BTreeSet<_>>().len(), p.len())
    };
    let chosen =
        points.iter().max_by_key(|(_, (p, rollouts))| (reach(p), *rollouts)).map(|(key, _)| key.clone());
    let mut described = String::new();
    let curves = runs
        .iter()
        .map(|evals| {
            let mut curve = Curve::default();
            // By step, then rollouts: the last of a step is its largest.
            for (step, s, _) in evals.iter().filter(|(_, s, _)| Some(protocol_key(s)) == chosen) {
                if described.is_empty() {
                    described = describe_protocol(s);
                }
                match curve.points.last_mut() {
                    Some(last) if last.0 == *step => *last = (*step, s),
                    _ => curve.points.push((*step, s)),
                }
            }
            curve.last = evals
                .last()
                .filter(|(_, s, _)| Some(protocol_key(s)) != chosen)
                .map(|(step, s, _)| (*step, s));
            curve
        })
        .collect();
    (curves, described)
}

/// In words: which seeds and how many rollouts per task variant an evaluation ran, and with
/// which weights.
fn describe_protocol(s: &EvalSummary) -> String {
    let episodes = s.aggregates.first().map_or(0, |a| a.episodes);
    let seeds = match &s.info.seeds {
        Some(range) => format!("seeds {range}, {episodes} rollouts per task variant"),
        None => format!("the first {episodes} published seeds of each task variant"),
    };
    let weights = match s.info.weights {
        Some(Weights::Ema) => "EMA",
        Some(w) => w.name(),
        None => "-",
    };
    format!("{seeds}, {weights} weights")
}

fn success_chart(
    path: &Path,
    title: &str,
    variants: &[TaskVariant],
    lines: &[Line],
) -> Result<(), ReportError> {
    register_font();
    let panels = variants.len().max(1);
    let root = BitMapBackend::new(path, (420 * panels as u32, 380)).into_drawing_area();
    let draw = |e: &dyn std::fmt::Display| file_err(path, e.to_string());
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(|e| draw(&e))?;
    let steps = lines.iter().flat_map(|l| l.curve.points.iter().chain(&l.curve.last).map(|p| p.0));
    let max_step = steps.max().unwrap_or(1).max(1) as f64;
    // (step, rate, low, high) in % of one task variant's aggregate of an evaluation.
    let point = |variant: &TaskVariant, (step, s): &(u64, &EvalSummary)| {
        let a = s.aggregates.iter().find(|a| &a.variant == variant)?;
        Some((*step as f64, 100.0 * a.success_rate, 100.0 * a.ci_low, 100.0 * a.ci_high))
    };
    for (area, variant) in root.split_evenly((1, panels)).iter().zip(variants) {
        let mut chart = ChartBuilder::on(area)
            .caption(variant.name(), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..max_step * 1.08, 0f64..100f64)
            .map_err(|e| draw(&e))?;
        chart
            .configure_mesh()
            .x_desc("training step")
            .y_desc("success % (Wilson 95 %)")
            .x_labels(5)
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.0}"))
            .draw()
            .map_err(|e| draw(&e))?;
        for line in lines {
            let c = line.color;
            let pts: Vec<(f64, f64, f64, f64)> =
                line.curve.points.iter().filter_map(|p| point(variant, p)).collect();
            if pts.len() > 1 {
                // The Wilson band: up along the upper ends, back along the lower.
                let band: Vec<(f64, f64)> =
                    pts.iter().map(|p| (p.0, p.3)).chain(pts.iter().rev().map(|p| (p.0, p.2))).collect();
                chart
                    .draw_series(std::iter::once(Polygon::new(band, c.mix(0.15).filled())))
                    .map_err(|e| draw(&e))?;
            }
            chart
                .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), c.stroke_width(2)))
                .map_err(|e| draw(&e))?
                .label(line.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
            chart
                .draw_series(pts.iter().map(|p| ErrorBar::new_vertical(p.0, p.2, p.1, p.3, c.filled(), 6)))
                .map_err(|e| draw(&e))?;
            // The last step's own evaluation (other seeds): a hollow square, a little right.
            if let Some(p) = line.curve.last.as_ref().and_then(|p| point(variant, p)) {
                let x = p.0 + max_step * 0.02;
                chart
                    .draw_series(std::iter::once(ErrorBar::new_vertical(
                        x,
                        p.2,
                        p.1,
                        p.3,
                        c.stroke_width(1),
                        8,
                    )))
                    .map_err(|e| draw(&e))?;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(x - max_step * 0.008, p.1 - 1.5), (x + max_step * 0.008, p.1 + 1.5)],
                        c.stroke_width(2),
                    )))
                    .map_err(|e| draw(&e))?;
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 12))
            .draw()
            .map_err(|e| draw(&e))?;
    }
    root.present().map_err(|e| draw(&e))
}

fn loss_chart(path: &Path, runs: &[&RunReport]) -> Result<(), ReportError> {
    register_font();
    let root = BitMapBackend::new(path, (700, 400)).into_drawing_area();
    let draw = |e: &dyn std::fmt::Display| file_err(path, e.to_string());
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let max_step =
        runs.iter().flat_map(|r| r.metrics.iter().map(|m| m.step)).max().unwrap_or(1).max(1) as f64;
    let max_loss = runs.iter().flat_map(|r| r.metrics.iter().map(|m| m.loss)).fold(0.1, f64::max).min(10.0);
    let mut chart = ChartBuilder::on(&root)
        .caption("training loss (flow + gaze)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(36)
        .y_label_area_size(50)
        .build_cartesian_2d(0f64..max_step, 0f64..max_loss * 1.05)
        .map_err(|e| draw(&e))?;
    chart
        .configure_mesh()
        .x_desc("training step")
        .y_desc("loss")
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(|e| draw(&e))?;
    for (k, r) in runs.iter().enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        // A running mean over ~2 % of the run smooths the per-step noise.
        let window = (r.metrics.len() / 50).max(1);
        let pts: Vec<(f64, f64)> = r
            .metrics
            .windows(window)
            .map(|w| (w[w.len() - 1].step as f64, w.iter().map(|m| m.loss).sum::<f64>() / w.len() as f64))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(|e| draw(&e))?
            .label(r.label())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 12))
        .draw()
        .map_err(|e| draw(&e))?;
    root.present().map_err(|e| draw(&e))
}

/// One line of `fovea policy bench`'s output (JSON), for Table 1's time per step.
#[derive(Clone, Debug, serde::Deserialize)]
pub struct BenchLine {
    /// Preset of the model.
    pub preset: String,
    /// Policy variant.
    pub variant: String,
    /// Windows per strip that share frames (1: every window its own frames).
    pub share_frames: usize,
    /// Median milliseconds per optimisation step.
    pub ms_per_step: f64,
    /// Batch size.
    pub batch: i64,
    /// Torch threads.
    pub threads: i64,
    /// Peak resident set of the bench process (MiB; lines before it was written lack it).
    #[serde(default)]
    pub peak_rss_mib: Option<f64>,
    /// The CUDA memory of the process on a GPU (bytes).
    #[serde(default)]
    pub cuda_process_bytes: Option<u64>,
}

impl BenchLine {
    /// The bench's peak memory in MiB: the CUDA process memory on a GPU, the resident set on the
    /// CPU (libtorch and MuJoCo included, no frame cache).
    fn peak_memory_mib(&self) -> Option<f64> {
        match self.cuda_process_bytes {
            Some(bytes) => Some(bytes as f64 / (1u64 << 20) as f64),
            None => self.peak_rss_mib,
        }
    }
}

/// The bench lines of a file of `fovea policy bench` output (one JSON object per line; other
/// lines are skipped).
pub fn read_bench(path: &Path) -> Result<Vec<BenchLine>, ReportError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e))?;
    let lines: Vec<BenchLine> = text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    if lines.is_empty() {
        return Err(ReportError::Run(format!(
            "{} holds no line of fovea policy bench output: write one with `fovea policy bench ... >> {}`",
            path.display(),
            path.display()
        )));
    }
    Ok(lines)
}

/// The median time per step of the bench lines of `variant` at `preset`, per window (`strips`
/// false) or with frames shared by strips, and how many lines it is the median of.
fn bench_ms(bench: &[BenchLine], preset: &str, variant: &str, strips: bool) -> Option<(f64, usize)> {
    bench_median(bench, preset, variant, strips, |b| Some(b.ms_per_step))
}

/// The median of `field` over the bench lines of `variant` at `preset` (per window or with
/// strips) that have it, and how many lines it is the median of.
fn bench_median(
    bench: &[BenchLine],
    preset: &str,
    variant: &str,
    strips: bool,
    field: impl Fn(&BenchLine) -> Option<f64>,
) -> Option<(f64, usize)> {
    let mut values: Vec<f64> = bench
        .iter()
        .filter(|b| b.preset == preset && b.variant == variant && (b.share_frames > 1) == strips)
        .filter_map(field)
        .collect();
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    let median = if n % 2 == 1 { values[n / 2] } else { (values[n / 2 - 1] + values[n / 2]) / 2.0 };
    Some((median, n))
}

/// The paper's Table 1: peak GPU memory and training time of 8obs and crop+8obs.
const PAPER_8OBS_MIB: f64 = 30_720.0;
const PAPER_CROP_8OBS_MIB: f64 = 5_762.0;
const PAPER_8OBS_S: f64 = (12 * 3600 + 15 * 60) as f64;
const PAPER_CROP_8OBS_S: f64 = (8 * 3600 + 5 * 60) as f64;

/// The bench's 8obs / crop+8obs ratios of time per step and peak memory, per window and with
/// strips, at `preset`; `None` without bench lines of both.
fn bench_ratio_line(bench: &[BenchLine], preset: &str) -> Option<String> {
    let ratio = |strips, field: fn(&BenchLine) -> Option<f64>| {
        let full = bench_median(bench, preset, "8obs", strips, field)?.0;
        let crop = bench_median(bench, preset, "crop+8obs", strips, field)?.0;
        Some(full / crop.max(1e-12))
    };
    let mode = |strips| {
        let time = ratio(strips, |b| Some(b.ms_per_step))?;
        Some(match ratio(strips, BenchLine::peak_memory_mib) {
            Some(memory) => format!("{time:.2}× the time per step and {memory:.2}× the peak memory"),
            None => format!("{time:.2}× the time per step"),
        })
    };
    let parts: Vec<String> = [(false, "per window"), (true, "with strips")]
        .into_iter()
        .filter_map(|(strips, name)| mode(strips).map(|m| format!("{name} {m}")))
        .collect();
    (!parts.is_empty()).then(|| {
        format!(
            "By the bench (the optimisation step alone, no frame cache), 8obs against crop+8obs: {}.",
            parts.join("; ")
        )
    })
}

/// A run's training time without pauses; its wall time where the summary predates the count.
fn training_time_s(s: &Summary) -> f64 {
    if s.training_time_s > 0.0 {
        s.training_time_s
    } else {
        s.wall_time_s
    }
}

fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}h {:02}m {:02}s", s / 3600, s / 60 % 60, s % 60)
}

/// Draws 8 frames of `dataset`'s first episode with both gaze points (Figure 6) into
/// `out/demonstration_with_gaze.png` (the folder is created); returns the picture's path.
pub fn draw_demonstration(dataset: &Path, out: &Path) -> Result<PathBuf, ReportError> {
    std::fs::create_dir_all(out).map_err(|e| file_err(out, e))?;
    let path = out.join("demonstration_with_gaze.png");
    let strip = crate::media::demonstration_strip(&fovea_data::reader::Dataset::open(dataset)?, 0, 8)?;
    strip.save_png(&path).map_err(|e| file_err(&path, e))?;
    Ok(path)
}

/// Writes the report of `runs` into `out`; `demonstration` is an optional picture of a
/// demonstration with gaze (Figure 6) copied in, `bench` lines of `fovea policy bench` give
/// Table 1 its time per step per window and with strips. Returns the path of `report.md`.
pub fn write_report(
    runs: &[RunReport],
    out: &Path,
    demonstration: Option<&Path>,
    bench: &[BenchLine],
) -> Result<PathBuf, ReportError> {
    if runs.is_empty() {
        return Err(ReportError::Run("no runs given: pass one or more run folders".into()));
    }
    std::fs::create_dir_all(out).map_err(|e| file_err(out, e))?;
    let mut md = String::new();
    let _ = writeln!(md, "# fovea report\n");
    let _ = writeln!(
        md,
        "Runs: {}.\n",
        runs.iter().map(|r| format!("`{}`", r.dir.display())).collect::<Vec<_>>().join(", ")
    );

    // Table 1.
    let _ = writeln!(md, "## Training cost (the paper's Table 1)\n");
    let bench_columns = if bench.is_empty() {
        ""
    } else {
        " ms/step per window | ms/step with strips | bench peak memory per window / with strips |"
    };
    let _ = writeln!(
        md,
        "| method | preset | parameters | steps | training time | s/step | time for 100 k steps | peak memory | device |{bench_columns}"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|{}",
        if bench.is_empty() { "" } else { "---|---|---|" }
    );
    let bench_cells = |r: &RunReport| {
        if bench.is_empty() {
            return String::new();
        }
        let (preset, variant) = (&r.info.policy.preset, r.info.policy.variant.to_string());
        let cell = |strips| {
            bench_ms(bench, preset, &variant, strips).map_or("–".to_string(), |(ms, _)| format!("{ms:.0}"))
        };
        let memory = |strips| {
            bench_median(bench, preset, &variant, strips, BenchLine::peak_memory_mib)
                .map_or("–".to_string(), |(mib, _)| format!("{mib:.0}"))
        };
        format!(" {} | {} | {} / {} MiB |", cell(false), cell(true), memory(false), memory(true))
    };
    let mut older = false;
    for r in runs {
        match &r.summary {
            Some(s) => {
                let time_s = training_time_s(s);
                older |= s.training_time_s <= 0.0;
                let per_step = time_s / s.steps.max(1) as f64;
                let _ = writeln!(
                    md,
                    "| {} | {} | {:.1} M | {} | {}{} | {:.3} | {} | {:.0} MiB ({}) | {} |{}",
                    r.info.policy.variant,
                    r.info.policy.preset,
                    s.parameters as f64 / 1e6,
                    s.steps,
                    hms(time_s),
                    if s.training_time_s > 0.0 { "" } else { " *" },
                    per_step,
                    hms(per_step * 100_000.0),
                    s.peak_memory_bytes as f64 / (1u64 << 20) as f64,
                    s.memory_kind,
                    s.device,
                    bench_cells(r)
                );
            }
            None => {
                let _ = writeln!(
                    md,
                    "| {} | {} | – | – | – | – | – | – | – |{}",
                    r.info.policy.variant,
                    r.info.policy.preset,
                    bench_cells(r)
                );
            }
        }
    }
    let _ = writeln!(
        md,
        "\nTraining time is the run's own count without the time it stood paused (`training_time_s` of \
         summary.json{}). Peak memory is the process's resident set on the CPU (frame cache and \
         libraries included; `baseline_rss_bytes` in each run's summary.json is the part before the \
         model) and the CUDA process memory on a GPU.\n",
        if older { "; * marks a summary written before pauses were counted: its wall time" } else { "" }
    );
    // The bench lines the table used, and the settings they were measured with.
    let used: Vec<&BenchLine> = bench
        .iter()
        .filter(|b| {
            runs.iter()
                .any(|r| r.info.policy.preset == b.preset && r.info.policy.variant.to_string() == b.variant)
        })
        .collect();
    if !used.is_empty() {
        let mut settings: Vec<String> =
            used.iter().map(|b| format!("batch {}, {} threads", b.batch, b.threads)).collect();
        settings.sort();
        settings.dedup();
        let repeats = runs
            .iter()
            .flat_map(|r| {
                let variant = r.info.policy.variant.to_string();
                [false, true].map(|strips| bench_ms(bench, &r.info.policy.preset, &variant, strips))
            })
            .flatten()
            .map(|(_, n)| n)
            .max()
            .unwrap_or(0);
        let _ = writeln!(
            md,
            "The time per step per window and with strips (each distinct frame encoded once) and the bench's \
             peak memory (the resident set of a process that holds no frame cache; the CUDA process memory on \
             a GPU) are `fovea policy bench`'s at the run's preset, the median of up to {repeats} repeats ({}){}.\n",
            settings.join("; "),
            if settings.len() > 1 { ": the lines mix settings, compare within one" } else { "" }
        );
    }
    let by_variant = |name: &str| {
        runs.iter()
            .filter(|r| r.info.policy.variant.to_string() == name)
            .find_map(|r| r.summary.as_ref().map(|s| (r, s)))
    };
    if let (Some((full_run, full)), Some((crop_run, crop))) = (by_variant("8obs"), by_variant("crop+8obs")) {
        // Per step, so that a run still training compares; on one preset and device only.
        let comparable =
            full_run.info.policy.preset == crop_run.info.policy.preset && full.device == crop.device;
        let memory = full.peak_memory_bytes as f64 / crop.peak_memory_bytes.max(1) as f64;
        let per_step = |s: &Summary| training_time_s(s) / s.steps.max(1) as f64;
        let time = per_step(full) / per_step(crop).max(1e-12);
        if comparable {
            let _ = writeln!(
                md,
                "8obs against crop+8obs, by the runs (frame cache included): peak memory {memory:.2}×, training time per step {time:.2}× (the paper's Table 1, 100 k \
                 steps at batch 64 on one GPU: {:.2}× and {:.2}×, {PAPER_8OBS_MIB} against {PAPER_CROP_8OBS_MIB} MiB, \
                 12 h 15 m against 8 h 5 m).\n",
                PAPER_8OBS_MIB / PAPER_CROP_8OBS_MIB,
                PAPER_8OBS_S / PAPER_CROP_8OBS_S
            );
        }
    }
    let preset_of = |name: &str| {
        runs.iter().find(|r| r.info.policy.variant.to_string() == name).map(|r| r.info.policy.preset.as_str())
    };
    if let Some(preset) = preset_of("8obs").filter(|&p| preset_of("crop+8obs") == Some(p)) {
        if let Some(line) = bench_ratio_line(bench, preset) {
            let _ = writeln!(md, "{line}\n");
        }
    }

    // Success, last evaluated checkpoint of each run.
    let mut task_variants: Vec<TaskVariant> = Vec::new();
    for r in runs {
        for (_, s, _) in &r.evals {
            for a in &s.aggregates {
                if !task_variants.contains(&a.variant) {
                    task_variants.push(a.variant);
                }
            }
        }
    }
    let _ = writeln!(
        md,
        "## Success at the last evaluated checkpoint\n\nEach run's largest evaluation of its last evaluated step (its folder under eval/).\n"
    );
    if task_variants.is_empty() {
        let _ = writeln!(md, "No evaluations yet: run `fovea eval --checkpoint RUN` first.\n");
    } else {
        let _ = writeln!(
            md,
            "| method | step | {} |",
            task_variants
                .iter()
                .map(|v| format!("{v}: success % [95 % CI] (mean max reward)"))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        let _ = writeln!(md, "|---|---|{}", "---|".repeat(task_variants.len()));
        for r in runs {
            let Some((step, s, eval_dir)) = r.evals.last() else { continue };
            let folder = eval_dir.file_name().unwrap_or_default().to_string_lossy();
            let cells: Vec<String> = task_variants
                .iter()
                .map(|v| {
                    s.aggregates
                        .iter()
                        .find(|a| &a.variant == v)
                        .map_or("–".into(), |a| format!("{} ({:.2})", success_cell(a), a.mean_max_reward))
                })
                .collect();
            let _ =
                writeln!(md, "| {} | {step} (`{folder}`) | {} |", r.info.policy.variant, cells.join(" | "));
        }
        let _ = writeln!(md);
    }

    // Figures.
    let all: Vec<&RunReport> = runs.iter().collect();
    if !task_variants.is_empty() {
        let evals: Vec<&[(u64, EvalSummary, PathBuf)]> = runs.iter().map(|r| &r.evals[..]).collect();
        let (curves, protocol) = learning_curves(&evals);
        let lines: Vec<Line> = runs
            .iter()
            .zip(curves)
            .enumerate()
            .map(|(k, (r, curve))| Line {
                label: r.label(),
                color: PALETTE[k % PALETTE.len()],
                curve,
                variant: r.info.policy.variant,
            })
            .collect();
        let variants: Vec<PolicyVariant> = lines.iter().map(|l| l.variant).collect();
        let pick = |members: Vec<usize>| members.into_iter().map(|i| lines[i].clone()).collect::<Vec<Line>>();
        let grid = pick(figure8_lines(&variants));
        let crop_or_downscaled = pick(figure9_lines(&variants));
        success_chart(
            &out.join("figure8.png"),
            "success against training step (Figure 8)",
            &task_variants,
            &grid,
        )?;
        let legend = |lines: &[Line]| {
            let mut text = format!(
                "Lines: {protocol}, one point per checkpoint; bands and bars: Wilson 95 % intervals."
            );
            let squares: Vec<String> = lines
                .iter()
                .filter_map(|l| {
                    l.curve
                        .last
                        .map(|(step, s)| format!("{} at step {step}: {}", l.label, describe_protocol(s)))
                })
                .collect();
            if !squares.is_empty() {
                let _ = write!(
                    text,
                    " Hollow squares, a little to the right: each run's largest evaluation of its last step where it is not a curve point ({}).",
                    squares.join("; ")
                );
            }
            text
        };
        let _ = writeln!(
            md,
            "## Success against training step (Figure 8)\n\n![](figure8.png)\n\n{}\n",
            legend(&grid)
        );
        if !crop_or_downscaled.is_empty() {
            success_chart(
                &out.join("figure9.png"),
                "crop against downscaled (Figure 9)",
                &task_variants,
                &crop_or_downscaled,
            )?;
            let _ = writeln!(
                md,
                "## Crop against downscaled (Figure 9)\n\n![](figure9.png)\n\n{}\n",
                legend(&crop_or_downscaled)
            );
        }
        let tables = curve_tables(&lines, &task_variants);
        if !tables.is_empty() {
            let _ = writeln!(
                md,
                "## The learning curves in numbers\n\nThe curve points of every run: successes / rollouts = success % [Wilson 95 % interval].\n\n{tables}"
            );
        }
    }
    if runs.iter().any(|r| !r.metrics.is_empty()) {
        loss_chart(&out.join("training_loss.png"), &all)?;
        let _ = writeln!(md, "## Training loss\n\n![](training_loss.png)\n");
    }
    let mut pictures = String::new();
    for r in runs.iter().filter(|r| r.info.policy.variant.uses_gaze()) {
        let Some((step, _, dir)) = r.evals.last() else { continue };
        let name = r.dir.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
        let mut media: Vec<PathBuf> = std::fs::read_dir(dir.join("media"))
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default();
        media.sort();
        for (kind, figure) in [
            ("frames", "predicted gaze heatmaps (Figure 4)"),
            ("crops", "the history of foveal crops (Figure 5)"),
        ] {
            if let Some(src) = media.iter().find(|p| p.to_string_lossy().ends_with(&format!("-{kind}.png"))) {
                let target = format!("{}-{name}.png", if kind == "frames" { "heatmaps" } else { "crops" });
                std::fs::copy(src, out.join(&target)).map_err(|e| file_err(src, e))?;
                let seed = src.file_name().map(|s| s.to_string_lossy().to_string()).unwrap_or_default();
                let _ = writeln!(
                    pictures,
                    "**{}, step {step}: {figure}** ({seed})\n\n![]({target})\n",
                    r.info.policy.variant
                );
            }
        }
    }
    if !pictures.is_empty() {
        let _ = writeln!(md, "## Where the policy looks\n\n{pictures}");
    }
    if let Some(src) = demonstration {
        let target = out.join("demonstration_with_gaze.png");
        if src != target {
            std::fs::copy(src, &target).map_err(|e| file_err(src, e))?;
        }
        let _ = writeln!(
            md,
            "## A demonstration with gaze (Figure 6)\n\nTop: left eye on the left stereo image; bottom: right eye.\n\n![](demonstration_with_gaze.png)\n"
        );
    }
    let path = out.join("report.md");
    fovea_sim::image::write_atomic(&path, md.as_bytes()).map_err(|e| file_err(&path, e))?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An evaluation at `step` of `episodes` rollouts in distribution, on `seeds` (None: the
    /// published lists).
    fn eval(step: u64, seeds: Option<&str>, episodes: u64, variant: &str) -> (u64, EvalSummary, PathBuf) {
        let s: EvalSummary = serde_json::from_value(serde_json::json!({
            "info": {"agent": format!("runs/x/checkpoints/{step}"), "step": step, "policy_variant": variant,
                     "preset": "cpu", "weights": "ema", "execute": 8, "seeds": seeds},
            "aggregates": [{"variant": "in-distribution", "episodes": episodes, "successes": episodes / 2,
                            "success_rate": 0.5, "ci_low": 0.4, "ci_high": 0.6, "mean_max_reward": 3.0,
                            "mean_sum_reward": 100.0}]
        }))
        .unwrap();
        (step, s, PathBuf::from(format!("eval/{step}")))
    }

    #[test]
    fn a_learning_curve_runs_through_one_protocol_and_shows_the_published_evaluation_beside_it() {
        let curve = Some("600000..600049");
        let mut a = vec![
            eval(5000, curve, 50, "crop+8obs"),
            eval(10000, curve, 50, "crop+8obs"),
            eval(30000, Some("500000..500199"), 200, "crop+8obs"), // tuning seeds
            eval(30000, curve, 50, "crop+8obs"),
            eval(30000, None, 200, "crop+8obs"), // published
        ];
        let mut b = vec![eval(5000, curve, 50, "8obs"), eval(30000, None, 200, "8obs")];
        sort_evaluations(&mut a, |s| s.aggregates[0].episodes);
        sort_evaluations(&mut b, |s| s.aggregates[0].episodes);
        let (curves, described) = learning_curves(&[&a, &b]);
        assert_eq!(described, "seeds 600000..600049, 50 rollouts per task variant, EMA weights");
        let steps = |c: &Curve| c.points.iter().map(|p| p.0).collect::<Vec<_>>();
        assert_eq!(steps(&curves[0]), [5000, 10000, 30000], "the tuning evaluation is not a curve point");
        assert_eq!(steps(&curves[1]), [5000]);
        for c in &curves {
            let (step, s) = c.last.expect("the published evaluation");
            assert_eq!((step, s.info.seeds.as_deref(), s.aggregates[0].episodes), (30000, None, 200));
        }
        // One run evaluated at many steps on its own seeds does not take the figure from the
        // protocol two runs share.
        let mut solo: Vec<_> = [1000, 2000, 3000].map(|step| eval(step, Some("1..2"), 2, "1obs")).into();
        solo.push(eval(30000, curve, 50, "1obs"));
        let (curves, described) = learning_curves(&[&solo, &b]);
        assert!(described.starts_with("seeds 600000..600049"), "{described}");
        assert_eq!(curves[0].points.len(), 1);
        // Two evaluations of one protocol at one step: the curve keeps one point.
        let twice = vec![eval(5000, curve, 50, "1obs"), eval(5000, curve, 50, "1obs")];
        assert_eq!(learning_curves(&[&twice]).0[0].points.len(), 1);
    }

    #[test]
    fn the_curve_tables_hold_every_curve_point_by_step_and_run() {
        let curve = Some("600000..600049");
        let a = [eval(5000, curve, 50, "crop+8obs"), eval(10000, curve, 50, "crop+8obs")];
        let b = [eval(10000, curve, 50, "8obs")];
        let (curves, _) = learning_curves(&[&a, &b, &[]]);
        fn line<'a>(label: &str, curve: &Curve<'a>) -> Line<'a> {
            let variant = PolicyVariant::parse("1obs").unwrap();
            Line { label: label.into(), color: PALETTE[0], curve: curve.clone(), variant }
        }
        let lines = [line("crop+8obs", &curves[0]), line("8obs", &curves[1]), line("1obs", &curves[2])];
        let in_distribution = TaskVariant::InDistribution;
        assert_eq!(
            curve_tables(&lines, &[in_distribution, TaskVariant::Distractors]),
            "**in-distribution**\n\n| step | crop+8obs | 8obs |\n|---|---|---|\n\
             | 5000 | 25/50 = 50 [40, 60] | – |\n\
             | 10000 | 25/50 = 50 [40, 60] | 25/50 = 50 [40, 60] |\n\n",
            "a run without curve points has no column, a task variant without rollouts no table"
        );
        assert_eq!(curve_tables(&lines[2..], &[in_distribution]), "");
    }

    #[test]
    fn figure8_is_the_crop_by_history_grid_and_figure9_crop8obs_against_the_downscaled_pair() {
        let v = |names: &[&str]| names.iter().map(|n| PolicyVariant::parse(n).unwrap()).collect::<Vec<_>>();
        let six = v(&["crop+8obs", "8obs", "downscaled+8obs", "downscaled+1obs", "1obs", "crop+1obs"]);
        assert_eq!(figure8_lines(&six), [0, 1, 4, 5], "the paper's four");
        assert_eq!(
            figure8_lines(&v(&["downscaled+8obs", "downscaled+1obs"])),
            [0, 1],
            "all, where all are downscaled"
        );
        assert_eq!(figure9_lines(&six), [0, 2, 3], "crop+1obs is not the paper's method");
        assert_eq!(
            figure9_lines(&v(&["downscaled+1obs", "crop+1obs"])),
            [0, 1],
            "the longest crop history here"
        );
        assert!(figure9_lines(&v(&["crop+8obs", "1obs"])).is_empty(), "no downscaled run");
        assert!(figure9_lines(&v(&["downscaled+8obs", "8obs"])).is_empty(), "no crop run");
    }

    /// A CPU bench line of the `cpu` preset at batch 32 on 2 threads.
    fn bench_line(
        variant: &str,
        share_frames: usize,
        ms_per_step: f64,
        peak_rss_mib: Option<f64>,
    ) -> BenchLine {
        BenchLine {
            preset: "cpu".into(),
            variant: variant.into(),
            share_frames,
            ms_per_step,
            batch: 32,
            threads: 2,
            peak_rss_mib,
            cuda_process_bytes: None,
        }
    }

    #[test]
    fn bench_medians_per_variant_and_mode() {
        let line = |variant: &str, share_frames, ms_per_step: f64| {
            bench_line(variant, share_frames, ms_per_step, Some(ms_per_step / 2.0))
        };
        let bench = [
            line("8obs", 1, 900.0),
            line("8obs", 1, 700.0),
            line("8obs", 1, 800.0),
            line("8obs", 8, 300.0),
            line("8obs", 8, 200.0),
            line("1obs", 1, 100.0),
        ];
        assert_eq!(bench_ms(&bench, "cpu", "8obs", false), Some((800.0, 3)));
        assert_eq!(bench_ms(&bench, "cpu", "8obs", true), Some((250.0, 2)));
        assert_eq!(bench_ms(&bench, "cpu", "1obs", true), None);
        assert_eq!(bench_ms(&bench, "cpu", "crop+8obs", false), None);
        assert_eq!(
            bench_ms(&bench, "paper", "8obs", false),
            None,
            "another preset's lines are not this one's"
        );
        assert_eq!(bench_median(&bench, "cpu", "8obs", true, BenchLine::peak_memory_mib), Some((125.0, 2)));
        let gpu = BenchLine { cuda_process_bytes: Some(3 << 20), ..bench[0].clone() };
        assert_eq!(gpu.peak_memory_mib(), Some(3.0), "on a GPU the CUDA memory, not the resident set");
        let old_line = BenchLine { peak_rss_mib: None, ..bench[0].clone() };
        assert_eq!(
            bench_median(&[old_line], "cpu", "8obs", false, BenchLine::peak_memory_mib),
            None,
            "a line without memory gives none"
        );
    }

    #[test]
    fn bench_ratios_of_8obs_to_crop8obs_per_mode() {
        let line = bench_line;
        let bench = [
            line("8obs", 1, 1000.0, Some(600.0)),
            line("crop+8obs", 1, 250.0, Some(400.0)),
            line("8obs", 8, 300.0, None),
            line("crop+8obs", 8, 200.0, None),
        ];
        assert_eq!(
            bench_ratio_line(&bench, "cpu").unwrap(),
            "By the bench (the optimisation step alone, no frame cache), 8obs against crop+8obs: per window \
             4.00× the time per step and 1.50× the peak memory; with strips 1.50× the time per step."
        );
        assert_eq!(bench_ratio_line(&bench[..2], "cpu").unwrap().matches("with strips").count(), 0);
        assert_eq!(bench_ratio_line(&bench[1..], "cpu").unwrap().matches("per window").count(), 0);
        assert_eq!(bench_ratio_line(&bench, "paper"), None, "no lines at that preset");
    }

    #[test]
    fn the_largest_evaluation_of_the_last_step_sorts_last() {
        // (step, rollouts, folder) as read_dir might list them.
        let mut evals: Vec<(u64, u64, PathBuf)> = vec![
            (30_000, 800, "published".into()),
            (30_000, 50, "float16-check".into()),
            (10_000, 50, "curve-010000".into()),
            (30_000, 100, "tuning-a".into()),
            (30_000, 100, "tuning-b".into()),
        ];
        sort_evaluations(&mut evals, |n| *n);
        let order: Vec<&str> = evals.iter().map(|e| e.2.to_str().unwrap()).collect();
        assert_eq!(order, ["curve-010000", "float16-check", "tuning-a", "tuning-b", "published"]);
    }
}
