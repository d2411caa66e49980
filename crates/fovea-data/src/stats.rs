//! Per-feature statistics (min, max, mean, std, count) as LeRobot stores them, with exact
//! aggregation across episodes (parallel variance), so appending never rereads old data.

use fovea_sim::Image;
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

/// Statistics of one feature, per component (a vector feature has one entry per dimension, an
/// image one per channel, in [0, 1]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureStats {
    /// Smallest value per component.
    pub min: Vec<f64>,
    /// Largest value per component.
    pub max: Vec<f64>,
    /// Mean per component.
    pub mean: Vec<f64>,
    /// Population standard deviation per component.
    pub std: Vec<f64>,
    /// Number of samples (frames, or pixels for images).
    pub count: u64,
}

/// Accumulates samples of a `dim`-component feature (Welford's algorithm).
#[derive(Clone, Debug)]
pub struct StatsAccumulator {
    min: Vec<f64>,
    max: Vec<f64>,
    mean: Vec<f64>,
    m2: Vec<f64>,
    count: u64,
}

impl StatsAccumulator {
    /// An empty accumulator for `dim` components.
    pub fn new(dim: usize) -> Self {
        StatsAccumulator {
            min: vec![f64::INFINITY; dim],
            max: vec![f64::NEG_INFINITY; dim],
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
            count: 0,
        }
    }

    /// Adds one sample of `dim` values.
    pub fn push(&mut self, sample: &[f64]) {
        self.count += 1;
        let n = self.count as f64;
        for (i, &x) in sample.iter().enumerate() {
            self.min[i] = self.min[i].min(x);
            self.max[i] = self.max[i].max(x);
            let d = x - self.mean[i];
            self.mean[i] += d / n;
            self.m2[i] += d * (x - self.mean[i]);
        }
    }

    /// The statistics so far.
    pub fn finish(&self) -> FeatureStats {
        let n = self.count.max(1) as f64;
        FeatureStats {
            min: self.min.clone(),
            max: self.max.clone(),
            mean: self.mean.clone(),
            std: self.m2.iter().map(|m| (m / n).sqrt()).collect(),
            count: self.count,
        }
    }
}

/// Combines the statistics of disjoint sample sets into those of their union.
pub fn aggregate(parts: &[FeatureStats]) -> Option<FeatureStats> {
    let first = parts.iter().find(|p| p.count > 0)?;
    let dim = first.mean.len();
    let total: u64 = parts.iter().map(|p| p.count).sum();
    let mut out = FeatureStats {
        min: vec![f64::INFINITY; dim],
        max: vec![f64::NEG_INFINITY; dim],
        mean: vec![0.0; dim],
        std: vec![0.0; dim],
        count: total,
    };
    for p in parts.iter().filter(|p| p.count > 0) {
        let w = p.count as f64 / total as f64;
        for i in 0..dim {
            out.min[i] = out.min[i].min(p.min[i]);
            out.max[i] = out.max[i].max(p.max[i]);
            out.mean[i] += w * p.mean[i];
        }
    }
    for p in parts.iter().filter(|p| p.count > 0) {
        let w = p.count as f64 / total as f64;
        for i in 0..dim {
            // E[x²] of the part minus the overall mean squared.
            out.std[i] += w * (p.std[i] * p.std[i] + (p.mean[i] - out.mean[i]).powi(2));
        }
    }
    for s in &mut out.std {
        *s = s.sqrt();
    }
    Some(out)
}

/// Image statistics over every 4th pixel in each direction, channels in [0, 1].
pub(crate) fn image_stats(img: &Image, acc: &mut StatsAccumulator) {
    for y in (0..img.height).step_by(4) {
        for x in (0..img.width).step_by(4) {
            let p = img.pixel(x, y);
            acc.push(&[p[0] as f64 / 255.0, p[1] as f64 / 255.0, p[2] as f64 / 255.0]);
        }
    }
}

pub(crate) fn scalar_stats(values: impl Iterator<Item = f64>) -> FeatureStats {
    let mut acc = StatsAccumulator::new(1);
    values.for_each(|v| acc.push(&[v]));
    acc.finish()
}

/// stats.json entry: images as (3, 1, 1) arrays, everything else flat.
pub(crate) fn stats_json(key: &str, s: &FeatureStats) -> Value {
    let shape = |v: &[f64]| -> Value {
        if key.starts_with("observation.images.") {
            json!(v.iter().map(|x| json!([[x]])).collect::<Vec<_>>())
        } else {
            json!(v)
        }
    };
    json!({"min": shape(&s.min), "max": shape(&s.max), "mean": shape(&s.mean), "std": shape(&s.std), "count": [s.count]})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_hand_worked_sample() {
        let mut acc = StatsAccumulator::new(2);
        for s in [[1.0, 10.0], [2.0, 10.0], [3.0, 40.0]] {
            acc.push(&s);
        }
        let s = acc.finish();
        assert_eq!((s.min.clone(), s.max.clone(), s.count), (vec![1.0, 10.0], vec![3.0, 40.0], 3));
        assert!((s.mean[0] - 2.0).abs() < 1e-12 && (s.mean[1] - 20.0).abs() < 1e-12);
        // Population std of (1, 2, 3) is sqrt(2/3); of (10, 10, 40) is sqrt(200).
        assert!((s.std[0] - (2.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!((s.std[1] - 200f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn aggregation_equals_the_stats_of_the_union() {
        let data: Vec<f64> = (0..50).map(|i| ((i * 37) % 11) as f64 * 0.5 - 1.0).collect();
        let stats_of = |xs: &[f64]| {
            let mut a = StatsAccumulator::new(1);
            xs.iter().for_each(|x| a.push(&[*x]));
            a.finish()
        };
        let whole = stats_of(&data);
        let parts = [stats_of(&data[..7]), stats_of(&data[7..30]), stats_of(&data[30..])];
        let agg = aggregate(&parts).unwrap();
        assert_eq!(agg.count, whole.count);
        assert!((agg.mean[0] - whole.mean[0]).abs() < 1e-12);
        assert!((agg.std[0] - whole.std[0]).abs() < 1e-12);
        assert_eq!((agg.min[0], agg.max[0]), (whole.min[0], whole.max[0]));
    }
}
