//! The denoiser's building block: an AdaLN-Zero transformer block (SPEC §5) — RMSNorm,
//! shift/scale/gate modulation from the conditioning vector, self-attention with rotary
//! position embedding over the action chunk, and a GELU MLP. The modulation layer starts at
//! zero, so every gate is zero and a fresh block passes its input through unchanged (the
//! property that makes deep DiTs train stably).

use crate::config::Numerics;
use crate::ops::{rms_norm, rms_norm_gain, rotary_embedding, rotary_embedding_full_width};
use tch::nn::{self, Module};
use tch::Tensor;

/// Sizes of a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct DitBlockConfig {
    /// Token width (512 in the paper, SPEC §5).
    pub width: i64,
    /// Attention heads (8).
    pub heads: i64,
    /// Hidden width of the MLP (2048).
    pub mlp_width: i64,
    /// fovea's block, or the original implementation's (learned RMSNorm gains `norm1`,
    /// `norm2` with ε 1e-5, tanh GELU, full-width rotary frequencies).
    pub numerics: Numerics,
}

/// One AdaLN-Zero block. Parameter names follow `vs / "attn_qkv"` etc.
#[derive(Debug)]
pub struct DitBlock {
    cfg: DitBlockConfig,
    qkv: nn::Linear,
    proj: nn::Linear,
    fc1: nn::Linear,
    fc2: nn::Linear,
    /// SiLU → Linear(width → 6·width): shift, scale, gate for attention, then for the MLP.
    modulation: nn::Linear,
    /// The RMSNorm gains before attention and before the MLP (human-vision numerics only).
    norm_gains: Option<(Tensor, Tensor)>,
}

fn modulate(x: &Tensor, shift: &Tensor, scale: &Tensor) -> Tensor {
    // (B, K, D) with (B, D) shift and scale broadcast over the tokens.
    x * (scale.unsqueeze(1) + 1.0) + shift.unsqueeze(1)
}

impl DitBlock {
    /// Creates the block's parameters under `vs`; the modulation starts at zero.
    pub fn new(vs: nn::Path, cfg: DitBlockConfig) -> Self {
        assert!(cfg.width % cfg.heads == 0, "width {} is not divisible by {} heads", cfg.width, cfg.heads);
        let w = cfg.width;
        let zero = nn::LinearConfig {
            ws_init: nn::Init::Const(0.0),
            bs_init: Some(nn::Init::Const(0.0)),
            bias: true,
        };
        DitBlock {
            cfg,
            qkv: nn::linear(&vs / "attn_qkv", w, 3 * w, Default::default()),
            proj: nn::linear(&vs / "attn_proj", w, w, Default::default()),
            fc1: nn::linear(&vs / "mlp_fc1", w, cfg.mlp_width, Default::default()),
            fc2: nn::linear(&vs / "mlp_fc2", cfg.mlp_width, w, Default::default()),
            modulation: nn::linear(&vs / "adaln_modulation", w, 6 * w, zero),
            norm_gains: cfg.numerics.is_human_vision().then(|| {
                let gain = |name: &str| (&vs / name).var("weight", &[w], nn::Init::Const(1.0));
                (gain("norm1"), gain("norm2"))
            }),
        }
    }

    /// The pre-norm of attention (`first`) or of the MLP.
    fn norm(&self, x: &Tensor, first: bool) -> Tensor {
        match &self.norm_gains {
            Some((g1, g2)) => rms_norm_gain(x, if first { g1 } else { g2 }, 1e-5),
            None => rms_norm(x, 1e-6),
        }
    }

