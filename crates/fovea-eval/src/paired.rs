//! Paired comparisons of two evaluations on the same seeds (the CPU protocol's endpoints,
//! docs/results/cpu-protocol/): the exact McNemar test on success and the Wilcoxon
//! signed-rank test on the highest stage reached, episode by episode.

use crate::metrics::{variant_order, EpisodeResult};
use fovea_sim::TaskVariant;
use serde::{Deserialize, Serialize};

/// ln C(n, k).
fn ln_choose(n: u64, k: u64) -> f64 {
    let k = k.min(n - k);
    (0..k).map(|i| ((n - i) as f64).ln() - ((i + 1) as f64).ln()).sum()
}

/// The exact two-sided McNemar test: `b` pairs where only the first agent succeeded, `c`
/// where only the second did. Under the null each discordant pair goes either way with
/// probability ½: p = min(1, 2·P(X ≤ min(b, c))), X ~ Binomial(b + c, ½). 1 without
/// discordant pairs.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    let ln_half_n = n as f64 * 0.5f64.ln();
    let tail: f64 = (0..=b.min(c)).map(|i| (ln_choose(n, i) + ln_half_n).exp()).sum();
    (2.0 * tail).min(1.0)
}

/// The complementary error function (Numerical Recipes' Chebyshev fit, |error| < 1.2e-7).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.26551223
        + t * (1.00002368
            + t * (0.37409196
                + t * (0.09678418
                    + t * (-0.18628806
                        + t * (0.27886807
                            + t * (-1.13520398 + t * (1.48851587 + t * (-0.82215223 + t * 0.17087277))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

/// The Wilcoxon signed-rank test of paired differences.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wilcoxon {
    /// Sum of the ranks of the positive differences.
    pub w_plus: f64,
    /// Sum of the ranks of the negative differences.
    pub w_minus: f64,
    /// Non-zero differences (zeros are dropped, Wilcoxon's convention).
    pub n: usize,
    /// Two-sided p value: normal approximation with the tie and continuity corrections
    /// (1 without non-zero differences).
    pub p: f64,
}

/// The two-sided Wilcoxon signed-rank test of `diffs` (first agent minus second).
pub fn wilcoxon_signed_rank(diffs: &[f64]) -> Wilcoxon {
    let mut nonzero: Vec<f64> = diffs.iter().copied().filter(|d| *d != 0.0).collect();
    nonzero.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    let n = nonzero.len();
    let (mut w_plus, mut w_minus, mut ties) = (0.0, 0.0, 0.0);
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && nonzero[j + 1].abs() == nonzero[i].abs() {
            j += 1;
        }
        let rank = (i + j) as f64 / 2.0 + 1.0; // mid-rank of positions i..=j
        for d in &nonzero[i..=j] {
            if *d > 0.0 {
                w_plus += rank;
            } else {
                w_minus += rank;
            }
        }
        let t = (j - i + 1) as f64;
        ties += t * t * t - t;
        i = j + 1;
    }
    if n == 0 {
        return Wilcoxon { w_plus, w_minus, n, p: 1.0 };
    }
    let nf = n as f64;
    let mean = nf * (nf + 1.0) / 4.0;
    let var = nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - ties / 48.0;
    let z = ((w_plus - mean).abs() - 0.5).max(0.0) / var.sqrt();
    Wilcoxon { w_plus, w_minus, n, p: erfc(z / std::f64::consts::SQRT_2).min(1.0) }
}

/// One task variant's paired comparison of agents A and B.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairedComparison {
    /// Task variant.
    pub variant: String,
    /// Seeds evaluated by both.
    pub pairs: usize,
    /// Successes of A and of B on those seeds.
    pub successes: (u64, u64),
    /// Seeds only A succeeded on, and only B.
    pub discordant: (u64, u64),
    /// Exact McNemar p of success.
    pub mcnemar_p: f64,
    /// Episodes reaching at least `stage` (A, B), its discordant pairs and McNemar p.
    pub stage: u8,
    /// See `stage`.
    pub reached_stage: (u64, u64),
    /// See `stage`.
    pub reached_stage_mcnemar_p: f64,
    /// Mean highest stage of A and of B.
    pub mean_stage: (f64, f64),
    /// Wilcoxon signed-rank test of the highest stage, A − B.
    pub stage_wilcoxon: Wilcoxon,
}

/// Pairs the episodes of `a` and `b` by (variant, seed) and compares them per variant, in the
/// order variants first appear in `a`. Seeds evaluated by only one side are left out.
pub fn compare(a: &[EpisodeResult], b: &[EpisodeResult], stage: u8) -> Vec<PairedComparison> {
    variant_order(a)
        .into_iter()
        .map(|variant| {
            let pairs = pairs_of(a, b, |v| v == variant);
            statistics(variant.to_string(), &pairs, stage)
        })
        .collect()
}

/// One comparison over the pairs of every task variant of `variants` together, named
/// `pooled (V1 + V2 + …)`: an endpoint that pools several task variants (the CPU protocol's
/// endpoint C), each pair still one (task variant, seed).
pub fn compare_pooled(
    a: &[EpisodeResult],
    b: &[EpisodeResult],
    variants: &[TaskVariant],
    stage: u8,
) -> PairedComparison {
    let pairs = pairs_of(a, b, |v| variants.contains(&v));
    let names: Vec<&str> = variants.iter().map(|v| v.name()).collect();
    statistics(format!("pooled ({})", names.join(" + ")), &pairs, stage)
}

/// The (A, B) episode pairs of the same (variant, seed), for the variants `keep` accepts, in
/// `a`'s order.
fn pairs_of<'r>(
    a: &'r [EpisodeResult],
    b: &'r [EpisodeResult],
    keep: impl Fn(TaskVariant) -> bool,
) -> Vec<(&'r EpisodeResult, &'r EpisodeResult)> {
    a.iter()
        .filter(|ra| keep(ra.variant))
        .filter_map(|ra| {
            b.iter().find(|rb| rb.variant == ra.variant && rb.seed == ra.seed).map(|rb| (ra, rb))
        })
        .collect()
}

fn statistics(variant: String, pairs: &[(&EpisodeResult, &EpisodeResult)], stage: u8) -> PairedComparison {
    let count = |f: &dyn Fn(&EpisodeResult, &EpisodeResult) -> bool| {
        pairs.iter().filter(|(x, y)| f(x, y)).count() as u64
    };
    let discordant = (count(&|x, y| x.success && !y.success), count(&|x, y| !x.success && y.success));
    let reached = |r: &EpisodeResult| r.max_reward >= stage;
    let stage_discordant =
        (count(&|x, y| reached(x) && !reached(y)), count(&|x, y| !reached(x) && reached(y)));
    let n = pairs.len().max(1) as f64;
    let diffs: Vec<f64> = pairs.iter().map(|(x, y)| x.max_reward as f64 - y.max_reward as f64).collect();
    PairedComparison {
        variant,
        pairs: pairs.len(),
        successes: (count(&|x, _| x.success), count(&|_, y| y.success)),
        discordant,
        mcnemar_p: mcnemar_exact(discordant.0, discordant.1),
        stage,
        reached_stage: (count(&|x, _| reached(x)), count(&|_, y| reached(y))),
        reached_stage_mcnemar_p: mcnemar_exact(stage_discordant.0, stage_discordant.1),
        mean_stage: (
            pairs.iter().map(|(x, _)| x.max_reward as f64).sum::<f64>() / n,
            pairs.iter().map(|(_, y)| y.max_reward as f64).sum::<f64>() / n,
        ),
        stage_wilcoxon: wilcoxon_signed_rank(&diffs),
    }
}

/// Holm's step-down adjustment of a family of p-values, in the order given: sorted ascending,
/// the i-th smallest (from 0) becomes max over j ≤ i of min(1, (m − j)·p₍ⱼ₎). An endpoint is
/// significant at family-wise level α when its adjusted p is below α — the same as comparing
/// the smallest p with α/m, the next with α/(m − 1), …, stopping at the first that fails.
pub fn holm_adjusted(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((m - rank) as f64 * p[i]).min(1.0));
        adjusted[i] = running;
    }
    adjusted
}

