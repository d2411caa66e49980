//! Open-loop replay of recorded actions: how far a policy that reproduced its demonstrations
//! exactly, without feedback, would get. At the recording rate every action is one 25 Hz tick
//! (a check of the dataset and the simulation's determinism); at the policy rate the actions
//! `offset, offset + 3, …` are executed one per env step, each target ramped over 3 ticks as
//! evaluation executes chunk actions. The difference measures what the 25 → 8.33 Hz
//! subsampling and the ramp cost, and offsets say whether labelling chunks later helps.

use crate::metrics::EpisodeResult;
use crate::rollout::RolloutError;
use fovea_sim::robot::ACTION_DIM;
use fovea_sim::{ControlRate, Env, EnvConfig, Task, TaskVariant};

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
