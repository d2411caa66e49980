//! # fovea-policy
//!
//! The gaze-guided flow-matching policy of SPEC §5 on libtorch (`tch`), on a GPU when there is
//! one and on the CPU otherwise. So far: [`ops`], the small pure tensor functions the model is
//! built from (spatial softmax, foveal crop, downsampling, time embedding, RMSNorm, rotary
//! position embedding, flow matching,
//! min–max normalisation), each tested against a hand-worked case; and [`dit`], the
//! AdaLN-Zero transformer block. The full model, training loop, checkpoints and presets are
//! issue 4.
//!
//! ## Shapes
//! `B` batch, `T` history, `C` channels, `H`/`W` image height and width, `A` action dim (21),
//! `K` action chunk (16). Gaze and crop centres are `(x, y)` in [−1, 1], x right, y down, on
//! the pixel-centre convention of `align_corners = false` (−1 is the left edge of the image).
#![warn(missing_docs)]

pub mod dit;
pub mod ops;
