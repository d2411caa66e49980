//! Open-loop replay of recorded actions: how far a policy that reproduced its demonstrations
//! exactly, without feedback, would get. At the recording rate every action is one 25 Hz tick
//! (a check of the dataset and the simulation's determinism); at the policy rate the actions
//! `offset, offset + 3, …` are executed one per env step, each target ramped over 3 ticks as
//! evaluation executes chunk actions. The difference measures what the 25 → 8.33 Hz
//! subsampling and the ramp cost, and offsets say whether labelling chunks later helps.

use crate::metrics::EpisodeResult;
use crate::rollout::RolloutError;
use fovea_data::features;
use fovea_data::reader::Dataset;
use fovea_sim::robot::ACTION_DIM;
use fovea_sim::{ControlRate, Env, EnvConfig, Task, TaskVariant};
use serde::Serialize;

/// What replaying a dataset's recorded actions at one control rate and offset did.
#[derive(Clone, Debug, Serialize)]
pub struct ReplayOutcome {
    /// The control rate the actions were executed at.
    #[serde(skip)]
    pub rate: ControlRate,
    /// The first recorded action executed (policy rate; 0 at the recording rate).
    pub offset: usize,
    /// Episodes replayed.
    pub episodes: usize,
    /// Of those, the successful.
    pub successes: usize,
    /// Mean highest reward stage.
    pub mean_max_reward: f64,
}

impl ReplayOutcome {
    /// The control rate, as the replay's lines name it.
    pub fn rate_name(&self) -> &'static str {
        match self.rate {
            ControlRate::Recording => "recording (25 Hz)",
            ControlRate::Policy => "policy (8.33 Hz)",
        }
    }
}

impl std::fmt::Display for ReplayOutcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:>18}  offset {}: {}/{} successes, mean highest stage {:.2}",
            self.rate_name(),
            self.offset,
            self.successes,
            self.episodes,
            self.mean_max_reward
        )
    }
}

/// Replays the first `episodes` episodes of `dataset` (recorded by fovea, with their seeds)
/// in `variant`: once at the recording rate, then at the policy rate from each of `offsets`.
/// The task is the dataset's ([`Task::before_it_was_recorded`] where it does not say).
pub fn replay_dataset(
    dataset: &Dataset,
    variant: TaskVariant,
    episodes: usize,
    offsets: &[usize],
) -> Result<Vec<ReplayOutcome>, RolloutError> {
    let task = dataset.task().unwrap_or_else(Task::before_it_was_recorded);
    let mut recorded = Vec::new();
    for record in dataset.episodes.iter().take(episodes) {
        let Some(seed) = record.seed else {
            return Err(RolloutError::Other(format!(
                "episode {} records no seed: only datasets recorded by fovea can be replayed",
                record.episode_index
            )));
        };
        let frames = dataset.read_vectors(record.episode_index)?;
        let actions = frames
            .iter()
            .enumerate()
            .map(|(i, f)| {
                let action = f
                    .vectors
                    .get(features::ACTION)
                    .and_then(|a| <[f32; ACTION_DIM]>::try_from(a.as_slice()).ok());
                action.ok_or_else(|| {
                    RolloutError::Other(format!(
                        "episode {} frame {i}: no {ACTION_DIM}-value {} (fovea dataset validate)",
                        record.episode_index,
                        features::ACTION
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        recorded.push((seed, actions));
    }
    let settings =
        std::iter::once((ControlRate::Recording, 0)).chain(offsets.iter().map(|&o| (ControlRate::Policy, o)));
    let (mut recording_env, mut policy_env) =
        (replay_env(task, ControlRate::Recording)?, replay_env(task, ControlRate::Policy)?);
    let mut outcomes = Vec::new();
    for (rate, offset) in settings {
        let env = match rate {
            ControlRate::Recording => &mut recording_env,
            ControlRate::Policy => &mut policy_env,
        };
        let (mut successes, mut stages) = (0, 0u64);
        for (seed, actions) in &recorded {
            let r = replay_open_loop(env, variant, *seed, actions, offset)?;
            successes += r.success as usize;
            stages += r.max_reward as u64;
        }
        let n = recorded.len();
        outcomes.push(ReplayOutcome {
            rate,
            offset,
            episodes: n,
            successes,
            mean_max_reward: stages as f64 / n.max(1) as f64,
        });
    }
    Ok(outcomes)
}

/// The recorded action indices executed at `rate`, one per env step: every one at the
/// recording rate; at the policy rate `offset, offset + ticks, …` below `len`.
pub fn replayed_indices(len: usize, rate: ControlRate, offset: usize) -> Vec<usize> {
    let stride = rate.ticks_per_step() as usize;
    let start = if rate == ControlRate::Recording { 0 } else { offset };
    (start..len).step_by(stride).collect()
}

/// An environment of `task` at `rate` without cameras, for [`replay_open_loop`] (one serves
/// every episode).
pub fn replay_env(task: Task, rate: ControlRate) -> Result<Env, RolloutError> {
    Ok(Env::new(EnvConfig { task, rate, ..EnvConfig::policy() }.with_cameras(vec![]))?)
}

/// Replays `actions` (one per recorded frame) from reset `seed` of `variant` in `env`, at the
/// env's control rate. After the last recorded action the target is held until the episode
/// ends (success or the task's time limit).
pub fn replay_open_loop(
    env: &mut Env,
    variant: TaskVariant,
    seed: u64,
    actions: &[[f32; ACTION_DIM]],
    offset: usize,
) -> Result<EpisodeResult, RolloutError> {
    env.reset(seed, variant)?;
    let indices = replayed_indices(actions.len(), env.config().rate, offset);
    let last = *actions
        .last()
        .ok_or_else(|| RolloutError::Other(format!("episode of seed {seed} has no actions")))?;
    let mut result = EpisodeResult {
        variant,
        seed,
        success: false,
        max_reward: 0,
        sum_reward: 0,
        steps: 0,
        gaze_error: None,
        actions: None,
        physics_reset: false,
    };
    let mut k = 0;
    loop {
        let action = indices.get(k).map_or(last, |&i| actions[i]);
        k += 1;
        let step = env.step(&action)?;
        result.max_reward = result.max_reward.max(step.reward);
        result.sum_reward += step.reward as u64;
        result.steps += 1;
        if step.done {
            result.physics_reset = step.physics_reset;
            result.success = step.success;
            return Ok(result);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replayed_indices_by_hand() {
        assert_eq!(replayed_indices(5, ControlRate::Recording, 2), vec![0, 1, 2, 3, 4], "offset ignored");
        assert_eq!(replayed_indices(10, ControlRate::Policy, 0), vec![0, 3, 6, 9]);
        assert_eq!(replayed_indices(10, ControlRate::Policy, 2), vec![2, 5, 8]);
        assert!(replayed_indices(2, ControlRate::Policy, 2).is_empty());
    }
}
