//! Loading a trained policy from whatever names one: a checkpoint folder, a run folder (its
//! latest checkpoint) or a weights file.

use crate::model::Policy;
use crate::run::{load_checkpoint, CheckpointInfo, TrainError, Weights};
use std::path::Path;
use tch::Device;

/// Loads the policy of a checkpoint folder, of a run folder's latest checkpoint, or of a
/// weights file ([`crate::weights_file`]; it holds one kind of weights, so `weights` is not
/// asked of it).
pub fn load_policy(
    path: &Path,
    weights: Weights,
    device: Device,
) -> Result<(Policy, CheckpointInfo), TrainError> {
    if crate::weights_file::is_weights_file(path) {
        let (policy, info) = crate::weights_file::load(path, device)?;
        return Ok((policy, info.checkpoint));
    }
    load_checkpoint(path, weights, device)
}
