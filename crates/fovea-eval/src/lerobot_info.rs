//! LeRobot's `eval_info.json` (what `lerobot/scripts/eval.py` writes): the per-episode list
//! (`episode_ix`, `sum_reward`, `max_reward`, `success`, `seed`) and the aggregates
//! (`avg_sum_reward`, `avg_max_reward`, `pc_success`), overall and per task variant, so that
//! tools reading LeRobot evaluations read fovea's.
//!
//! Differences, on purpose: each episode also names its `task_variant`; `n_episodes` is
//! added to every aggregate; LeRobot's wall-clock fields (`eval_s`, `eval_ep_s`) are left out
//! so that the file is a pure function of `episodes.jsonl` (a resumed or a merged sharded
//! evaluation writes the same file as one uninterrupted run).

use crate::metrics::{variant_order, EpisodeResult};
use serde::{Deserialize, Serialize};

/// One rollout, as LeRobot lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeRobotEpisode {
    /// Index in the file's order (task variant by task variant, seeds in list order).
    pub episode_ix: usize,
    /// Sum of the per-step rewards.
    pub sum_reward: f64,
    /// Highest reward stage reached.
    pub max_reward: f64,
    /// Reward 5 reached.
    pub success: bool,
    /// Reset seed.
    pub seed: u64,
    /// Task variant (fovea's addition).
    pub task_variant: String,
}

/// LeRobot's `aggregated` block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeRobotAggregated {
    /// Mean of the reward sums.
    pub avg_sum_reward: f64,
    /// Mean of the highest reward stage.
    pub avg_max_reward: f64,
    /// Success rate in percent.
    pub pc_success: f64,
    /// Episodes aggregated (fovea's addition).
    pub n_episodes: usize,
}

/// The aggregates of one task variant.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeRobotTaskVariant {
    /// Task variant.
    pub task_variant: String,
    /// Its aggregates.
    pub aggregated: LeRobotAggregated,
}

/// `eval_info.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LeRobotEvalInfo {
    /// Every rollout.
    pub per_episode: Vec<LeRobotEpisode>,
    /// Over all rollouts.
    pub aggregated: LeRobotAggregated,
    /// Per task variant, in evaluation order.
    pub per_task_variant: Vec<LeRobotTaskVariant>,
    /// The rollout videos, relative to the evaluation folder (LeRobot's key; absent when
    /// none were made).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub video_paths: Vec<String>,
}

fn aggregated(episodes: &[&LeRobotEpisode]) -> LeRobotAggregated {
    let n = episodes.len();
    let mean = |f: &dyn Fn(&LeRobotEpisode) -> f64| {
        if n == 0 {
            0.0
        } else {
            episodes.iter().map(|e| f(e)).sum::<f64>() / n as f64
        }
    };
    LeRobotAggregated {
        avg_sum_reward: mean(&|e| e.sum_reward),
        avg_max_reward: mean(&|e| e.max_reward),
        pc_success: 100.0 * mean(&|e| e.success as u8 as f64),
        n_episodes: n,
    }
}

/// LeRobot's evaluation record of `results` and the `video_paths` made of them: task
/// variants in the order they first appear, within each the seeds ascending (the published
/// lists and seed ranges are ascending).
pub fn lerobot_eval_info(results: &[EpisodeResult], video_paths: Vec<String>) -> LeRobotEvalInfo {
    let mut per_episode = Vec::with_capacity(results.len());
    for variant in variant_order(results) {
        let mut of_variant: Vec<&EpisodeResult> = results.iter().filter(|r| r.variant == variant).collect();
        of_variant.sort_by_key(|r| r.seed);
        per_episode.extend(of_variant.into_iter().map(|r| LeRobotEpisode {
            episode_ix: 0,
            sum_reward: r.sum_reward as f64,
            max_reward: r.max_reward as f64,
            success: r.success,
            seed: r.seed,
            task_variant: r.variant.name().to_string(),
        }));
    }
    for (i, e) in per_episode.iter_mut().enumerate() {
        e.episode_ix = i;
    }
    let per_task_variant = variant_order(results)
        .into_iter()
        .map(|v| LeRobotTaskVariant {
            task_variant: v.to_string(),
            aggregated: aggregated(
                &per_episode.iter().filter(|e| e.task_variant == v.name()).collect::<Vec<_>>(),
            ),
        })
        .collect();
    LeRobotEvalInfo {
        aggregated: aggregated(&per_episode.iter().collect::<Vec<_>>()),
        per_episode,
        per_task_variant,
        video_paths,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lerobot_info_by_hand() {
        let r = |variant: &str, seed, success, max_reward: u8, sum_reward| EpisodeResult {
            variant: variant.parse().unwrap(),
            seed,
            success,
            max_reward,
            sum_reward,
            steps: 91,
            gaze_error: None,
            actions: None,
            physics_reset: false,
        };
        // Completion order, not seed order, as parallel environments finish.
        let results = vec![
            r("in-distribution", 11, false, 3, 100),
            r("distractors", 20, true, 5, 300),
            r("in-distribution", 10, true, 5, 200),
        ];
        let info = lerobot_eval_info(&results, vec![]);
        let order: Vec<(usize, u64, &str)> =
            info.per_episode.iter().map(|e| (e.episode_ix, e.seed, e.task_variant.as_str())).collect();
        assert_eq!(
            order,
            vec![(0, 10, "in-distribution"), (1, 11, "in-distribution"), (2, 20, "distractors")]
        );
        // Overall: sums 600/3, max 13/3, 2 of 3 successes.
        assert_eq!(info.aggregated.avg_sum_reward, 200.0);
        assert!((info.aggregated.avg_max_reward - 13.0 / 3.0).abs() < 1e-12);
        assert!((info.aggregated.pc_success - 200.0 / 3.0).abs() < 1e-12);
        assert_eq!(info.aggregated.n_episodes, 3);
        let in_dist = &info.per_task_variant[0];
        assert_eq!(in_dist.task_variant, "in-distribution");
        assert_eq!(
            in_dist.aggregated,
            LeRobotAggregated { avg_sum_reward: 150.0, avg_max_reward: 4.0, pc_success: 50.0, n_episodes: 2 }
        );
        assert_eq!(info.per_task_variant[1].aggregated.pc_success, 100.0);
        // The keys LeRobot's readers look up.
        let json = serde_json::to_value(&info).unwrap();
        for key in ["avg_sum_reward", "avg_max_reward", "pc_success"] {
            assert!(json["aggregated"][key].is_number(), "{key}");
        }
        for key in ["episode_ix", "sum_reward", "max_reward", "success", "seed"] {
            assert!(!json["per_episode"][0][key].is_null(), "{key}");
        }
        assert!(json.get("video_paths").is_none(), "no videos, no key");
        let with = lerobot_eval_info(&results, vec!["media/distractors-20.mp4".into()]);
        assert_eq!(serde_json::to_value(&with).unwrap()["video_paths"][0], "media/distractors-20.mp4");
    }
}
