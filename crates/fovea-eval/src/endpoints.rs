//! A family of pre-registered primary endpoints, tested together: each one an exact McNemar
//! test of two evaluations on paired seeds (in one task variant, or pooled over several),
//! and Holm's step-down correction over the family (the CPU protocol's amendment 6,
//! docs/results/cpu-protocol/endpoints.toml; `fovea endpoints FILE`).
//!
//! The file is written before the results exist, so that what is tested, on which seeds and
//! at which level cannot move after the fact:
//!
//! ```toml
//! alpha = 0.05                       # family-wise level (default 0.05)
//!
//! [[endpoint]]
//! name = "A"
//! claim = "with distractors, crop+8obs succeeds more often than 8obs"
//! a = "runs/crop8obs/eval/published" # evaluation folders, relative to this file
//! b = "runs/8obs/eval/published"
//! task_variants = ["distractors"]    # one task variant, or several pooled into one test
//! pairs = 200                        # the paired seeds the endpoint has: other counts are errors
//! ```

use crate::evaluate::{file_err, read_episodes, EvalError, EvalInfo};
use crate::metrics::EpisodeResult;
use crate::paired::{compare_pooled, holm_adjusted, PairedComparison};
use fovea_sim::TaskVariant;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The endpoints file.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EndpointFamily {
    /// Family-wise significance level.
    #[serde(default = "default_alpha")]
    pub alpha: f64,
    /// The endpoints, in the file's order.
    #[serde(rename = "endpoint", default)]
    pub endpoints: Vec<Endpoint>,
}

fn default_alpha() -> f64 {
    0.05
}

/// One pre-registered endpoint: agent A against agent B on the paired seeds of
/// `task_variants`.
#[derive(Clone, Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Endpoint {
    /// Short name (`A`, `B`, …).
    pub name: String,
    /// What the endpoint tests, in words.
    #[serde(default)]
    pub claim: String,
    /// Evaluation folder of agent A (relative paths: to the endpoints file's folder).
    pub a: PathBuf,
    /// Evaluation folder of agent B.
    pub b: PathBuf,
    /// The task variants whose pairs the test counts: one, or several pooled.
    pub task_variants: Vec<TaskVariant>,
    /// The number of paired seeds the endpoint was registered with: an evaluation that
    /// pairs up otherwise is an error, not a smaller test.
    #[serde(default)]
    pub pairs: Option<usize>,
}

/// One endpoint's result within its family.
#[derive(Clone, Debug, Serialize)]
pub struct EndpointOutcome {
    /// The endpoint as registered, its folders resolved.
    pub endpoint: Endpoint,
    /// Policy variant and checkpoint step of A and of B, as their eval.json say.
    pub agents: [(String, u64); 2],
    /// The paired comparison (its `mcnemar_p` is the endpoint's raw p).
    pub comparison: PairedComparison,
    /// Holm-adjusted p over the family.
    pub holm_p: f64,
    /// `holm_p < alpha`.
    pub significant: bool,
    /// Why the two evaluations' rollouts may not be comparable (another binary, another
    /// batching), when they may not.
    pub notes: Vec<String>,
}

/// A family's results.
#[derive(Clone, Debug, Serialize)]
pub struct FamilyOutcome {
    /// Family-wise level.
    pub alpha: f64,
    /// One per endpoint, in the file's order.
    pub outcomes: Vec<EndpointOutcome>,
}

