//! The gaze-guided flow-matching policy of SPEC §5, read top to bottom:
//!
//! ```text
//! image (B,T,H,W,3) u8 ──crop 228×304 (random at training, centre at evaluation)──ImageNet norm──┐
//!   Fovea:      resize 48×64 → UNet → heatmap → spatial softmax → gaze ─┐                          │
//!               crop 48×64 at native resolution around the gaze ◄───────┘◄──────────────────────────┤
//!   Full:       the whole 228×304 image ◄───────────────────────────────────────────────────────────┤
//!   Downscaled: the whole image resized to 53×71, cropped to 48×64 ◄────────────────────────────────┘
//!   → ResNet18 (GroupNorm) → avg pool → Linear → GELU → Dropout (→ ‖ gaze)           (B,T,F)
//!   State (not the paper's): environment_state (B,T,E) → min–max → Linear → GELU → Dropout
//! state (B,T,21) → min–max → Linear → GELU → Dropout                                 (B,T,21)
//! concat, flatten over T → Linear → condition                                          (B,D)
//! noisy actions (B,16,21) → Linear → 6 × AdaLN-Zero DiT block (time emb + condition) → (B,16,21)
//! ```
//!
//! Where fovea's arithmetic and the original implementation's differ, the policy follows one
//! or the other ([`crate::config::Numerics`]; the original's for weights imported from it,
//! [`crate::human_vision`]).
//!
//! The normalisation statistics live in the var store as non-trainable tensors, so the weights
//! file alone is a complete policy. In training, a batch stores each distinct frame once and
//! indexes it into the windows ([`BatchTensors::frame_index`]): the image branch encodes each
//! frame once.

use crate::config::{DenoiserHead, ImageInput, PolicyConfig};
use crate::dit::{DitBlock, DitBlockConfig};
use crate::error::PolicyError;
use crate::ops::{
    crop_at, euler_sample, flow_point, flow_target, normalize_min_max, normalize_min_max_lerobot, resize,
    resize_antialiased, rms_norm, roi_align_crop, sinusoidal_embedding, spatial_softmax,
    spatial_softmax_corners, unnormalize_min_max,
};
use crate::resnet::{Norm, ResNet18};
use crate::unet::GazeUnet;
use tch::nn::{self, Module};
use tch::{Device, Kind, Tensor};

/// ImageNet channel means and standard deviations (images in [0, 1]).
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// See [`IMAGENET_MEAN`].
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// Per-component minimum and maximum of state and action (dataset statistics).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NormStats {
    /// `observation.state` minimum, 21 values.
    pub state_min: Vec<f32>,
    /// `observation.state` maximum.
    pub state_max: Vec<f32>,
    /// `action` minimum.
    pub action_min: Vec<f32>,
    /// `action` maximum.
    pub action_max: Vec<f32>,
    /// `observation.environment_state` minimum (`state+Nobs` variants; empty otherwise).
    pub env_state_min: Vec<f32>,
    /// `observation.environment_state` maximum.
    pub env_state_max: Vec<f32>,
}

impl NormStats {
    /// Every state, action and environment-state value of `config` in [−bound, bound]: the
    /// statistics of synthetic data and probe inputs.
    pub fn symmetric(config: &crate::PolicyConfig, bound: f32) -> NormStats {
        let range = |n: i64| (vec![-bound; n as usize], vec![bound; n as usize]);
        let ((state_min, state_max), (action_min, action_max), (env_state_min, env_state_max)) =
            (range(config.state_dim), range(config.action_dim), range(config.env_state_dim));
        NormStats { state_min, state_max, action_min, action_max, env_state_min, env_state_max }
    }
}

/// Where the training crop of a batch starts: `(top, left)` pixels; `None` is the centre crop.
pub type CropOffset = Option<(i64, i64)>;

/// A batch as tensors, on the policy's device. Each distinct frame is stored (and encoded)
/// once; `frame_index` says which frame each window slot observes.
pub struct BatchTensors {
    /// (U, H, W, 3) uint8 distinct frames.
    pub frames: Tensor,
    /// (B, T) int64 index into `frames`.
    pub frame_index: Tensor,
    /// (B, T, S) raw joint states.
    pub states: Tensor,
    /// (B, T, E) raw environment states (E = 0 unless the variant sees them).
    pub env_states: Tensor,
    /// (B, T, 2) gaze labels in [−1, 1] of the whole image (`None`: the data records none).
    pub gaze: Option<Tensor>,
    /// (B, K, A) raw actions.
    pub actions: Tensor,
    /// (B, K) true where the action is padding.
    pub action_pad: Tensor,
}

