//! The policy's and the trainer's configuration: serde structs with defaults and named
//! presets (`paper`: exactly SPEC §5; `cpu`: reduced so that a run learns on 2 cores; `tiny`:
//! for tests), and the six ablation variants of SPEC §5 as settings of their knobs.

use crate::error::PolicyError;
use serde::{Deserialize, Serialize};
use std::fmt;

/// What the image encoder sees (SPEC §5, "Ablation variants").
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ImageInput {
    /// The whole (training-cropped) image at full resolution.
    Full,
    /// A foveal patch at native resolution centred on the predicted gaze (the gaze branch).
    Fovea,
    /// The whole image resized down to the fovea's pixel count.
    Downscaled,
    /// No image: the simulator's `observation.environment_state` (object poses) in its place.
    /// Not a paper variant: the upper bound of the action path (`state+8obs`).
    State,
}

/// An ablation variant: the image input and the observation history.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct PolicyVariant {
    /// What the image encoder sees; [`ImageInput::Fovea`] is the paper's "crop".
    pub image: ImageInput,
    /// Observations in the history (1 or 8 in the paper).
    pub history: usize,
}

impl PolicyVariant {
    /// The six variants of the paper, in its order.
    pub const PAPER: [&'static str; 6] =
        ["1obs", "8obs", "crop+1obs", "crop+8obs", "downscaled+1obs", "downscaled+8obs"];

    /// Parses a paper name: `[crop+|downscaled+]Nobs`.
    pub fn parse(name: &str) -> Result<Self, PolicyError> {
        Self::parse_message(name).map_err(PolicyError::Config)
    }

    fn parse_message(name: &str) -> Result<Self, String> {
        let bad = || {
            format!(
                "unknown variant '{name}': use one of {} (any history N as `Nobs`; `state+Nobs` for the state-only bound)",
                Self::PAPER.join(", ")
            )
        };
        let (image, rest) = match name.split_once('+') {
            Some(("crop", rest)) => (ImageInput::Fovea, rest),
            Some(("downscaled", rest)) => (ImageInput::Downscaled, rest),
            Some(("state", rest)) => (ImageInput::State, rest),
            Some(_) => return Err(bad()),
            None => (ImageInput::Full, name),
        };
        let history: usize = rest.strip_suffix("obs").and_then(|n| n.parse().ok()).ok_or_else(bad)?;
        if history == 0 || history > 64 {
            return Err(format!("variant '{name}': the history must be 1..=64 observations"));
        }
        Ok(PolicyVariant { image, history })
    }

    /// True when the variant predicts gaze (and so needs gaze labels).
    pub fn uses_gaze(&self) -> bool {
        self.image == ImageInput::Fovea
    }

    /// True when the variant sees camera images (all but `state+Nobs`).
    pub fn uses_images(&self) -> bool {
        self.image != ImageInput::State
    }
}

impl std::str::FromStr for PolicyVariant {
    type Err = PolicyError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        PolicyVariant::parse(s)
    }
}

impl fmt::Display for PolicyVariant {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.image {
            ImageInput::Full => write!(f, "{}obs", self.history),
            ImageInput::Fovea => write!(f, "crop+{}obs", self.history),
            ImageInput::Downscaled => write!(f, "downscaled+{}obs", self.history),
            ImageInput::State => write!(f, "state+{}obs", self.history),
        }
    }
}

/// What follows the denoiser's last block.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DenoiserHead {
    /// The paper's (SPEC §5 "Output Linear 512→21"; the reference's `action_head` in
    /// human-vision's `flare/transformer.py`): one Linear from the last block's tokens to the
    /// actions, default initialisation, no final norm or modulation.
    #[default]
    Linear,
    /// DiT's final layer, fovea's first head: adaLN shift and scale (from the condition,
    /// zero-initialised) of the RMS-normalised tokens, then a zero-initialised Linear. The
    /// head of every checkpoint written before `head` was recorded (525 312 more parameters
    /// at the paper preset).
    FinalAdaln,
}

impl std::str::FromStr for DenoiserHead {
    type Err = PolicyError;
    fn from_str(s: &str) -> Result<Self, PolicyError> {
        Self::parse(s)
    }
}

impl std::str::FromStr for Numerics {
    type Err = PolicyError;
    fn from_str(s: &str) -> Result<Self, PolicyError> {
        Self::parse(s)
    }
}

