//! # fovea-eval
//!
//! Evaluation of policies on the simulated task (SPEC §6): rollouts in several environments
//! side by side with batched policy inference ([`rollout`]), fixed published seed lists
//! ([`seeds`]), success rates with Wilson intervals ([`metrics`]), resumable and shardable evaluation folders
//! ([`evaluate`]) with LeRobot's `eval_info.json` ([`lerobot_info`]), rollout pictures ([`media`]) and open-loop replay of demonstrations
//! ([`replay`]).
#![warn(missing_docs)]

pub mod evaluate;
pub mod lerobot_info;
pub mod media;
pub mod metrics;
pub mod paired;
pub mod replay;
pub mod report;
pub mod rollout;
pub mod seeds;