impl BatchTensors {
    /// The windows' images, each slot's frame copied out: (B, T, H, W, 3) uint8.
    pub fn window_images(&self) -> Tensor {
        let (b, t) = (self.frame_index.size()[0], self.frame_index.size()[1]);
        let (_, h, w, _) = self.frames.size4().expect("frames are (U, H, W, 3)");
        self.frames.index_select(0, &self.frame_index.view([-1])).view([b, t, h, w, 3])
    }
}

/// The loss terms of one batch.
pub struct Losses {
    /// Flow-matching MSE.
    pub flow: Tensor,
    /// Gaze MSE (zero for variants without gaze).
    pub gaze: Tensor,
    /// flow + weight · gaze.
    pub total: Tensor,
}

/// What [`Policy::act`] returns.
pub struct Action {
    /// (B, K, A) unnormalised action chunk.
    pub actions: Tensor,
    /// (B, T, 2) predicted gaze in [−1, 1] of the *whole* input image (Fovea variants).
    pub gaze: Option<Tensor>,
    /// (B, T, h, w) heatmap probabilities (softmax of the logits) of the gaze UNet.
    pub heatmap: Option<Tensor>,
    /// (B, T, 3, fh, fw) the foveal crops the encoder saw, ImageNet-normalised.
    pub crops: Option<Tensor>,
}

/// The image branch's output (gaze UNet, crop, encoder) for each of a set of frames or
/// window slots, one row each: what inference caches per frame so that a rollout encodes each
/// new observation once ([`Policy::encode_frames`], [`Policy::act_from_encoding`]).
#[derive(Debug)]
pub struct FrameEncoding {
    /// (S, F) image features (before dropout).
    pub features: Tensor,
    /// (S, 2) predicted gaze in the training-crop frame.
    pub gaze: Option<Tensor>,
    /// (S, 1, h, w) heatmap logits.
    pub heatmap: Option<Tensor>,
    /// (S, 3, fh, fw) crops.
    pub crops: Option<Tensor>,
}

impl FrameEncoding {
    /// The rows `index` (int64, any length, repeats allowed), in that order.
    pub fn select(&self, index: &Tensor) -> FrameEncoding {
        let pick = |t: &Tensor| t.index_select(0, &index.to_device(t.device()));
        FrameEncoding {
            features: pick(&self.features),
            gaze: self.gaze.as_ref().map(pick),
            heatmap: self.heatmap.as_ref().map(pick),
            crops: self.crops.as_ref().map(pick),
        }
    }

    /// The rows of `parts`, one after another (all of one policy).
    pub fn cat(parts: &[&FrameEncoding]) -> FrameEncoding {
        let join = |f: &dyn Fn(&FrameEncoding) -> Option<&Tensor>| {
            let ts: Option<Vec<&Tensor>> = parts.iter().map(|p| f(p)).collect();
            ts.map(|ts| Tensor::cat(&ts, 0))
        };
        FrameEncoding {
            features: join(&|p| Some(&p.features)).expect("features"),
            gaze: join(&|p| p.gaze.as_ref()),
            heatmap: join(&|p| p.heatmap.as_ref()),
            crops: join(&|p| p.crops.as_ref()),
        }
    }

    /// Rows.
    pub fn len(&self) -> i64 {
        self.features.size()[0]
    }