impl DenoiserHead {
    /// The names [`DenoiserHead::parse`] reads.
    pub const NAMES: [&'static str; 2] = ["linear", "final-adaln"];

    /// `linear` or `final-adaln`.
    pub fn parse(text: &str) -> Result<Self, PolicyError> {
        Self::parse_message(text).map_err(PolicyError::Config)
    }

    fn parse_message(text: &str) -> Result<Self, String> {
        match text {
            "linear" => Ok(DenoiserHead::Linear),
            "final-adaln" => Ok(DenoiserHead::FinalAdaln),
            _ => Err(format!("unknown head '{text}': use linear (the paper's) or final-adaln")),
        }
    }
}

/// Whose arithmetic the model follows where fovea's and the original implementation's differ
/// (human-vision's `flare` policy; docs/research/original-flare-policy.md §4.3 lists each
/// difference). A recorded model choice, like [`DenoiserHead`]: configurations that do not
/// record it are fovea's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Numerics {
    /// fovea's own (every run of the CPU protocol): RMSNorm without a gain (ε 1e-6), erf GELU in
    /// the MLP, the same rotary frequencies in every head, the pixel-centre spatial-softmax
    /// grid, the foveal crop by `grid_sample`, the downscaled image by plain bilinear with a
    /// scaled centre, actions clamped to the training range.
    #[default]
    Fovea,
    /// The original's, for weights imported from it or exported to it: learned RMSNorm gains
    /// (ε 1e-5, +2·width per block), tanh GELU, rotary frequencies over the full width (each
    /// head its own band), the corner-aligned softmax grid, the crop by torchvision's
    /// `roi_align` (aligned = false, adaptive sampling), an antialiased downscale with a floor
    /// centre, ε 1e-8 in the normalisations, no clamp.
    HumanVision,
}

impl Numerics {
    /// The names [`Numerics::parse`] reads.
    pub const NAMES: [&'static str; 2] = ["fovea", "human-vision"];

    /// `fovea` or `human-vision`.
    pub fn parse(text: &str) -> Result<Self, PolicyError> {
        match text {
            "fovea" => Ok(Numerics::Fovea),
            "human-vision" => Ok(Numerics::HumanVision),
            _ => Err(PolicyError::Config(format!(
                "unknown numerics '{text}': use fovea (fovea's own) or human-vision (the original implementation's)"
            ))),
        }
    }

    /// True for [`Numerics::HumanVision`].
    pub fn is_human_vision(self) -> bool {
        self == Numerics::HumanVision
    }
}

fn legacy_head() -> DenoiserHead {
    DenoiserHead::FinalAdaln
}

fn legacy_time_scale() -> f64 {
    1000.0
}

/// The model's sizes (SPEC §5). Image sizes are `(height, width)` in pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct PolicyConfig {
    /// The preset this configuration started from (recorded; checked when resuming).
    pub preset: String,
    /// Ablation variant.
    pub variant: PolicyVariant,
    /// Dataset camera the policy sees.
    pub camera: String,
    /// Frames as stored for training (240×320 in the paper).
    pub image_size: (i64, i64),
    /// Random crop at training, centre crop at evaluation (228×304).
    pub train_crop: (i64, i64),
    /// The gaze UNet's input: the whole image downsampled (48×64).
    pub gaze_input: (i64, i64),
    /// The foveal patch at native resolution (48×64).
    pub fovea: (i64, i64),
    /// "Downscaled" variants: the whole image resized to this (53×71) then cropped to `fovea`.
    pub downscaled_resize: (i64, i64),
    /// Base width of the UNet's ResNet18 encoder (64 = ResNet18).
    pub unet_width: i64,
    /// UNet decoder channels, deepest first (256/128/64/32/16).
    pub unet_decoder: Vec<i64>,
    /// Base width of the image encoder's ResNet18 (64).
    pub encoder_width: i64,
    /// Image feature after the encoder's Linear (512).
    pub feature_dim: i64,
    /// Dropout after the image feature (0.1).
    pub feature_dropout: f64,
    /// Dropout after the state projection (0.3).
    pub state_dropout: f64,
    /// Joint state and action dimension (21).
    pub state_dim: i64,
    /// Length of `observation.environment_state` that `state+Nobs` variants see (set from the
    /// dataset; 0 for image variants).
    pub env_state_dim: i64,
    /// Action dimension (21).
    pub action_dim: i64,
    /// Actions per chunk (16).
    pub chunk: i64,
    /// Frames between observations of the history and between actions (3).
    pub frame_stride: usize,
    /// Frames from the newest observation to the chunk's first action label (0, the
    /// reference's; see `fovea_data::windows::WindowSpec::action_offset`).
    pub action_offset: usize,
    /// Transformer width (512), also the condition width.
    pub dit_width: i64,
    /// Transformer layers (6).
    pub dit_layers: i64,
    /// Attention heads (8).
    pub dit_heads: i64,
    /// MLP hidden width (2048).
    pub dit_mlp: i64,
    /// Sinusoidal time-embedding width (128).
    pub time_embedding: i64,
    /// The flow time t ∈ [0, 1] is multiplied by this before the sinusoidal embedding (1, the
    /// reference's raw t; fovea's first model used 1000, the range of a diffusion step
    /// index). Configurations that do not record it are that first model's.
    #[serde(default = "legacy_time_scale")]
    pub time_scale: f64,
    /// What follows the last block (the paper's Linear). Configurations that do not record it
    /// are fovea's first model's (`final-adaln`).
    #[serde(default = "legacy_head")]
    pub head: DenoiserHead,
    /// Whose arithmetic the model follows where fovea's and the original's differ (fovea's
    /// unless recorded otherwise).
    pub numerics: Numerics,
    /// Euler steps at sampling (6).
    pub flow_steps: usize,
    /// Weight of the gaze MSE in the loss (1.0).
    pub gaze_loss_weight: f64,
    /// Let the action loss's gradient reach the crop position (the reference's ROI-align
    /// cannot); off by default.
    pub crop_gradient: bool,
    /// When training batches share frames: run the gaze UNet once per distinct frame, so that
    /// its BatchNorm statistics count each frame once, instead of once per window slot as
    /// per-window encoding does (off: exactly per-window; on: the UNet's cost shared too).
    pub unet_batch_over_frames: bool,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self::paper(PolicyVariant { image: ImageInput::Fovea, history: 8 })
    }
}

