//! One network call on inputs read from a safetensors file and named as LeRobot names them,
//! from a given initial flow sample, with the outputs written to another: `fovea policy
//! predict`. Evaluation mode, no randomness but the given noise, so that any implementation of
//! the policy can be compared with fovea number for number (the original's among them).
//!
//! Inputs: `observation.images.CAMERA` (B, T, 3, H, W) float32 in [0, 1]; `observation.state`
//! (B, T, S) raw (the policy normalises); `noise` (B, K, A), the flow's sample at t = 0.
//! Outputs: `action` (B, K, A), unnormalised after the Euler steps; for gaze variants `gaze`
//! (B, T, 1, 2) in [−1, 1] of the evaluation's centre crop (the original's `pred_eyes`).

use crate::model::Policy;
use crate::run::TrainError;
use std::collections::BTreeMap;
use std::path::Path;
use tch::{Kind, Tensor};

/// The state input's name.
pub const STATE: &str = fovea_data::features::STATE;
/// The initial flow sample's name.
pub const NOISE: &str = "noise";
/// The action chunk's name.
pub const ACTION: &str = fovea_data::features::ACTION;
/// The predicted gaze's name.
pub const GAZE: &str = "gaze";

/// The image input's name for `camera`.
pub fn image_key(camera: &str) -> String {
    fovea_data::features::image(camera)
}

/// What one call predicts.
pub struct Prediction {
    /// (B, K, A) unnormalised actions.
    pub actions: Tensor,
    /// (B, T, 1, 2) gaze in the centre crop's frame (gaze variants).
    pub gaze: Option<Tensor>,
}

fn input_error(why: String) -> TrainError {
    TrainError::Config(format!("predict inputs: {why}"))
}

/// The prediction of `policy` for `inputs` (named as above; other names are refused).
pub fn predict(policy: &Policy, inputs: &BTreeMap<String, Tensor>) -> Result<Prediction, TrainError> {
    let c = &policy.config;
    if !c.variant.uses_images() {
        return Err(input_error(format!(
            "{} sees the environment state, which predict does not take",
            c.variant
        )));
    }
    let image = image_key(&c.camera);
    let known = [image.as_str(), STATE, NOISE];
    if let Some(other) = inputs.keys().find(|k| !known.contains(&k.as_str())) {
        return Err(input_error(format!("unknown tensor '{other}': give {}", known.join(", "))));
    }
    let get = |name: &str| inputs.get(name).ok_or_else(|| input_error(format!("no tensor '{name}'")));
    let (images, states, noise) = (get(&image)?, get(STATE)?, get(NOISE)?);
    let t = c.variant.history as i64;
    let (b, ti, ch, h, w) = images
        .size5()
        .map_err(|_| input_error(format!("{image} must be (B, T, 3, H, W), got {:?}", images.size())))?;
    let want = |name: &str, got: Vec<i64>, shape: Vec<i64>| {
        if got == shape {
            Ok(())
        } else {
            Err(input_error(format!("{name} has shape {got:?}, this policy needs {shape:?}")))
        }
    };
    want(&image, vec![b, ti, ch], vec![b, t, 3])?;
    want(STATE, states.size(), vec![b, t, c.state_dim])?;
    want(NOISE, noise.size(), vec![b, c.chunk, c.action_dim])?;
    let frames = images.to_kind(Kind::Float).reshape([b * t, 3, h, w]);
    let encoding = policy.encode_unit_frames(&frames)?;
    let action = policy.act_from_encoding(
        Some(&encoding),
        &states.to_kind(Kind::Float),
        None,
        &noise.to_kind(Kind::Float),
    );
    let gaze = encoding.gaze.map(|g| g.reshape([b, t, 1, 2]));
    Ok(Prediction { actions: action.actions, gaze })
}

/// [`predict`] from the file `inputs` to the file `out` (written atomically).
pub fn predict_file(policy: &Policy, inputs: &Path, out: &Path) -> Result<Prediction, TrainError> {
    let tensors = crate::tensor_file::read(inputs)?;
    let prediction = predict(policy, &tensors)?;
    let mut outputs = BTreeMap::from([(ACTION.to_string(), prediction.actions.shallow_clone())]);
    if let Some(g) = &prediction.gaze {
        outputs.insert(GAZE.to_string(), g.shallow_clone());
    }
    crate::tensor_file::write(out, &outputs)?;
    Ok(prediction)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Numerics, PolicyConfig, PolicyVariant};
    use crate::model::NormStats;
    use tch::Device;

    #[test]
    fn predict_equals_act_on_the_same_frames_and_noise() {
        for numerics in [Numerics::Fovea, Numerics::HumanVision] {
            tch::manual_seed(5);
            let config =
                PolicyConfig { numerics, ..PolicyConfig::tiny(PolicyVariant::parse("crop+2obs").unwrap()) };
            let policy =
                Policy::new(config.clone(), &NormStats::symmetric(&config, 2.0), Device::Cpu).unwrap();
            let (h, w) = config.image_size;
            let frames_u8 = Tensor::randint(256, [1, 2, h, w, 3], (Kind::Uint8, Device::Cpu));
            let states = Tensor::randn([1, 2, 21], (Kind::Float, Device::Cpu));
            let noise = Tensor::randn([1, 16, 21], (Kind::Float, Device::Cpu));
            let want = policy.act_from_noise(&frames_u8, &states, None, &noise);
            let inputs = BTreeMap::from([
                (image_key(&config.camera), frames_u8.permute([0, 1, 4, 2, 3]).to_kind(Kind::Float) / 255.0),
                (STATE.to_string(), states.shallow_clone()),
                (NOISE.to_string(), noise.shallow_clone()),
            ]);
            let got = predict(&policy, &inputs).unwrap();
            assert!(got.actions.allclose(&want.actions, 1e-5, 1e-5, false), "{numerics:?}");
            assert_eq!(got.gaze.as_ref().unwrap().size(), vec![1, 2, 1, 2]);
            // Bad inputs are named.
            let mut short = inputs;
            short.remove(NOISE);
            let e = predict(&policy, &short).err().expect("refused").to_string();
            assert!(e.contains("noise"), "{e}");
            short.insert(NOISE.into(), Tensor::zeros([1, 8, 21], (Kind::Float, Device::Cpu)));
            let e = predict(&policy, &short).err().expect("refused").to_string();
            assert!(e.contains("[1, 8, 21]") && e.contains("[1, 16, 21]"), "{e}");
        }
    }
}