    /// No rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// For each distinct frame `0..U` of `frame_index` (S values, every frame used), the first slot
/// that observes it: (U) int64.
fn first_slots(frame_index: &Tensor) -> Tensor {
    let index: Vec<i64> = Vec::try_from(frame_index.to_device(Device::Cpu).view([-1])).expect("int64 index");
    let frames = index.iter().max().map_or(0, |m| m + 1) as usize;
    let mut first = vec![-1i64; frames];
    for (slot, &f) in index.iter().enumerate().rev() {
        first[f as usize] = slot as i64;
    }
    debug_assert!(first.iter().all(|&s| s >= 0), "every frame is observed by a slot");
    Tensor::from_slice(&first).to_device(frame_index.device())
}

/// The policy: its configuration, its parameters and the layers built on them.
pub struct Policy {
    /// Sizes and variant.
    pub config: PolicyConfig,
    /// All parameters and buffers (normalisation statistics included).
    pub vs: nn::VarStore,
    gaze_net: Option<GazeUnet>,
    /// The image encoder and its feature layer (none for `state+Nobs`).
    encoder: Option<(ResNet18, nn::Linear)>,
    /// `state+Nobs`: the environment state's projection, in the image feature's place.
    env_state_proj: Option<nn::Linear>,
    state_proj: nn::Linear,
    cond_proj: nn::Linear,
    time_fc1: nn::Linear,
    time_fc2: nn::Linear,
    action_in: nn::Linear,
    blocks: Vec<DitBlock>,
    /// `final-adaln` head only: shift and scale of the last tokens from the condition.
    final_modulation: Option<nn::Linear>,
    action_out: nn::Linear,
    state_min: Tensor,
    state_max: Tensor,
    action_min: Tensor,
    action_max: Tensor,
    /// (min, max) of the environment state (`state+Nobs`).
    env_state_range: Option<(Tensor, Tensor)>,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy")
            .field("variant", &self.config.variant.to_string())
            .field("preset", &self.config.preset)
            .field("parameters", &self.parameter_count())
            .field("device", &self.device())
            .finish()
    }
}

fn zero_linear(vs: nn::Path, cin: i64, cout: i64) -> nn::Linear {
    let zero =
        nn::LinearConfig { ws_init: nn::Init::Const(0.0), bs_init: Some(nn::Init::Const(0.0)), bias: true };
    nn::linear(vs, cin, cout, zero)
}

impl Policy {
    /// A freshly initialised policy on `device` (initialisation from the global torch seed).
    pub fn new(config: PolicyConfig, stats: &NormStats, device: Device) -> Result<Self, PolicyError> {
        config.validate()?;
        let s = config.state_dim as usize;
        let a = config.action_dim as usize;
        let e = config.env_state_dim as usize;
        for (name, v, n) in [
            ("state_min", &stats.state_min, s),
            ("state_max", &stats.state_max, s),
            ("action_min", &stats.action_min, a),
            ("action_max", &stats.action_max, a),
            ("env_state_min", &stats.env_state_min, e),
            ("env_state_max", &stats.env_state_max, e),
        ] {
            if v.len() != n {
                return Err(PolicyError::config(format!(
                    "normalisation {name} has {} values, the policy needs {n}",
                    v.len()
                )));
            }
            if v.iter().any(|x| !x.is_finite()) {
                return Err(PolicyError::config(format!(
                    "normalisation {name} is not finite: recompute the dataset's stats"
                )));
            }
        }
        let vs = nn::VarStore::new(device);
        let root = vs.root();
        let c = &config;
        let gaze_net =
            c.variant.uses_gaze().then(|| GazeUnet::new(&root / "gaze_unet", c.unet_width, &c.unet_decoder));
        let encoder = c.variant.uses_images().then(|| {
            let net = ResNet18::new(&root / "encoder", Norm::Group, c.encoder_width);
            let feature =
                nn::linear(&root / "feature", net.out_channels(), c.feature_dim, Default::default());
            (net, feature)
        });
        let env_state_proj = (!c.variant.uses_images()).then(|| {
            nn::linear(&root / "env_state_proj", c.env_state_dim, c.env_state_dim, Default::default())
        });
        let gaze_feats = if c.variant.uses_gaze() { 2 } else { 0 };
        let per_step =
            if c.variant.uses_images() { c.feature_dim } else { c.env_state_dim } + gaze_feats + c.state_dim;
        let d = c.dit_width;
        let block_cfg =
            DitBlockConfig { width: d, heads: c.dit_heads, mlp_width: c.dit_mlp, numerics: c.numerics };
        let norm = &root / "normalizer";
        let buffer = |name: &str, v: &[f32]| norm.add(name, Tensor::from_slice(v).to_device(device), false);
        let p = Policy {
            gaze_net,
            encoder,
            env_state_proj,
            state_proj: nn::linear(&root / "state_proj", c.state_dim, c.state_dim, Default::default()),
            cond_proj: nn::linear(
                &root / "cond_proj",
                per_step * c.variant.history as i64,
                d,
                Default::default(),
            ),
            time_fc1: nn::linear(&root / "time_fc1", c.time_embedding, d, Default::default()),
            time_fc2: nn::linear(&root / "time_fc2", d, d, Default::default()),
            action_in: nn::linear(&root / "action_in", c.action_dim, d, Default::default()),
            blocks: (0..c.dit_layers).map(|i| DitBlock::new(&root / "blocks" / i, block_cfg)).collect(),
            final_modulation: (c.head == DenoiserHead::FinalAdaln)
                .then(|| zero_linear(&root / "final_modulation", d, 2 * d)),
            action_out: match c.head {
                DenoiserHead::FinalAdaln => zero_linear(&root / "action_out", d, c.action_dim),
                DenoiserHead::Linear => nn::linear(&root / "action_out", d, c.action_dim, Default::default()),
            },
            state_min: buffer("state_min", &stats.state_min),
            state_max: buffer("state_max", &stats.state_max),
            action_min: buffer("action_min", &stats.action_min),
            action_max: buffer("action_max", &stats.action_max),
            env_state_range: (e > 0).then(|| {
                (buffer("env_state_min", &stats.env_state_min), buffer("env_state_max", &stats.env_state_max))
            }),
            config,
            vs,
        };
        Ok(p)
    }

