//! Success statistics: the Wilson score interval and per-variant aggregates (SPEC §6).

use fovea_sim::robot::{self, Arm};
use fovea_sim::TaskVariant;
use serde::{Deserialize, Serialize};

/// The Wilson score interval of a binomial proportion: `successes` out of `n` at normal
/// quantile `z` (1.96 for 95 %). Unlike the normal approximation it stays inside [0, 1] and
/// is honest at 0 or n successes. `(0, 1)` for `n = 0`.
pub fn wilson_interval(successes: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let n_f = n as f64;
    let p = successes as f64 / n_f;
    let z2 = z * z;
    let denom = 1.0 + z2 / n_f;
    let centre = (p + z2 / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z2 / (4.0 * n_f * n_f)).sqrt() / denom;
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// One rollout's outcome (a line of `episodes.jsonl`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Task variant (`in-distribution`, `distractors`, ...).
    pub variant: TaskVariant,
    /// Reset seed.
    pub seed: u64,
    /// Reward 5 reached.
    pub success: bool,
    /// Highest reward stage reached (0..=5): partial progress.
    pub max_reward: u8,
    /// Sum of the per-step rewards.
    pub sum_reward: u64,
    /// Policy steps run.
    pub steps: u32,
    /// Mean distance (normalised image units) between the agent's gaze and the expert's
    /// synthetic gaze, where the expert's gaze is known (it is not for policy rollouts).
    pub gaze_error: Option<f64>,
    /// How the agent acted (policy rollouts): chunk-boundary jumps and gripper commands.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub actions: Option<ActionStats>,
    /// MuJoCo reset a diverging simulation and the episode was ended there, failed
    /// (`fovea_sim::Step::physics_reset`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub physics_reset: bool,
}

/// Per-rollout instrumentation of a policy's actions.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ActionStats {
    /// Chunks predicted.
    pub chunks: u32,
    /// Mean over chunk boundaries of the largest arm-joint difference (radians) between the
    /// new chunk's first action and what the previous chunk had planned for that step.
    pub mean_chunk_jump_rad: f64,
    /// The largest such jump.
    pub max_chunk_jump_rad: f64,
    /// Executed gripper commands per arm (left, right) in 5 bins of width 0.2 over [0, 1]
    /// (0 = closed), counts of steps.
    pub gripper_histogram: [[u32; 5]; 2],
}

impl ActionStats {
    /// Counts an executed action's gripper commands.
    pub fn count_grippers(&mut self, action: &[f32]) {
        let grippers = [Arm::Left, Arm::Right].map(|a| a.gripper_index().expect("a gripper arm"));
        for (arm, i) in grippers.into_iter().enumerate() {
            let bin = ((action[i].clamp(0.0, 1.0) * 5.0) as usize).min(4);
            self.gripper_histogram[arm][bin] += 1;
        }
    }

    /// Counts a chunk boundary: `planned` is what the previous chunk had for this step.
    pub fn count_chunk(&mut self, planned: Option<&[f32]>, new_first: &[f32]) {
        if let Some(p) = planned {
            let jump = robot::gripper_arm_joint_indices()
                .into_iter()
                .map(|i| (p[i] - new_first[i]).abs() as f64)
                .fold(0.0, f64::max);
            let boundaries = self.chunks.saturating_sub(1) as f64; // boundaries counted before this one
            self.mean_chunk_jump_rad = (self.mean_chunk_jump_rad * boundaries + jump) / (boundaries + 1.0);
            self.max_chunk_jump_rad = self.max_chunk_jump_rad.max(jump);
        }
        self.chunks += 1;
    }
}

/// Aggregates of one task variant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aggregate {
    /// Task variant.
    pub variant: TaskVariant,
    /// Rollouts.
    pub episodes: u64,
    /// Successful rollouts.
    pub successes: u64,
    /// successes / episodes.
    pub success_rate: f64,
    /// Wilson 95 % interval, lower end.
    pub ci_low: f64,
    /// Wilson 95 % interval, upper end.
    pub ci_high: f64,
    /// Mean of the highest reward stage.
    pub mean_max_reward: f64,
    /// Mean of the reward sums.
    pub mean_sum_reward: f64,
    /// Mean gaze error over the episodes where it is known.
    pub mean_gaze_error: Option<f64>,
    /// Rollouts ended by a physics reset (counted as failures).
    #[serde(default)]
    pub physics_resets: u64,
}

/// The task variants of `results`, in the order they first appear.
pub fn variant_order(results: &[EpisodeResult]) -> Vec<TaskVariant> {
    let mut order: Vec<TaskVariant> = Vec::new();
    for r in results {
        if !order.contains(&r.variant) {
            order.push(r.variant);
        }
    }
    order
}