impl EndpointFamily {
    /// Reads and checks an endpoints file.
    pub fn read(path: &Path) -> Result<EndpointFamily, EvalError> {
        let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e))?;
        let family: EndpointFamily = toml::from_str(&text).map_err(|e| file_err(path, e))?;
        let bad = |why: String| Err(EvalError::Config(format!("{}: {why}", path.display())));
        if !(family.alpha > 0.0 && family.alpha < 1.0) {
            return bad(format!("alpha = {} is not a level in (0, 1)", family.alpha));
        }
        if family.endpoints.is_empty() {
            return bad("no [[endpoint]]: register at least one".into());
        }
        for (i, e) in family.endpoints.iter().enumerate() {
            if family.endpoints[..i].iter().any(|f| f.name == e.name) {
                return bad(format!("two endpoints are named '{}'", e.name));
            }
            if e.task_variants.is_empty() {
                return bad(format!(
                    "endpoint {}: task_variants is empty: name the task variants it pairs",
                    e.name
                ));
            }
        }
        Ok(family)
    }

    /// Tests every endpoint, its folders relative to `base` (the endpoints file's folder).
    pub fn test(&self, base: &Path) -> Result<FamilyOutcome, EvalError> {
        let mut tested = Vec::new();
        for e in &self.endpoints {
            let endpoint = Endpoint { a: base.join(&e.a), b: base.join(&e.b), ..e.clone() };
            let (info_a, eps_a) = load(&endpoint, &endpoint.a)?;
            let (info_b, eps_b) = load(&endpoint, &endpoint.b)?;
            if info_a.task != info_b.task {
                return Err(EvalError::Config(format!(
                    "endpoint {}: {} evaluates {} and {} evaluates {}: an endpoint compares one task",
                    e.name,
                    endpoint.a.display(),
                    info_a.task,
                    endpoint.b.display(),
                    info_b.task
                )));
            }
            let stage = info_a.task.max_reward().saturating_sub(1);
            let comparison = single_or_pooled(&eps_a, &eps_b, &e.task_variants, stage);
            match e.pairs {
                Some(n) if n != comparison.pairs => {
                    return Err(EvalError::Config(format!(
                        "endpoint {}: registered with {n} paired seeds, but {} and {} pair up on {}: \
                         evaluate both on the registered seeds",
                        e.name,
                        endpoint.a.display(),
                        endpoint.b.display(),
                        comparison.pairs
                    )))
                }
                None if comparison.pairs == 0 => {
                    return Err(EvalError::Config(format!(
                        "endpoint {}: {} and {} share no seed in {}: evaluate both on the same seeds",
                        e.name,
                        endpoint.a.display(),
                        endpoint.b.display(),
                        names(&e.task_variants)
                    )))
                }
                _ => {}
            }
            let notes = info_a.comparability_notes(&info_b);
            let agents = [(info_a.policy_variant, info_a.step), (info_b.policy_variant, info_b.step)];
            tested.push(EndpointOutcome {
                endpoint,
                agents,
                comparison,
                holm_p: 1.0,
                significant: false,
                notes,
            });
        }
        Ok(family_outcome(self.alpha, tested))
    }
}

/// eval.json and the episodes of one folder of an endpoint.
fn load(endpoint: &Endpoint, dir: &Path) -> Result<(EvalInfo, Vec<EpisodeResult>), EvalError> {
    let info = EvalInfo::read(dir).map_err(|e| match e {
        EvalError::Config(why) => EvalError::Config(format!("endpoint {}: {why}", endpoint.name)),
        other => other,
    })?;
    let episodes = dir.join("episodes.jsonl");
    if !episodes.is_file() {
        return Err(EvalError::Config(format!(
            "endpoint {}: {} has no episodes.jsonl: its evaluation has not run (resume it with fovea eval)",
            endpoint.name,
            dir.display()
        )));
    }
    Ok((info, read_episodes(&episodes)))
}

fn names(variants: &[TaskVariant]) -> String {
    variants.iter().map(|v| v.name()).collect::<Vec<_>>().join(" + ")
}

/// The comparison over `variants`: named after the variant where it is one, `pooled (…)`
/// where several.
fn single_or_pooled(
    a: &[EpisodeResult],
    b: &[EpisodeResult],
    variants: &[TaskVariant],
    stage: u8,
) -> PairedComparison {
    let mut c = compare_pooled(a, b, variants, stage);
    if let [one] = variants {
        c.variant = one.name().to_string();
    }
    c
}

/// Holm's correction over the tested endpoints, in their order: sets each one's `holm_p`
/// (from its raw McNemar p) and `significant`.
fn family_outcome(alpha: f64, mut outcomes: Vec<EndpointOutcome>) -> FamilyOutcome {
    let raw: Vec<f64> = outcomes.iter().map(|o| o.comparison.mcnemar_p).collect();
    for (o, holm_p) in outcomes.iter_mut().zip(holm_adjusted(&raw)) {
        (o.holm_p, o.significant) = (holm_p, holm_p < alpha);
    }
    FamilyOutcome { alpha, outcomes }
}

impl EndpointOutcome {
    /// Which agent had more successes, and whether the family's test holds.
    pub fn verdict(&self) -> String {
        let (a, b) = self.comparison.successes;
        let ahead = match a.cmp(&b) {
            std::cmp::Ordering::Greater => "A ahead",
            std::cmp::Ordering::Less => "B ahead",
            std::cmp::Ordering::Equal => "tied",
        };
        let holds = if self.significant { "significant" } else { "not significant" };
        format!("{ahead}, {holds}")
    }
}