    /// A copy with its own tensors, for another thread (tch's tensors may move between
    /// threads but not be shared by them). Its initialisation draws from the global torch
    /// generator before the weights are copied over.
    pub fn duplicate(&self) -> Result<Policy, PolicyError> {
        let mut copy = Policy::new(self.config.clone(), &self.norm_stats(), self.device())?;
        copy.vs
            .copy(&self.vs)
            .map_err(|e| PolicyError::config(format!("copying the policy's weights: {e}")))?;
        Ok(copy)
    }

    /// Trainable parameters.
    pub fn parameter_count(&self) -> i64 {
        self.vs.trainable_variables().iter().map(|t| t.numel() as i64).sum()
    }

    /// Trainable parameters per module, in data-flow order, every module listed (0 where the
    /// variant lacks it). The counts add up to [`Policy::parameter_count`].
    pub fn parameter_breakdown(&self) -> Vec<(&'static str, i64)> {
        // Module → the top-level variable paths it owns.
        const MODULES: [(&str, &[&str]); 9] = [
            ("gaze UNet", &["gaze_unet"]),
            ("image encoder", &["encoder", "feature"]),
            ("environment-state projection", &["env_state_proj"]),
            ("state MLP", &["state_proj"]),
            ("condition projection", &["cond_proj"]),
            ("time embedding", &["time_fc1", "time_fc2"]),
            ("action input", &["action_in"]),
            ("DiT blocks", &["blocks"]),
            ("head", &["final_modulation", "action_out"]),
        ];
        let variables = self.vs.variables();
        let mut counts = vec![0i64; MODULES.len()];
        for (name, tensor) in &variables {
            if !tensor.requires_grad() {
                continue; // buffers: the normalisation statistics
            }
            let top = name.split('.').next().unwrap_or_default();
            let module = MODULES
                .iter()
                .position(|(_, paths)| paths.contains(&top))
                .unwrap_or_else(|| panic!("variable {name} belongs to no module of the breakdown"));
            counts[module] += tensor.numel() as i64;
        }
        MODULES.iter().zip(counts).map(|((m, _), n)| (*m, n)).collect()
    }

    /// The device the policy lives on.
    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// The normalisation statistics stored in the policy.
    pub fn norm_stats(&self) -> NormStats {
        let v = |t: &Tensor| Vec::<f32>::try_from(t.to_device(Device::Cpu)).expect("f32 buffer");
        NormStats {
            state_min: v(&self.state_min),
            state_max: v(&self.state_max),
            action_min: v(&self.action_min),
            action_max: v(&self.action_max),
            env_state_min: self.env_state_range.as_ref().map_or(vec![], |r| v(&r.0)),
            env_state_max: self.env_state_range.as_ref().map_or(vec![], |r| v(&r.1)),
        }
    }

    /// Crops, normalises and encodes frames through the image branch (gaze UNet, crop,
    /// encoder) for each window slot.
    ///
    /// `images`: (U, H, W, 3) u8 distinct frames; `frame_index`: (S) int64, the frame of each
    /// slot (`None`: one slot per frame). The encoder (GroupNorm: each frame's output depends on
    /// that frame alone) runs once per distinct frame. The gaze UNet's BatchNorm takes batch
    /// statistics, so by default it runs on the slots, as per-window encoding would: the result
    /// equals encoding every slot's frame on its own, at the cost of the encoder for `U`
    /// frames. With `unet_batch_over_frames` it runs on the `U` frames too (statistics over
    /// distinct frames, each counted once: faster, not identical).
    fn encode_slots(
        &self,
        images: &Tensor,
        frame_index: Option<&Tensor>,
        offset: CropOffset,
        train: bool,
    ) -> FrameEncoding {
        let unit = images.permute([0, 3, 1, 2]).to_kind(Kind::Float) / 255.0; // (U, 3, H, W)
        self.encode_unit_slots(&unit, frame_index, offset, train)
    }