/// The comparisons as a Markdown table: success, reaching `stage`, and the mean stage, each
/// with its paired test.
pub fn comparison_table(rows: &[PairedComparison], stage: u8) -> String {
    let mut lines = vec![
        format!("| task variant | pairs | success A | success B | only A / only B | McNemar p | stage ≥ {stage} A | B | McNemar p | mean stage A | B | Wilcoxon p |"),
        "|---|---|---|---|---|---|---|---|---|---|---|---|".to_string(),
    ];
    for r in rows {
        lines.push(format!(
            "| {} | {} | {} | {} | {} / {} | {:.4} | {} | {} | {:.4} | {:.2} | {:.2} | {:.4} |",
            r.variant,
            r.pairs,
            r.successes.0,
            r.successes.1,
            r.discordant.0,
            r.discordant.1,
            r.mcnemar_p,
            r.reached_stage.0,
            r.reached_stage.1,
            r.reached_stage_mcnemar_p,
            r.mean_stage.0,
            r.mean_stage.1,
            r.stage_wilcoxon.p
        ));
    }
    lines.join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mcnemar_by_hand() {
        // 0 vs 5 discordant: 2 · (1/2)^5 = 0.0625.
        assert!((mcnemar_exact(0, 5) - 0.0625).abs() < 1e-12);
        // 1 vs 9: 2 · (1 + 10)/1024.
        assert!((mcnemar_exact(1, 9) - 22.0 / 1024.0).abs() < 1e-12);
        assert!((mcnemar_exact(9, 1) - 22.0 / 1024.0).abs() < 1e-12, "symmetric");
        // 3 vs 3: 2 · 42/64 > 1 → 1.
        assert_eq!(mcnemar_exact(3, 3), 1.0);
        assert_eq!(mcnemar_exact(0, 0), 1.0);
        // Large n stays finite: 40 vs 70 of 110.
        let p = mcnemar_exact(40, 70);
        assert!(p > 0.0 && p < 0.01, "{p}");
    }

    #[test]
    fn erfc_by_hand() {
        assert!((erfc(0.0) - 1.0).abs() < 1e-7);
        assert!((erfc(1.0) - 0.157_299_207).abs() < 1e-7);
        assert!((erfc(-1.0) - 1.842_700_793).abs() < 1e-7);
    }

    #[test]
    fn wilcoxon_by_hand() {
        // |d| ranks 1..5, W+ = 1+2+3+5 = 11, mean 7.5, var 5·6·11/24 = 13.75,
        // z = (11 − 7.5 − 0.5)/√13.75 = 0.80904, p = erfc(z/√2) = 0.41849.
        let w = wilcoxon_signed_rank(&[1.0, 2.0, 3.0, -4.0, 5.0]);
        assert_eq!((w.w_plus, w.w_minus, w.n), (11.0, 4.0, 5));
        assert!((w.p - 0.41849).abs() < 1e-4, "{}", w.p);
        // Ties and a zero: [1, 1, −1, 2, 0] → mid-rank 2 for the ones, 4 for the two;
        // W+ = 8, var = 4·5·9/24 − (27 − 3)/48 = 7, z = (8 − 5 − 0.5)/√7, p = 0.34470.
        let w = wilcoxon_signed_rank(&[1.0, 1.0, -1.0, 2.0, 0.0]);
        assert_eq!((w.w_plus, w.w_minus, w.n), (8.0, 2.0, 4));
        assert!((w.p - 0.34470).abs() < 1e-4, "{}", w.p);
        assert_eq!(wilcoxon_signed_rank(&[0.0, 0.0]).p, 1.0);
    }

    #[test]
    fn holm_by_hand() {
        // Sorted 0.01, 0.03, 0.04 → 3·0.01 = 0.03, max(0.03, 2·0.03) = 0.06, max(0.06, 0.04).
        let adj = holm_adjusted(&[0.01, 0.04, 0.03]);
        let want = [0.03, 0.06, 0.06];
        assert!(adj.iter().zip(want).all(|(a, w)| (a - w).abs() < 1e-12), "{adj:?}");
        // At α = 0.05 only the first is significant: 0.01 < 0.05/3, then 0.03 ≥ 0.05/2 stops.
        assert_eq!(adj.iter().map(|&a| a < 0.05).collect::<Vec<_>>(), [true, false, false]);
        // Capped at 1; a single p is its own; an empty family stays empty.
        assert_eq!(holm_adjusted(&[0.5, 0.9]), [1.0, 1.0]);
        assert_eq!(holm_adjusted(&[0.2]), [0.2]);
        assert!(holm_adjusted(&[]).is_empty());
    }

    #[test]
    fn comparison_pairs_by_seed() {
        let r = |variant: &str, seed, success, max_reward| EpisodeResult {
            variant: variant.parse().unwrap(),
            seed,
            success,
            max_reward,
            sum_reward: 0,
            steps: 91,
            gaze_error: None,
            actions: None,
            physics_reset: false,
        };
        let a = vec![
            r("distractors", 1, true, 5),
            r("distractors", 2, true, 5),
            r("distractors", 3, false, 4),
            r("distractors", 9, true, 5),
        ];
        let b =
            vec![r("distractors", 3, false, 1), r("distractors", 2, false, 3), r("distractors", 1, true, 5)];
        let c = &compare(&a, &b, 4)[0];
        assert_eq!((c.pairs, c.successes, c.discordant), (3, (2, 1), (1, 0)), "seed 9 is unpaired");
        assert_eq!(c.reached_stage, (3, 1));
        assert!((c.mean_stage.0 - 14.0 / 3.0).abs() < 1e-12 && (c.mean_stage.1 - 3.0).abs() < 1e-12);
        assert_eq!(c.stage_wilcoxon.n, 2);
        // Pooled over two task variants: the same seed in another variant is another pair.
        let mut a2 = a.clone();
        a2.push(r("adverse", 1, false, 2));
        a2.push(r("adverse", 4, true, 5));
        let mut b2 = b.clone();
        b2.push(r("adverse", 1, true, 5));
        b2.push(r("lighting", 4, false, 0));
        let p = compare_pooled(&a2, &b2, &[TaskVariant::Distractors, TaskVariant::Adverse], 4);
        assert_eq!(p.variant, "pooled (distractors + adverse)");
        assert_eq!((p.pairs, p.successes, p.discordant), (4, (2, 2), (1, 1)), "adverse 4 is unpaired");
        assert_eq!(p.mcnemar_p, mcnemar_exact(1, 1));
    }
}