/// Named presets.
pub const PRESETS: [&str; 3] = ["paper", "cpu", "tiny"];

impl PolicyConfig {
    /// Exactly the dimensions of SPEC §5 (≈55 M parameters for crop variants).
    pub fn paper(variant: PolicyVariant) -> Self {
        PolicyConfig {
            preset: "paper".into(),
            variant,
            camera: "zed_cam_left".into(),
            image_size: (240, 320),
            train_crop: (228, 304),
            gaze_input: (48, 64),
            fovea: (48, 64),
            downscaled_resize: (53, 71),
            unet_width: 64,
            unet_decoder: vec![256, 128, 64, 32, 16],
            encoder_width: 64,
            feature_dim: 512,
            feature_dropout: 0.1,
            state_dropout: 0.3,
            state_dim: 21,
            env_state_dim: 0,
            action_dim: 21,
            chunk: 16,
            frame_stride: 3,
            action_offset: 0,
            dit_width: 512,
            dit_layers: 6,
            dit_heads: 8,
            dit_mlp: 2048,
            time_embedding: 128,
            time_scale: 1.0,
            head: DenoiserHead::Linear,
            numerics: Numerics::Fovea,
            flow_steps: 6,
            gaze_loss_weight: 1.0,
            crop_gradient: false,
            unet_batch_over_frames: false,
        }
    }

    /// The shape that trains on a 2-core CPU (NOTES.md, "What the paper's model costs"):
    /// every image size halved (the fovea keeps the paper's *fraction* of the image, 1/5 of
    /// its height), the UNet's ResNet18 at base width 16 (decoder 64/32/16/8/8), the encoder's
    /// at 32 with a 256 feature, the transformer 256 wide × 4 layers × 4 heads (MLP 1024).
    /// Everything else (history, chunk, dropouts, flow, losses) as in the paper.
    pub fn cpu(variant: PolicyVariant) -> Self {
        PolicyConfig {
            preset: "cpu".into(),
            image_size: (120, 160),
            train_crop: (114, 152),
            gaze_input: (24, 32),
            fovea: (24, 32),
            downscaled_resize: (26, 35),
            unet_width: 16,
            unet_decoder: vec![64, 32, 16, 8, 8],
            encoder_width: 32,
            feature_dim: 256,
            dit_width: 256,
            dit_layers: 4,
            dit_heads: 4,
            dit_mlp: 1024,
            ..Self::paper(variant)
        }
    }

    /// A minute model for tests and smoke runs (seconds per hundred steps).
    pub fn tiny(variant: PolicyVariant) -> Self {
        PolicyConfig {
            preset: "tiny".into(),
            image_size: (48, 64),
            train_crop: (44, 60),
            gaze_input: (12, 16),
            fovea: (12, 16),
            downscaled_resize: (13, 18),
            unet_width: 8,
            unet_decoder: vec![32, 16, 8, 8, 8],
            encoder_width: 8,
            feature_dim: 32,
            dit_width: 32,
            dit_layers: 2,
            dit_heads: 2,
            dit_mlp: 64,
            time_embedding: 16,
            ..Self::paper(variant)
        }
    }