    /// [`Policy::encode_slots`] from frames as floats in [0, 1], (U, 3, H, W).
    fn encode_unit_slots(
        &self,
        unit: &Tensor,
        frame_index: Option<&Tensor>,
        offset: CropOffset,
        train: bool,
    ) -> FrameEncoding {
        let c = &self.config;
        let human_vision = c.numerics.is_human_vision();
        let (_, _, h, w) = unit.size4().expect("frames must be (U, 3, H, W)");
        let dev = self.device();
        let to_slots = |t: &Tensor| frame_index.map_or_else(|| t.shallow_clone(), |i| t.index_select(0, i));
        let (ch, cw) = c.train_crop;
        let (top, left) = offset.unwrap_or(((h - ch) / 2, (w - cw) / 2));
        let mean = Tensor::from_slice(&IMAGENET_MEAN).to_device(dev).view([1, 3, 1, 1]);
        let std = Tensor::from_slice(&IMAGENET_STD).to_device(dev).view([1, 3, 1, 1]);
        // LeRobot's Normalize divides by std + 1e-8.
        let std = if human_vision { std + 1e-8 } else { std };
        let whole = (unit - mean) / std; // (U, 3, H, W)
        let x = whole.narrow(2, top, ch).narrow(3, left, cw); // (U, 3, ch, cw)

        let (mut gaze, mut heatmap, mut crops) = (None, None, None);
        let encoder_input = match c.variant.image {
            ImageInput::Full => x,
            ImageInput::State => unreachable!("state+Nobs variants encode no images"),
            ImageInput::Fovea => {
                let net = self.gaze_net.as_ref().expect("fovea variants have a gaze UNet");
                // The UNet's input (U, 3, h, w); below, logits (S, 1, h, w), gaze per slot (S, 2)
                // and per frame (U, 2).
                let small = resize(&x, c.gaze_input);
                let softmax = if human_vision { spatial_softmax_corners } else { spatial_softmax };
                let (logits, g, g_frames) = if c.unet_batch_over_frames {
                    let logits = net.forward_t(&small, train);
                    let g = softmax(&logits);
                    (to_slots(&logits), to_slots(&g), g)
                } else {
                    let logits = net.forward_t(&to_slots(&small), train);
                    let g = softmax(&logits);
                    // Slots of one frame predict the same gaze: crop each frame at its first
                    // slot's.
                    let g_frames =
                        frame_index.map_or_else(|| g.shallow_clone(), |i| g.index_select(0, &first_slots(i)));
                    (logits, g, g_frames)
                };
                let centre = if c.crop_gradient { g_frames } else { g_frames.detach() };
                let patch = if human_vision {
                    roi_align_crop(&x, &centre, c.fovea)
                } else {
                    crop_at(&x, &centre, c.fovea)
                }; // (U, 3, fh, fw)
                gaze = Some(g);
                heatmap = Some(logits);
                crops = Some(to_slots(&patch));
                patch
            }
            ImageInput::Downscaled => {
                // The whole image resized, then cropped to the fovea's size at the position
                // of the training crop, scaled (the centre at evaluation).
                let (dh, dw) = c.downscaled_resize;
                let (fh, fw) = c.fovea;
                let scaled = |o: i64, room: i64, small_room: i64| {
                    if room == 0 {
                        small_room / 2
                    } else {
                        (o as f64 / room as f64 * small_room as f64).round() as i64
                    }
                };
                let (st, sl) = match (human_vision, offset) {
                    // The original: an antialiased resize, the floor centre at evaluation.
                    (true, None) => ((dh - fh) / 2, (dw - fw) / 2),
                    _ => (scaled(top, h - ch, dh - fh), scaled(left, w - cw, dw - fw)),
                };
                let small = if human_vision {
                    resize_antialiased(&whole, c.downscaled_resize)
                } else {
                    resize(&whole, c.downscaled_resize)
                };
                small.narrow(2, st, fh).narrow(3, sl, fw) // (U, 3, fh, fw)
            }
        };
        let (encoder, feature) = self.encoder.as_ref().expect("image variants have an encoder");
        let pooled = encoder.pooled(&encoder_input, train); // (U, 8w)
        let features = to_slots(&feature.forward(&pooled).gelu("none")); // (S, F)
        FrameEncoding { features, gaze, heatmap, crops }
    }

