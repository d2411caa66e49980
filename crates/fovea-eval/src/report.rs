//! `fovea report`: the paper's tables and figures from run folders (SPEC §6–§7).
//!
//! From each run it reads `run.json`, `summary.json`, `metrics.jsonl` and every
//! `eval/STEP/summary.json`, and writes into the report folder:
//!
//! - `success_vs_step.png` — success against training step per task variant and policy
//!   variant, with Wilson 95 % intervals (the paper's Figure 8);
//! - `crop_vs_downscaled.png` — the same for the crop and downscaled variants only (Figure 9);
//! - `training_loss.png` — training loss curves;
//! - `heatmaps-RUN.png`, `crops-RUN.png` — predicted heatmaps and the history of foveal crops
//!   from the latest evaluation of each crop run (Figures 4 and 5);
//! - `report.md` — Table 1 (training time and peak memory per variant), the final success
//!   table, and the figures.

use crate::evaluate::EvalSummary;
use fovea_policy::train::{RunInfo, StepMetrics, Summary};
use fovea_policy::ImageInput;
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
        source: fovea_data::lerobot::BoxedError,
    },
}

pub(crate) fn file_err(path: &Path, e: impl Into<fovea_data::lerobot::BoxedError>) -> ReportError {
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

/// One line of a success chart: label, colour, points (step, rate, low, high).
type Series = (String, RGBColor, Vec<(f64, f64, f64, f64)>);

fn success_chart(
    path: &Path,
    title: &str,
    variants: &[String],
    runs: &[&RunReport],
) -> Result<(), ReportError> {
    register_font();
    let panels = variants.len().max(1);
    let root = BitMapBackend::new(path, (420 * panels as u32, 380)).into_drawing_area();
    let draw = |e: &dyn std::fmt::Display| file_err(path, e.to_string());
    root.fill(&WHITE).map_err(|e| draw(&e))?;
    let root = root.titled(title, ("sans-serif", 20)).map_err(|e| draw(&e))?;
    let max_step = runs.iter().flat_map(|r| r.evals.iter().map(|e| e.0)).max().unwrap_or(1).max(1) as f64;
    for (area, variant) in root.split_evenly((1, panels)).iter().zip(variants) {
        let series: Vec<Series> = runs
            .iter()
            .enumerate()
            .map(|(k, r)| {
                let pts = r
                    .evals
                    .iter()
                    .filter_map(|(step, s, _)| {
                        let a = s.aggregates.iter().find(|a| &a.variant == variant)?;
                        Some((*step as f64, 100.0 * a.success_rate, 100.0 * a.ci_low, 100.0 * a.ci_high))
                    })
                    .collect();
                (r.label(), PALETTE[k % PALETTE.len()], pts)
            })
            .collect();
        let mut chart = ChartBuilder::on(area)
            .caption(variant, ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..max_step * 1.05, 0f64..100f64)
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
        for (label, color, pts) in &series {
            let c = *color;
            chart
                .draw_series(LineSeries::new(pts.iter().map(|p| (p.0, p.1)), c.stroke_width(2)))
                .map_err(|e| draw(&e))?
                .label(label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
            chart
                .draw_series(pts.iter().map(|p| ErrorBar::new_vertical(p.0, p.2, p.1, p.3, c.filled(), 6)))
                .map_err(|e| draw(&e))?;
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

fn hms(seconds: f64) -> String {
    let s = seconds.max(0.0).round() as u64;
    format!("{}h {:02}m {:02}s", s / 3600, s / 60 % 60, s % 60)
}

/// Writes the report of `runs` into `out`; `demonstration` is an optional picture of a
/// demonstration with gaze (Figure 6) copied in. Returns the path of `report.md`.
pub fn write_report(
    runs: &[RunReport],
    out: &Path,
    demonstration: Option<&Path>,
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
    let _ = writeln!(
        md,
        "| method | preset | parameters | steps | training time | s/step | time for 100 k steps | peak memory | device |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for r in runs {
        match &r.summary {
            Some(s) => {
                let per_step = s.wall_time_s / s.steps.max(1) as f64;
                let _ = writeln!(
                    md,
                    "| {} | {} | {:.1} M | {} | {} | {:.3} | {} | {:.0} MiB ({}) | {} |",
                    r.info.policy.variant,
                    r.info.policy.preset,
                    s.parameters as f64 / 1e6,
                    s.steps,
                    hms(s.wall_time_s),
                    per_step,
                    hms(per_step * 100_000.0),
                    s.peak_memory_bytes as f64 / (1u64 << 20) as f64,
                    s.memory_kind,
                    s.device
                );
            }
            None => {
                let _ = writeln!(
                    md,
                    "| {} | {} | – | – | – | – | – | – | – |",
                    r.info.policy.variant, r.info.policy.preset
                );
            }
        }
    }
    let _ = writeln!(
        md,
        "\nPeak memory is the process's resident set on the CPU (frame cache and libraries included; \
         `baseline_rss_bytes` in each run's summary.json is the part before the model) and the CUDA \
         process memory on a GPU.\n"
    );

    // Success, last evaluated checkpoint of each run.
    let mut task_variants: Vec<String> = Vec::new();
    for r in runs {
        for (_, s, _) in &r.evals {
            for a in &s.aggregates {
                if !task_variants.contains(&a.variant) {
                    task_variants.push(a.variant.clone());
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
                    s.aggregates.iter().find(|a| &a.variant == v).map_or("–".into(), |a| {
                        format!(
                            "{}/{} = {:.0} [{:.0}, {:.0}] ({:.2})",
                            a.successes,
                            a.episodes,
                            100.0 * a.success_rate,
                            100.0 * a.ci_low,
                            100.0 * a.ci_high,
                            a.mean_max_reward
                        )
                    })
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
        success_chart(
            &out.join("success_vs_step.png"),
            "success against training step (Figure 8)",
            &task_variants,
            &all,
        )?;
        let _ = writeln!(md, "## Success against training step (Figure 8)\n\n![](success_vs_step.png)\n");
        let cd: Vec<&RunReport> = runs
            .iter()
            .filter(|r| matches!(r.info.policy.variant.image, ImageInput::Fovea | ImageInput::Downscaled))
            .collect();
        if cd.iter().any(|r| r.info.policy.variant.image == ImageInput::Downscaled)
            && cd.iter().any(|r| r.info.policy.variant.image == ImageInput::Fovea)
        {
            success_chart(
                &out.join("crop_vs_downscaled.png"),
                "crop against downscaled (Figure 9)",
                &task_variants,
                &cd,
            )?;
            let _ = writeln!(md, "## Crop against downscaled (Figure 9)\n\n![](crop_vs_downscaled.png)\n");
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