    /// The named preset for `variant`.
    pub fn preset(name: &str, variant: PolicyVariant) -> Result<Self, PolicyError> {
        Self::preset_message(name, variant).map_err(PolicyError::Config)
    }

    fn preset_message(name: &str, variant: PolicyVariant) -> Result<Self, String> {
        match name {
            "paper" => Ok(Self::paper(variant)),
            "cpu" => Ok(Self::cpu(variant)),
            "tiny" => Ok(Self::tiny(variant)),
            _ => Err(format!("unknown preset '{name}': use one of {}", PRESETS.join(", "))),
        }
    }

    /// Checks the sizes fit together; the message says what to change.
    pub fn validate(&self) -> Result<(), PolicyError> {
        self.validate_message().map_err(PolicyError::Config)
    }

    fn validate_message(&self) -> Result<(), String> {
        let (h, w) = self.image_size;
        let (ch, cw) = self.train_crop;
        if ch > h || cw > w || ch <= 0 || cw <= 0 {
            return Err(format!("train_crop {ch}×{cw} must fit inside image_size {h}×{w}"));
        }
        let (fh, fw) = self.fovea;
        let (dh, dw) = self.downscaled_resize;
        if fh > dh || fw > dw {
            return Err(format!("fovea {fh}×{fw} must fit inside downscaled_resize {dh}×{dw}"));
        }
        if self.unet_decoder.len() != 5 {
            return Err(format!("unet_decoder needs 5 channel counts, got {:?}", self.unet_decoder));
        }
        if self.dit_width % self.dit_heads != 0 || (self.dit_width / self.dit_heads) % 2 != 0 {
            return Err(format!(
                "dit_width {} must split into {} heads of even width (rotary embedding)",
                self.dit_width, self.dit_heads
            ));
        }
        if self.encoder_width < 1
            || self.unet_width < 1
            || (self.encoder_width >= 16 && self.encoder_width % 16 != 0)
        {
            return Err(format!(
                "encoder_width {} and unet_width {} must be positive, encoder_width below 16 or a multiple of 16 (GroupNorm of channels/16 groups)",
                self.encoder_width, self.unet_width
            ));
        }
        if (self.variant.image == ImageInput::State) != (self.env_state_dim > 0) {
            return Err(format!(
                "variant {} with env_state_dim {}: state+Nobs variants need the dataset's environment_state length, image variants 0",
                self.variant, self.env_state_dim
            ));
        }
        if !(self.time_scale.is_finite() && self.time_scale > 0.0) {
            return Err(format!(
                "time_scale {} must be a positive number (1: the reference's raw t)",
                self.time_scale
            ));
        }
        if self.numerics.is_human_vision() && self.crop_gradient {
            return Err("crop_gradient with human-vision numerics: the original's roi_align passes no gradient to the crop position".into());
        }
        if self.flow_steps == 0 {
            return Err("flow_steps must be at least 1".into());
        }
        Ok(())
    }

    /// The size of the image the encoder sees.
    pub fn encoder_input(&self) -> (i64, i64) {
        match self.variant.image {
            ImageInput::Full => self.train_crop,
            ImageInput::Fovea | ImageInput::Downscaled => self.fovea,
            ImageInput::State => (0, 0),
        }
    }
}

/// The optimiser, schedule and loop (SPEC §5, "Training").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Optimiser steps.
    pub steps: u64,
    /// Windows per batch (64).
    pub batch_size: usize,
    /// Peak learning rate (1e-4).
    pub lr: f64,
    /// Linear warm-up steps before the cosine decay (500).
    pub warmup_steps: u64,
    /// AdamW β₁ (0.95).
    pub beta1: f64,
    /// AdamW β₂ (0.999).
    pub beta2: f64,
    /// AdamW ε (1e-8).
    pub eps: f64,
    /// Decoupled weight decay (1e-6).
    pub weight_decay: f64,
    /// Global gradient-norm clip (1.0).
    pub grad_clip: f64,
    /// EMA decay of the weights (0.99, the follow-up's; the EMA is what evaluation uses).
    pub ema_decay: f64,
    /// Leave padded actions (past the episode's end) out of the flow loss. The reference
    /// trains on them (copies of the last action); off by default.
    pub mask_padded_actions: bool,
    /// Save a checkpoint every this many steps (and at the end).
    pub checkpoint_every: u64,
    /// Append a metrics line every this many steps.
    pub log_every: u64,
    /// Seed of everything random in training (sampling, crops, noise, dropout, init).
    pub seed: u64,
    /// Windows per strip: a batch is `batch_size / strip_length` strips of consecutive
    /// windows of one episode, `frame_stride` frames apart, so that history windows share
    /// frames and each distinct frame is encoded once (1: independent windows, the
    /// reference's sampling).
    pub strip_length: usize,
    /// Fraction of the episodes (the last ones) held out for the validation loss (0: none).
    pub validation_fraction: f64,
    /// Compute the validation loss every this many steps (at logged steps).
    pub validate_every: u64,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            steps: 100_000,
            batch_size: 64,
            lr: 1e-4,
            warmup_steps: 500,
            beta1: 0.95,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 1e-6,
            grad_clip: 1.0,
            ema_decay: 0.99,
            mask_padded_actions: false,
            checkpoint_every: 10_000,
            log_every: 50,
            seed: 0,
            strip_length: 1,
            validation_fraction: 0.0,
            validate_every: 1_000,
        }
    }
}