    /// The condition of a batch of observation histories from their frames' encodings.
    ///
    /// `frames`: the encodings of the B·T window slots, in (B, T) order (`None` for
    /// `state+Nobs`); `states`: (B, T, S) raw; `env_states`: (B, T, E) raw → (B, D).
    fn condition(
        &self,
        frames: Option<&FrameEncoding>,
        states: &Tensor,
        env_states: &Tensor,
        train: bool,
    ) -> Tensor {
        let c = &self.config;
        let (b, t) = (states.size()[0], states.size()[1]);
        let mut feat = match (frames, &self.env_state_proj, &self.env_state_range) {
            // Dropout per window slot, as if every window had encoded its own frames.
            (Some(f), _, _) => f.features.dropout(c.feature_dropout, train), // (B·T, F)
            (None, Some(proj), Some((lo, hi))) => {
                let e = self.normalize(env_states, lo, hi).reshape([b * t, c.env_state_dim]);
                proj.forward(&e).gelu("none").dropout(c.feature_dropout, train) // (B·T, E)
            }
            _ => unreachable!("a policy sees images or the environment state"),
        };
        if let Some(g) = frames.and_then(|f| f.gaze.as_ref()) {
            feat = Tensor::cat(&[feat, g.shallow_clone()], 1); // (B·T, F + 2)
        }
        let s = self.normalize(states, &self.state_min, &self.state_max).reshape([b * t, c.state_dim]);
        let s = self.state_proj.forward(&s).gelu("none").dropout(c.state_dropout, train); // (B·T, S)
        let per_step = Tensor::cat(&[feat, s], 1); // (B·T, F' + S)
        self.cond_proj.forward(&per_step.reshape([b, -1])) // (B, D)
    }

    /// Min–max normalisation to [−1, 1] by the policy's numerics.
    fn normalize(&self, x: &Tensor, min: &Tensor, max: &Tensor) -> Tensor {
        if self.config.numerics.is_human_vision() {
            normalize_min_max_lerobot(x, min, max)
        } else {
            normalize_min_max(x, min, max)
        }
    }

    /// The denoiser's velocity.
    ///
    /// # Shapes
    /// `x`: (B, K, A) noisy normalised actions; `t`: (B) flow time; `condition`: (B, D) → (B, K, A).
    fn velocity(&self, x: &Tensor, t: &Tensor, condition: &Tensor) -> Tensor {
        let temb = sinusoidal_embedding(&(t * self.config.time_scale), self.config.time_embedding);
        let temb = self.time_fc2.forward(&self.time_fc1.forward(&temb).mish()); // (B, D)
        let cond = temb + condition;
        let mut h = self.action_in.forward(x); // (B, K, D)
        for block in &self.blocks {
            h = block.forward(&h, &cond);
        }
        let h = match &self.final_modulation {
            Some(modulation) => {
                let m = modulation.forward(&cond.silu()).chunk(2, -1); // shift, scale: (B, D)
                rms_norm(&h, 1e-6) * (m[1].unsqueeze(1) + 1.0) + m[0].unsqueeze(1)
            }
            None => h,
        };
        self.action_out.forward(&h)
    }

    /// The training loss of a batch. Noise, flow times and dropout come from torch's global
    /// generator; `offset` is the batch's training crop (`None`: centre).
    ///
    /// # Panics
    /// For a gaze variant, when the batch carries no gaze labels (`BatchTensors::gaze` `None`):
    /// `train` refuses such data before the first batch.
    pub fn loss(&self, batch: &BatchTensors, offset: CropOffset, mask_padded_actions: bool) -> Losses {
        self.loss_in_mode(batch, offset, mask_padded_actions, true)
    }

    /// The loss of a batch in evaluation mode (no dropout, centre crop, no gradient): the
    /// held-out validation loss. Noise and flow times come from torch's global generator.
    pub fn validation_loss(&self, batch: &BatchTensors, mask_padded_actions: bool) -> Losses {
        tch::no_grad(|| self.loss_in_mode(batch, None, mask_padded_actions, false))
    }

