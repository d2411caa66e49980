//! # fovea-policy
//!
//! The gaze-guided flow-matching policy of SPEC §5 on libtorch (`tch`), on a GPU when there is
//! one and on the CPU otherwise.
//!
//! - [`config`]: the model's and trainer's settings, the presets (`paper`, `cpu`, `tiny`) and
//!   the six ablation variants.
//! - [`ops`]: the small pure tensor functions (spatial softmax, foveal crop, downsampling,
//!   time embedding, RMSNorm, rotary embedding, flow matching, min–max normalisation), each
//!   tested against a hand-worked case.
//! - [`resnet`], [`unet`], [`dit`]: the networks — ResNet18 (BatchNorm or GroupNorm), the gaze
//!   heatmap UNet, the AdaLN-Zero transformer block.
//! - [`error`]: the crate's error type, [`PolicyError`].
//! - [`model`]: the policy — observation encoder, denoiser, training loss, `act`.
//! - [`optim`]: AdamW, gradient clipping, cosine schedule, EMA, with saveable state.
//! - [`train`]: the training loop, run folders, checkpoints and exact resumption.
//! - [`request`]: one training request (variant, preset, overrides) resolved and run: what
//!   `fovea train` and the ablation grid share.
//! - [`memory`]: peak memory figures, and glibc kept from unmapping freed activations.
//! - [`machine`]: the CPU model a computation ran on (its kernels, so its last bits, depend on
//!   it).
//! - [`weights_file`]: a trained policy in one safetensors file (float16 or float32), for
//!   publishing; `fovea eval --checkpoint FILE` runs it.
//! - [`human_vision`]: weights interchange with the original implementation (its LeRobot
//!   `pretrained_model` folders): import and export.
//! - [`predict_io`]: one network call on LeRobot-named inputs from a file, given the initial
//!   noise: how implementations are compared number for number.
//! - [`tensor_file`]: plain safetensors files of named tensors.
//!
//! ## Shapes
//! `B` batch, `T` history, `C` channels, `H`/`W` image height and width, `A` action dim (21),
//! `K` action chunk (16). Gaze and crop centres are `(x, y)` in [−1, 1], x right, y down, on
//! the pixel-centre convention of `align_corners = false` (−1 is the left edge of the image).
#![warn(missing_docs)]

pub mod bench;
pub mod config;
pub mod dit;
pub mod error;
pub mod human_vision;
pub mod invariance;
pub mod load;
pub mod machine;
pub mod memory;
pub mod model;
pub mod ops;
pub mod optim;
pub mod pause;
pub mod predict_io;
pub mod request;
pub mod resnet;
pub mod run;
pub mod tensor_file;
pub mod train;
pub mod unet;
pub mod weights_file;

pub use config::{DenoiserHead, ImageInput, Numerics, PolicyConfig, PolicyVariant, TrainConfig};
pub use error::PolicyError;

/// The device a user names (`--device`): `auto` (CUDA when libtorch sees a GPU, else the
/// CPU), `cpu` or `cuda` (refused when no GPU is visible).
pub fn parse_device(name: &str) -> Result<tch::Device, PolicyError> {
    match name {
        "auto" => Ok(tch::Device::cuda_if_available()),
        "cpu" => Ok(tch::Device::Cpu),
        "cuda" if tch::Cuda::is_available() => Ok(tch::Device::Cuda(0)),
        "cuda" => Err(PolicyError::config(
            "--device cuda: no CUDA device is visible to libtorch (use --device cpu or auto)",
        )),
        other => Err(PolicyError::config(format!("unknown --device '{other}': use auto, cpu or cuda"))),
    }
}
pub use model::{Action, NormStats, Policy};
