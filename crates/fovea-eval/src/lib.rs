//! # fovea-eval
//!
//! Evaluation of policies on the simulated task (SPEC §6): rollouts in several environments
//! side by side, the policy called per rollout or batched across them ([`rollout`]), fixed published seed lists
//! ([`seeds`]), success rates with Wilson intervals ([`metrics`]), resumable and shardable evaluation folders
//! ([`evaluate`]) with LeRobot's `eval_info.json` ([`lerobot_info`]), a user's request resolved
//! into evaluation jobs ([`request`]), what produced an evaluation ([`provenance`]), rollout pictures ([`media`]), open-loop replay of
//! demonstrations ([`replay`]), pre-registered endpoints with Holm's correction ([`endpoints`]), the paper's report ([`report`]), the ablation grid from
//! collection to report ([`ablation`]), and the progress of all of it on a terminal ([`progress`]).
#![warn(missing_docs)]

pub mod ablation;
pub mod endpoints;
pub mod evaluate;
pub mod lerobot_info;
pub mod media;
pub mod metrics;
pub mod paired;
mod predict;
pub mod progress;
pub mod provenance;
pub mod replay;
pub mod report;
pub mod request;
pub mod rollout;
pub mod seeds;