    /// # Shapes
    /// `x`: (B, K, D) action tokens; `cond`: (B, D) time embedding + observation condition
    /// → (B, K, D).
    pub fn forward(&self, x: &Tensor, cond: &Tensor) -> Tensor {
        let (b, k, d) = x.size3().expect("tokens must be (B, K, D)");
        let m = self.modulation.forward(&cond.silu()).chunk(6, -1); // 6 × (B, D)
        let (heads, dh) = (self.cfg.heads, d / self.cfg.heads);

        let human_vision = self.cfg.numerics.is_human_vision();
        let h = modulate(&self.norm(x, true), &m[0], &m[1]);
        let qkv = self.qkv.forward(&h).reshape([b, k, 3, heads, dh]).permute([2, 0, 3, 1, 4]); // (3, B, H, K, dh)
        let rope = if human_vision { rotary_embedding_full_width } else { rotary_embedding };
        let (q, kk, v) = (rope(&qkv.get(0)), rope(&qkv.get(1)), qkv.get(2));
        let attn = Tensor::scaled_dot_product_attention(&q, &kk, &v, None::<Tensor>, 0.0, false, None, false);
        let attn = self.proj.forward(&attn.transpose(1, 2).reshape([b, k, d])); // (B, K, D)
        let x = x + m[2].unsqueeze(1) * attn;

        let h = modulate(&self.norm(&x, false), &m[3], &m[4]);
        let mlp = self.fc2.forward(&self.fc1.forward(&h).gelu(if human_vision { "tanh" } else { "none" }));
        &x + m[5].unsqueeze(1) * mlp
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn block(vs: &nn::VarStore) -> DitBlock {
        let cfg = DitBlockConfig { width: 32, heads: 4, mlp_width: 64, numerics: Numerics::Fovea };
        DitBlock::new(vs.root() / "block", cfg)
    }

    #[test]
    fn the_human_vision_block_has_norm_gains_and_starts_as_the_identity_too() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let cfg = DitBlockConfig { width: 32, heads: 4, mlp_width: 64, numerics: Numerics::HumanVision };
        let b = DitBlock::new(vs.root() / "block", cfg);
        let names = vs.variables();
        assert_eq!(names["block.norm1.weight"].size(), vec![32]);
        assert!(names.contains_key("block.norm2.weight"));
        let x = Tensor::randn([2, 16, 32], (Kind::Float, Device::Cpu));
        let y = b.forward(&x, &Tensor::randn([2, 32], (Kind::Float, Device::Cpu)));
        assert!((y - &x).abs().max().double_value(&[]) < 1e-7);
    }

    #[test]
    fn a_fresh_block_passes_its_input_through_unchanged() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let b = block(&vs);
        let x = Tensor::randn([2, 16, 32], (Kind::Float, Device::Cpu));
        let cond = Tensor::randn([2, 32], (Kind::Float, Device::Cpu));
        let y = b.forward(&x, &cond);
        assert_eq!(y.size(), vec![2, 16, 32]);
        assert!((y - &x).abs().max().double_value(&[]) < 1e-7, "zero gates must make the block the identity");
    }

    #[test]
    fn once_the_modulation_is_nonzero_the_block_mixes_tokens() {
        tch::manual_seed(1);
        let vs = nn::VarStore::new(Device::Cpu);
        let b = block(&vs);
        tch::no_grad(|| {
            for (name, mut t) in vs.variables() {
                if name.contains("adaln_modulation") {
                    let _ = t.uniform_(-0.5, 0.5);
                }
            }
        });
        let x = Tensor::randn([1, 16, 32], (Kind::Float, Device::Cpu));
        let cond = Tensor::randn([1, 32], (Kind::Float, Device::Cpu));
        let y = b.forward(&x, &cond);
        // Changing one token changes the others: attention connects them.
        let x2 = x.copy();
        let _ = x2.get(0).get(0).fill_(3.0);
        let y2 = b.forward(&x2, &cond);
        let other = (y.get(0).get(5) - y2.get(0).get(5)).abs().max().double_value(&[]);
        assert!(other > 1e-6, "token 5 did not see token 0");
        // Gradients reach the modulation layer.
        y.sum(Kind::Float).backward();
        let g = vs
            .variables()
            .iter()
            .filter(|(n, _)| n.contains("adaln_modulation.weight"))
            .map(|(_, t)| t.grad().abs().sum(Kind::Float).double_value(&[]))
            .sum::<f64>();
        assert!(g > 0.0);
    }
}