    fn loss_in_mode(
        &self,
        batch: &BatchTensors,
        offset: CropOffset,
        mask_padded_actions: bool,
        train: bool,
    ) -> Losses {
        let c = &self.config;
        let (h, w) = (batch.frames.size()[1], batch.frames.size()[2]);
        let slots = c
            .variant
            .uses_images()
            .then(|| self.encode_slots(&batch.frames, Some(&batch.frame_index.view([-1])), offset, train));
        let condition = self.condition(slots.as_ref(), &batch.states, &batch.env_states, train);
        let x1 = self.normalize(&batch.actions, &self.action_min, &self.action_max); // (B, K, A)
        let b = x1.size()[0];
        let noise = x1.randn_like();
        let t = Tensor::rand([b], (Kind::Float, x1.device()));
        let v = self.velocity(&flow_point(&x1, &noise, &t), &t, &condition);
        let err = (v - flow_target(&x1, &noise)).square(); // (B, K, A)
        let flow = if mask_padded_actions {
            let keep = batch.action_pad.logical_not().to_kind(Kind::Float).unsqueeze(-1); // (B, K, 1)
            (err * &keep).sum(Kind::Float) / (keep.sum(Kind::Float) * c.action_dim as f64).clamp_min(1.0)
        } else {
            err.mean(Kind::Float)
        };
        let gaze = match slots.as_ref().and_then(|s| s.gaze.as_ref()) {
            Some(pred) => {
                let (top, left) = offset.unwrap_or(((h - c.train_crop.0) / 2, (w - c.train_crop.1) / 2));
                // `train` refuses a gaze variant on data without gaze before any batch exists.
                let labels = batch.gaze.as_ref().expect("a gaze variant's batches carry gaze labels");
                let label = gaze_to_crop_frame(&labels.reshape([-1, 2]), (h, w), c.train_crop, (top, left));
                (pred - label).square().mean(Kind::Float)
            }
            None => Tensor::zeros([], (Kind::Float, x1.device())),
        };
        let total = &flow + &gaze * c.gaze_loss_weight;
        Losses { flow, gaze, total }
    }

    /// An action chunk for each of a batch of observation histories (evaluation mode, centre
    /// crop, `flow_steps` Euler steps from noise drawn from torch's global generator).
    ///
    /// `images`: (B, T, H, W, 3) u8 at `config.image_size`; `states`: (B, T, S) raw;
    /// `env_states`: (B, T, E) raw, for `state+Nobs` variants only.
    pub fn act(&self, images: &Tensor, states: &Tensor, env_states: Option<&Tensor>) -> Action {
        let b = states.size()[0];
        let noise =
            Tensor::randn([b, self.config.chunk, self.config.action_dim], (Kind::Float, self.device()));
        self.act_from_noise(images, states, env_states, &noise)
    }

    /// [`Policy::act`] from given initial noise (B, K, A): the caller owns the randomness, so
    /// that each environment's rollout is reproducible whatever it is batched with.
    pub fn act_from_noise(
        &self,
        images: &Tensor,
        states: &Tensor,
        env_states: Option<&Tensor>,
        noise: &Tensor,
    ) -> Action {
        let (b, t, h, w, _) = images.size5().expect("images must be (B, T, H, W, 3)");
        let enc =
            self.config.variant.uses_images().then(|| self.encode_frames(&images.reshape([b * t, h, w, 3])));
        self.act_from_encoding(enc.as_ref(), states, env_states, noise)
    }

    /// The image branch in evaluation mode (centre crop, no gradient) for `images`
    /// (N, H, W, 3) u8 at `config.image_size`: one row per frame. Each row depends on its
    /// frame alone (the UNet's BatchNorm uses its running statistics, the encoder's GroupNorm
    /// normalises within a frame), so rows can be cached and reused across steps.
    pub fn encode_frames(&self, images: &Tensor) -> FrameEncoding {
        tch::no_grad(|| self.encode_slots(images, None, None, false))
    }