/// The family as a Markdown table, with notes below it.
impl std::fmt::Display for FamilyOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} primary endpoints, exact two-sided McNemar, Holm's correction at family-wise α = {}\n",
            self.outcomes.len(),
            self.alpha
        )?;
        writeln!(
            f,
            "| endpoint | A | B | task variants | pairs | success A / B | only A / only B | McNemar p | Holm p | outcome |"
        )?;
        writeln!(f, "|---|---|---|---|---|---|---|---|---|---|")?;
        for o in &self.outcomes {
            let c = &o.comparison;
            let agent = |(variant, step): &(String, u64)| format!("{variant} @ {step}");
            writeln!(
                f,
                "| {} | {} | {} | {} | {} | {} / {} | {} / {} | {:.2e} | {:.2e} | {} |",
                o.endpoint.name,
                agent(&o.agents[0]),
                agent(&o.agents[1]),
                names(&o.endpoint.task_variants),
                c.pairs,
                c.successes.0,
                c.successes.1,
                c.discordant.0,
                c.discordant.1,
                c.mcnemar_p,
                o.holm_p,
                o.verdict()
            )?;
        }
        for o in &self.outcomes {
            if !o.endpoint.claim.is_empty() {
                writeln!(
                    f,
                    "\n{}: {} (A = {}, B = {})",
                    o.endpoint.name,
                    o.endpoint.claim,
                    o.endpoint.a.display(),
                    o.endpoint.b.display()
                )?;
            }
            for note in &o.notes {
                writeln!(f, "note, endpoint {}: {note}", o.endpoint.name)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(variant: TaskVariant, seed: u64, success: bool) -> EpisodeResult {
        EpisodeResult {
            variant,
            seed,
            success,
            max_reward: if success { 5 } else { 3 },
            sum_reward: 0,
            steps: 100,
            gaze_error: None,
            actions: None,
            physics_reset: false,
        }
    }

    /// An evaluation folder: eval.json of `variant` at `step`, and one episode per
    /// (task variant, seed, success).
    fn write_eval(dir: &Path, variant: &str, step: u64, episodes: &[(TaskVariant, u64, bool)]) {
        std::fs::create_dir_all(dir).unwrap();
        let info = serde_json::json!({
            "task": "thread-needle", "agent": "run", "step": step, "policy_variant": variant,
            "preset": "cpu", "weights": "ema", "execute": 8, "batching": "per-rollout",
        });
        std::fs::write(dir.join("eval.json"), info.to_string()).unwrap();
        let lines: String = episodes
            .iter()
            .map(|&(v, seed, ok)| serde_json::to_string(&episode(v, seed, ok)).unwrap() + "\n")
            .collect();
        std::fs::write(dir.join("episodes.jsonl"), lines).unwrap();
    }

    #[test]
    fn holm_over_the_family_by_hand() {
        // Raw p 0.04, 0.01, 0.03 (file order) → Holm, sorted 0.01 · 3 = 0.03, max(0.03,
        // 0.03 · 2) = 0.06, max(0.06, 0.04) = 0.06, back in file order 0.06, 0.03, 0.06: at
        // α = 0.05 only B holds.
        let comparison = |p: f64| PairedComparison {
            variant: "distractors".into(),
            pairs: 10,
            successes: (6, 2),
            discordant: (4, 0),
            mcnemar_p: p,
            stage: 4,
            reached_stage: (0, 0),
            reached_stage_mcnemar_p: 1.0,
            mean_stage: (0.0, 0.0),
            stage_wilcoxon: crate::paired::wilcoxon_signed_rank(&[]),
        };
        let endpoint = |name: &str| Endpoint {
            name: name.into(),
            claim: String::new(),
            a: "a".into(),
            b: "b".into(),
            task_variants: vec![TaskVariant::Distractors],
            pairs: None,
        };
        let agents = || [("crop+8obs".to_string(), 30_000), ("8obs".to_string(), 30_000)];
        let family = family_outcome(
            0.05,
            [("A", 0.04), ("B", 0.01), ("C", 0.03)]
                .map(|(n, p)| EndpointOutcome {
                    endpoint: endpoint(n),
                    agents: agents(),
                    comparison: comparison(p),
                    holm_p: 1.0,
                    significant: false,
                    notes: vec![],
                })
                .into(),
        );
        let holm: Vec<f64> = family.outcomes.iter().map(|o| o.holm_p).collect();
        assert!(holm.iter().zip([0.06, 0.03, 0.06]).all(|(h, w)| (h - w).abs() < 1e-12), "{holm:?}");
        let names: Vec<&str> = family.outcomes.iter().map(|o| o.endpoint.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C"], "the file's order");
        let verdicts: Vec<String> = family.outcomes.iter().map(EndpointOutcome::verdict).collect();
        assert_eq!(
            verdicts,
            ["A ahead, not significant", "A ahead, significant", "A ahead, not significant"]
        );
    }

    #[test]
    fn a_family_file_is_tested_on_its_folders_pairs() {
        let root = std::env::temp_dir().join(format!("fovea-endpoints-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        use TaskVariant::{Distractors, InDistribution};
        // A succeeds on seeds 0..8 of distractors, B on 0..1: 7 discordant, all A's.
        let a: Vec<_> = (0..10).map(|s| (Distractors, s, s < 8)).chain([(InDistribution, 0, true)]).collect();
        let b: Vec<_> =
            (0..10).map(|s| (Distractors, s, s < 1)).chain([(InDistribution, 0, false)]).collect();
        write_eval(&root.join("runs/a"), "crop+8obs", 30_000, &a);
        write_eval(&root.join("runs/b"), "8obs", 30_000, &b);
        let file = root.join("endpoints.toml");
        let text = r#"
            [[endpoint]]
            name = "A"
            claim = "with distractors A beats B"
            a = "runs/a"
            b = "runs/b"
            task_variants = ["distractors"]
            pairs = 10

            [[endpoint]]
            name = "C"
            a = "runs/a"
            b = "runs/b"
            task_variants = ["in-distribution", "distractors", "adverse"]
        "#;
        std::fs::write(&file, text).unwrap();
        let family = EndpointFamily::read(&file).unwrap();
        assert_eq!(family.alpha, 0.05);
        let outcome = family.test(&root).unwrap();
        let [first, pooled] = &outcome.outcomes[..] else { panic!("two endpoints") };
        assert_eq!((first.comparison.pairs, first.comparison.discordant), (10, (7, 0)));
        // 2 · (1/2)^7 = 0.015625; pooled: 8 discordant of 11 pairs, 2 · (1/2)^8.
        assert!((first.comparison.mcnemar_p - 0.015_625).abs() < 1e-12);
        assert_eq!(
            (pooled.comparison.variant.as_str(), pooled.comparison.pairs),
            ("pooled (in-distribution + distractors + adverse)", 11)
        );
        assert!((pooled.holm_p - 2.0 * 0.007_812_5).abs() < 1e-12, "the smaller p times 2");
        assert!((first.holm_p - 0.015_625).abs() < 1e-12, "the larger p times 1, after the running max");
        assert!(first.significant && pooled.significant);
        assert_eq!(first.agents[1], ("8obs".to_string(), 30_000));
        let table = outcome.to_string();
        assert!(
            table.contains("| A | crop+8obs @ 30000 | 8obs @ 30000 | distractors | 10 | 8 / 1 | 7 / 0 |"),
            "{table}"
        );
        assert!(table.contains("A: with distractors A beats B"), "{table}");

        // A registered pair count that the folders do not have is an error, not a smaller test.
        std::fs::write(&file, text.replace("pairs = 10", "pairs = 200")).unwrap();
        let err = EndpointFamily::read(&file).unwrap().test(&root).unwrap_err().to_string();
        assert!(
            err.contains("endpoint A: registered with 200 paired seeds") && err.contains("pair up on 10"),
            "{err}"
        );
        // A folder that is not an evaluation names the endpoint and the folder.
        std::fs::write(
            &file,
            text.replace(
                "runs/b\"\n            task_variants = [\"distractors\"]",
                "runs/none\"\n            task_variants = [\"distractors\"]",
            ),
        )
        .unwrap();
        let err = EndpointFamily::read(&file).unwrap().test(&root).unwrap_err().to_string();
        assert!(err.contains("endpoint A") && err.contains("runs/none is not an evaluation folder"), "{err}");
        // Unknown task variants and keys are the file's errors.
        std::fs::write(&file, text.replace("\"adverse\"", "\"fog\"")).unwrap();
        let err = EndpointFamily::read(&file).unwrap_err().to_string();
        assert!(err.contains("endpoints.toml") && err.contains("fog"), "{err}");
        std::fs::write(&file, text.replace("pairs = 10", "pair = 10")).unwrap();
        assert!(EndpointFamily::read(&file).unwrap_err().to_string().contains("pair"));
        std::fs::write(&file, format!("alpha = 1.5\n{text}")).unwrap();
        assert!(EndpointFamily::read(&file).unwrap_err().to_string().contains("alpha = 1.5 is not a level"));
        std::fs::write(&file, "alpha = 0.05\n").unwrap();
        assert!(EndpointFamily::read(&file).unwrap_err().to_string().contains("no [[endpoint]]"));
        // An evaluation folder whose rollouts have not run is an error, not an empty side.
        std::fs::write(&file, text).unwrap();
        std::fs::remove_file(root.join("runs/b/episodes.jsonl")).unwrap();
        let err = EndpointFamily::read(&file).unwrap().test(&root).unwrap_err().to_string();
        assert!(err.contains("endpoint A") && err.contains("has no episodes.jsonl"), "{err}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