impl TrainConfig {
    /// The trainer of a preset: `paper` as SPEC §5; `cpu` batch 16, 20 k steps; `tiny` batch
    /// 8, 200 steps.
    pub fn preset(name: &str) -> Result<Self, PolicyError> {
        Self::preset_message(name).map_err(PolicyError::Config)
    }

    fn preset_message(name: &str) -> Result<Self, String> {
        match name {
            "paper" => Ok(Self::default()),
            "cpu" => {
                Ok(TrainConfig { steps: 20_000, batch_size: 16, checkpoint_every: 2_000, ..Self::default() })
            }
            "tiny" => Ok(TrainConfig {
                steps: 200,
                batch_size: 8,
                warmup_steps: 10,
                checkpoint_every: 100,
                log_every: 10,
                ..Self::default()
            }),
            _ => Err(format!("unknown preset '{name}': use one of {}", PRESETS.join(", "))),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_variant_names_round_trip() {
        for name in PolicyVariant::PAPER {
            assert_eq!(PolicyVariant::parse(name).unwrap().to_string(), name);
        }
        assert_eq!(
            PolicyVariant::parse("crop+8obs").unwrap(),
            PolicyVariant { image: ImageInput::Fovea, history: 8 }
        );
        assert_eq!(PolicyVariant::parse("state+8obs").unwrap().to_string(), "state+8obs");
        assert!(!PolicyVariant::parse("state+1obs").unwrap().uses_images());
        let no_dim = PolicyConfig::cpu(PolicyVariant::parse("state+8obs").unwrap());
        assert!(no_dim.validate().unwrap_err().to_string().contains("environment_state"));
        PolicyConfig { env_state_dim: 10, ..no_dim }.validate().unwrap();
        for bad in ["crop8obs", "crop+obs", "zoom+1obs", "0obs", "crop+8"] {
            assert!(PolicyVariant::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn presets_are_valid_and_serde_fills_defaults() {
        for p in PRESETS {
            for v in PolicyVariant::PAPER {
                PolicyConfig::preset(p, PolicyVariant::parse(v).unwrap()).unwrap().validate().unwrap();
            }
            TrainConfig::preset(p).unwrap();
        }
        let c: PolicyConfig = serde_json::from_str(r#"{"dit_layers": 2}"#).unwrap();
        assert_eq!(c.dit_layers, 2);
        assert_eq!(c.dit_width, 512);
        // A configuration written before the head was recorded is fovea's first model.
        assert_eq!((c.head, c.time_scale), (DenoiserHead::FinalAdaln, 1000.0));
        let paper = PolicyConfig::default();
        assert_eq!((paper.head, paper.time_scale), (DenoiserHead::Linear, 1.0));
        let round: PolicyConfig = serde_json::from_str(&serde_json::to_string(&paper).unwrap()).unwrap();
        assert_eq!(round, paper);
        assert_eq!(DenoiserHead::parse("final-adaln").unwrap(), DenoiserHead::FinalAdaln);
        assert!(DenoiserHead::parse("adaln").unwrap_err().to_string().contains("linear"));
        // Numerics: fovea's unless recorded.
        assert_eq!(c.numerics, Numerics::Fovea);
        assert_eq!(Numerics::parse("human-vision").unwrap(), Numerics::HumanVision);
        assert!(Numerics::parse("original").unwrap_err().to_string().contains("human-vision"));
        let hv: PolicyConfig = serde_json::from_str(r#"{"numerics": "human-vision"}"#).unwrap();
        assert!(hv.numerics.is_human_vision());
        let no_gradient = PolicyConfig { crop_gradient: true, ..hv };
        assert!(no_gradient.validate().unwrap_err().to_string().contains("roi_align"));
        let bad = PolicyConfig { train_crop: (300, 304), ..PolicyConfig::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("train_crop"));
    }
}