    /// [`Policy::encode_frames`] for frames as floats in [0, 1], `frames` (N, 3, H, W), at
    /// `config.image_size` — or, with human-vision numerics, any size, resized to it
    /// (antialiased bilinear) as the original does with frames of another size.
    pub fn encode_unit_frames(&self, frames: &Tensor) -> Result<FrameEncoding, PolicyError> {
        let (ih, iw) = self.config.image_size;
        let (_, c, h, w) = frames.size4().map_err(|_| {
            PolicyError::config(format!("frames must be (N, 3, H, W), got {:?}", frames.size()))
        })?;
        if c != 3 {
            return Err(PolicyError::config(format!("frames must have 3 channels, got {c}")));
        }
        let frames = frames.to_device(self.device()).to_kind(Kind::Float);
        let frames = if (h, w) == (ih, iw) {
            frames
        } else if self.config.numerics.is_human_vision() {
            resize_antialiased(&frames, (ih, iw))
        } else {
            return Err(PolicyError::config(format!(
                "frames are {h}×{w}, the policy's {ih}×{iw}: resize them first (fovea's numerics take frames at the policy's size)"
            )));
        };
        Ok(tch::no_grad(|| self.encode_unit_slots(&frames, None, None, false)))
    }

    /// [`Policy::act_from_noise`] from the frames' encodings: `frames` holds the B·T window
    /// slots in (B, T) order (`None` for `state+Nobs`), `states` (B, T, S) raw, `env_states`
    /// (B, T, E) raw for `state+Nobs`, `noise` (B, K, A).
    pub fn act_from_encoding(
        &self,
        frames: Option<&FrameEncoding>,
        states: &Tensor,
        env_states: Option<&Tensor>,
        noise: &Tensor,
    ) -> Action {
        let c = &self.config;
        let (b, t) = (states.size()[0], states.size()[1]);
        let (h, w) = c.image_size;
        tch::no_grad(|| {
            let enc = frames;
            let none = Tensor::zeros([b, t, 0], (Kind::Float, self.device()));
            let condition =
                self.condition(enc, &states.to_device(self.device()), env_states.unwrap_or(&none), false);
            let x = euler_sample(&noise.to_device(self.device()), c.flow_steps, |x, tt| {
                self.velocity(x, tt, &condition)
            });
            // The original unnormalises whatever the flow ends at.
            let x = if c.numerics.is_human_vision() { x } else { x.clamp(-1.0, 1.0) };
            let actions = unnormalize_min_max(&x, &self.action_min, &self.action_max);
            let centre = ((h - c.train_crop.0) / 2, (w - c.train_crop.1) / 2);
            let (gaze, heatmap, crops) =
                enc.map_or((None, None, None), |e| (e.gaze.as_ref(), e.heatmap.as_ref(), e.crops.as_ref()));
            let gaze = gaze.map(|g| gaze_from_crop_frame(g, (h, w), c.train_crop, centre).reshape([b, t, 2]));
            let heatmap = heatmap.map(|l| {
                let (hh, hw) = (l.size()[2], l.size()[3]);
                l.reshape([b * t, hh * hw]).softmax(-1, Kind::Float).reshape([b, t, hh, hw])
            });
            let crops = crops.map(|p| p.reshape([b, t, 3, c.fovea.0, c.fovea.1]));
            Action { actions, gaze, heatmap, crops }
        })
    }
}

/// Gaze in [−1, 1] of the whole `(h, w)` image → [−1, 1] of the `(ch, cw)` crop at `(top, left)`
/// (pixel-centre convention: x = −1 is the left edge).
///
/// # Shapes
/// `gaze`: (N, 2) as (x, y) → (N, 2).
pub fn gaze_to_crop_frame(
    gaze: &Tensor,
    (h, w): (i64, i64),
    (ch, cw): (i64, i64),
    (top, left): (i64, i64),
) -> Tensor {
    let dev = gaze.device();
    let scale = Tensor::from_slice(&[w as f32 / cw as f32, h as f32 / ch as f32]).to_device(dev);
    let shift =
        Tensor::from_slice(&[(w - cw - 2 * left) as f32 / cw as f32, (h - ch - 2 * top) as f32 / ch as f32])
            .to_device(dev);
    gaze * scale + shift
}

/// The inverse of [`gaze_to_crop_frame`].
pub fn gaze_from_crop_frame(
    gaze: &Tensor,
    (h, w): (i64, i64),
    (ch, cw): (i64, i64),
    (top, left): (i64, i64),
) -> Tensor {
    let dev = gaze.device();
    let scale = Tensor::from_slice(&[cw as f32 / w as f32, ch as f32 / h as f32]).to_device(dev);
    let shift =
        Tensor::from_slice(&[(2 * left + cw - w) as f32 / w as f32, (2 * top + ch - h) as f32 / h as f32])
            .to_device(dev);
    gaze * scale + shift
}