/// Aggregates per variant, in the order variants first appear.
pub fn aggregate(results: &[EpisodeResult]) -> Vec<Aggregate> {
    variant_order(results)
        .into_iter()
        .map(|v| {
            let rs: Vec<&EpisodeResult> = results.iter().filter(|r| r.variant == v).collect();
            let n = rs.len() as u64;
            let successes = rs.iter().filter(|r| r.success).count() as u64;
            let (ci_low, ci_high) = wilson_interval(successes, n, 1.96);
            let mean = |f: &dyn Fn(&EpisodeResult) -> f64| rs.iter().map(|r| f(r)).sum::<f64>() / n as f64;
            let gaze: Vec<f64> = rs.iter().filter_map(|r| r.gaze_error).collect();
            Aggregate {
                variant: v,
                episodes: n,
                successes,
                success_rate: successes as f64 / n as f64,
                ci_low,
                ci_high,
                mean_max_reward: mean(&|r| r.max_reward as f64),
                mean_sum_reward: mean(&|r| r.sum_reward as f64),
                mean_gaze_error: (!gaze.is_empty()).then(|| gaze.iter().sum::<f64>() / gaze.len() as f64),
                physics_resets: rs.iter().filter(|r| r.physics_reset).count() as u64,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_by_hand() {
        // 5/10: p = 0.5, z²/n = 0.38416, centre 0.5, half = 1.96·√(0.025 + 0.009604)/1.38416.
        let (lo, hi) = wilson_interval(5, 10, 1.96);
        assert!((lo - 0.2366).abs() < 1e-4 && (hi - 0.7634).abs() < 1e-4, "{lo} {hi}");
        // 0/10: centre = half = 0.19208/1.38416 → [0, 0.2775].
        let (lo, hi) = wilson_interval(0, 10, 1.96);
        assert!(lo == 0.0 && (hi - 0.2775).abs() < 1e-4, "{hi}");
        // 10/10 mirrors it.
        let (lo, hi) = wilson_interval(10, 10, 1.96);
        assert!((lo - 0.7225).abs() < 1e-4 && hi == 1.0);
        // SPEC §6: 50 rollouts at ~55 % give about ±14 points.
        let (lo, hi) = wilson_interval(27, 50, 1.96);
        assert!(((hi - lo) / 2.0 - 0.135).abs() < 0.01, "{lo} {hi}");
        assert_eq!(wilson_interval(0, 0, 1.96), (0.0, 1.0));
    }

    #[test]
    fn action_stats_by_hand() {
        let mut s = ActionStats::default();
        let a = |x: f32, g: f32| {
            let mut v = [x; 21];
            v[6] = g;
            v[13] = 1.0;
            v
        };
        s.count_chunk(None, &a(0.0, 0.0));
        s.count_chunk(Some(&a(0.0, 0.0)), &a(0.1, 0.0));
        s.count_chunk(Some(&a(0.0, 0.0)), &a(-0.3, 0.0));
        assert_eq!(s.chunks, 3);
        assert!((s.mean_chunk_jump_rad - 0.2).abs() < 1e-6 && (s.max_chunk_jump_rad - 0.3).abs() < 1e-6);
        s.count_grippers(&a(0.0, 0.05));
        s.count_grippers(&a(0.0, 0.5));
        assert_eq!(s.gripper_histogram, [[1, 0, 1, 0, 0], [0, 0, 0, 0, 2]], "1.0 falls in the top bin");
    }

    #[test]
    fn aggregation_by_variant() {
        let r = |variant: &str, seed, success, max_reward, gaze| EpisodeResult {
            variant: variant.parse().unwrap(),
            seed,
            success,
            max_reward,
            sum_reward: max_reward as u64 * 10,
            steps: 91,
            gaze_error: gaze,
            actions: None,
            physics_reset: false,
        };
        let results = vec![
            r("in-distribution", 1, true, 5, Some(0.1)),
            r("distractors", 1, false, 2, None),
            r("in-distribution", 2, false, 3, Some(0.3)),
            r("distractors", 2, false, 0, None),
        ];
        let a = aggregate(&results);
        assert_eq!(a.len(), 2);
        assert_eq!((a[0].variant.name(), a[0].episodes, a[0].successes), ("in-distribution", 2, 1));
        assert_eq!(a[0].success_rate, 0.5);
        assert_eq!(a[0].mean_max_reward, 4.0);
        assert_eq!(a[0].mean_sum_reward, 40.0);
        assert!((a[0].mean_gaze_error.unwrap() - 0.2).abs() < 1e-12);
        assert_eq!(a[1].successes, 0);
        assert_eq!(a[1].mean_max_reward, 1.0);
        assert_eq!(a[1].mean_gaze_error, None);
        assert_eq!((a[1].ci_low, (a[1].ci_high * 1e4).round() / 1e4), (0.0, 0.6576));
    }
}
