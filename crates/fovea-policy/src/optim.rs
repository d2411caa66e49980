//! The optimiser side of training, written out so that every bit of its state can be saved
//! and restored (libtorch's C++ optimisers keep theirs out of reach): AdamW as PyTorch's
//! single-tensor implementation, global gradient-norm clipping, the cosine schedule with
//! linear warm-up, and the EMA of the weights. Variables are always visited in name order so
//! that reductions (the gradient norm) are bitwise reproducible.

use crate::error::PolicyError;
use std::collections::BTreeMap;
use std::path::Path;
use tch::{nn, Tensor};

/// The learning rate at `step` (0-based): linear warm-up to `peak` over `warmup` steps, then
/// half a cosine down to 0 at `total` (diffusers' `get_cosine_schedule_with_warmup`).
pub fn cosine_lr(step: u64, peak: f64, warmup: u64, total: u64) -> f64 {
    if step < warmup {
        return peak * step as f64 / warmup.max(1) as f64;
    }
    let progress = (step - warmup) as f64 / total.saturating_sub(warmup).max(1) as f64;
    peak * 0.5 * (1.0 + (std::f64::consts::PI * progress.min(1.0)).cos())
}

/// Variables with their names, in name order.
pub type NamedTensors = Vec<(String, Tensor)>;

/// The variables of `vs` sorted by name: (trainable, buffers).
pub fn named_variables(vs: &nn::VarStore) -> (NamedTensors, NamedTensors) {
    let sorted: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
    sorted.into_iter().partition(|(_, t)| t.requires_grad())
}

/// Scales `grads` in place so that their global L2 norm is at most `max_norm`; returns the
/// norm before clipping (as `torch.nn.utils.clip_grad_norm_`). Undefined entries (variables the
/// loss does not reach) are skipped.
pub fn clip_grad_norm(grads: &mut [Tensor], max_norm: f64) -> f64 {
    tch::no_grad(|| {
        let norms: Vec<Tensor> = grads.iter().filter(|g| g.defined()).map(|g| g.norm()).collect();
        if norms.is_empty() {
            return 0.0;
        }
        let total = Tensor::stack(&norms, 0).norm();
        let coef = (max_norm / (total.double_value(&[]) + 1e-6)).min(1.0);
        for g in grads.iter_mut().filter(|g| g.defined()) {
            let _ = g.g_mul_scalar_(coef);
        }
        total.double_value(&[])
    })
}

/// AdamW hyper-parameters.
#[derive(Clone, Copy, Debug)]
pub struct AdamWConfig {
    /// β₁.
    pub beta1: f64,
    /// β₂.
    pub beta2: f64,
    /// ε.
    pub eps: f64,
    /// Decoupled weight decay.
    pub weight_decay: f64,
}

impl From<&crate::config::TrainConfig> for AdamWConfig {
    fn from(c: &crate::config::TrainConfig) -> Self {
        AdamWConfig { beta1: c.beta1, beta2: c.beta2, eps: c.eps, weight_decay: c.weight_decay }
    }
}

/// AdamW with its moments, one pair per trainable variable, by name.
pub struct AdamW {
    cfg: AdamWConfig,
    params: Vec<(String, Tensor)>,
    exp_avg: Vec<Tensor>,
    exp_avg_sq: Vec<Tensor>,
    /// Updates done (for bias correction).
    pub step: u64,
}

impl AdamW {
    /// An optimiser over the trainable variables of `vs`, moments at zero.
    pub fn new(vs: &nn::VarStore, cfg: AdamWConfig) -> Self {
        let (params, _) = named_variables(vs);
        let exp_avg = params.iter().map(|(_, p)| p.zeros_like().detach()).collect();
        let exp_avg_sq = params.iter().map(|(_, p)| p.zeros_like().detach()).collect();
        AdamW { cfg, params, exp_avg, exp_avg_sq, step: 0 }
    }

    /// The trainable variables, in name order.
    pub fn params(&self) -> &[(String, Tensor)] {
        &self.params
    }

    /// The gradients of `loss` with respect to the trainable variables, in their order
    /// (undefined where the loss does not reach a variable). The autograd engine hands them
    /// over as fresh tensors: nothing accumulates into the variables' `.grad` buffers, so
    /// there is no pass to zero them and none to add into them — what PyTorch's
    /// `zero_grad(set_to_none=True)` buys, which tch does not expose.
    pub fn gradients(&self, loss: &Tensor) -> Vec<Tensor> {
        let params: Vec<&Tensor> = self.params.iter().map(|(_, p)| p).collect();
        Tensor::run_backward(&[loss], &params, false, false)
    }

    /// One update at learning rate `lr` from `grads` (as [`AdamW::gradients`] returns them).
    pub fn step(&mut self, grads: &[Tensor], lr: f64) {
        assert_eq!(grads.len(), self.params.len(), "one gradient per trainable variable");
        self.step += 1;
        let AdamWConfig { beta1, beta2, eps, weight_decay } = self.cfg;
        let bc1 = 1.0 - beta1.powi(self.step as i32);
        let bc2 = 1.0 - beta2.powi(self.step as i32);
        tch::no_grad(|| {
            let moments = self.exp_avg.iter_mut().zip(&mut self.exp_avg_sq);
            for (((_, p), (m, v)), g) in self.params.iter_mut().zip(moments).zip(grads) {
                if !g.defined() {
                    continue;
                }
                // PyTorch's single-tensor AdamW, in place; tch's addcmul_/addcdiv_ take no
                // `value`, so the scalars are folded into the tensors they multiply.
                let _ = p.g_mul_scalar_(1.0 - lr * weight_decay);
                let _ = m.lerp_(g, 1.0 - beta1);
                // v ← β₂·v + (1 − β₂)·g² = (1 − β₂)·(v·β₂/(1 − β₂) + g²)
                let _ = v.g_mul_scalar_(beta2 / (1.0 - beta2));
                let _ = v.addcmul_(g, g);
                let _ = v.g_mul_scalar_(1.0 - beta2);
                // p ← p − (lr/bc1)·m/(√v/√bc2 + ε) = p + m/((√v/√bc2 + ε)·(−bc1/lr))
                if lr != 0.0 {
                    let mut denom = v.sqrt();
                    let _ = denom.g_div_scalar_(bc2.sqrt());
                    let _ = denom.g_add_scalar_(eps);
                    let _ = denom.g_mul_scalar_(-bc1 / lr);
                    let _ = p.addcdiv_(m, &denom);
                }
            }
        });
    }

    /// Writes the moments and step count (safetensors; `exp_avg.NAME`, `exp_avg_sq.NAME`).
    pub fn save(&self, path: &Path) -> Result<(), PolicyError> {
        let mut named: Vec<(String, Tensor)> = Vec::with_capacity(2 * self.params.len() + 1);
        named.push(("step".into(), Tensor::from_slice(&[self.step as i64])));
        for ((name, _), (m, v)) in self.params.iter().zip(self.exp_avg.iter().zip(&self.exp_avg_sq)) {
            named.push((format!("exp_avg.{name}"), m.shallow_clone()));
            named.push((format!("exp_avg_sq.{name}"), v.shallow_clone()));
        }
        Tensor::write_safetensors(&named, path).map_err(|source| PolicyError::Tensors {
            action: "writing",
            path: path.to_path_buf(),
            source,
        })
    }

    /// Restores what [`AdamW::save`] wrote; every variable must be there with its shape.
    pub fn load(&mut self, path: &Path) -> Result<(), PolicyError> {
        let saved: BTreeMap<String, Tensor> = Tensor::read_safetensors(path)
            .map_err(|source| PolicyError::Tensors {
                action: "reading optimiser state",
                path: path.to_path_buf(),
                source,
            })?
            .into_iter()
            .collect();
        let get = |key: &str, like: &Tensor| -> Result<Tensor, String> {
            let t = saved
                .get(key)
                .ok_or_else(|| format!("{} lacks {key}: it belongs to another model", path.display()))?;
            if t.size() != like.size() {
                return Err(format!(
                    "{}: {key} has shape {:?}, expected {:?}",
                    path.display(),
                    t.size(),
                    like.size()
                ));
            }
            Ok(t.to_device(like.device()))
        };
        tch::no_grad(|| {
            for (i, (name, _)) in self.params.iter().enumerate() {
                let m = get(&format!("exp_avg.{name}"), &self.exp_avg[i])?;
                let v = get(&format!("exp_avg_sq.{name}"), &self.exp_avg_sq[i])?;
                self.exp_avg[i].copy_(&m);
                self.exp_avg_sq[i].copy_(&v);
            }
            Ok::<(), String>(())
        })
        .map_err(PolicyError::Config)?;
        let step = saved
            .get("step")
            .ok_or_else(|| PolicyError::config(format!("{} lacks the step count", path.display())))?;
        self.step = step.int64_value(&[0]) as u64;
        Ok(())
    }
}

/// An exponential moving average of a var store's weights (buffers are copied as they are).
pub struct Ema {
    decay: f64,
    tracked: Vec<(String, Tensor, Tensor)>,
}

impl Ema {
    /// Starts the average at the current weights.
    pub fn new(vs: &nn::VarStore, decay: f64) -> Self {
        let sorted: BTreeMap<String, Tensor> = vs.variables().into_iter().collect();
        let tracked = sorted.into_iter().map(|(n, t)| (n, t.detach().copy(), t)).collect();
        Ema { decay, tracked }
    }

    /// The decay at optimiser step `step` (1-based): warmed up as `(1 + s)/(10 + s)` so that
    /// early weights do not linger, capped at the configured decay.
    pub fn decay_at(&self, step: u64) -> f64 {
        self.decay.min((1.0 + step as f64) / (10.0 + step as f64))
    }

    /// Moves the average towards the current weights.
    pub fn update(&mut self, step: u64) {
        let d = self.decay_at(step);
        tch::no_grad(|| {
            for (_, avg, live) in &mut self.tracked {
                if live.requires_grad() {
                    let _ = avg.lerp_(live, 1.0 - d);
                } else {
                    avg.copy_(live);
                }
            }
        });
    }

    /// Writes the averaged weights under the model's variable names (safetensors): the file
    /// loads into a fresh policy like the live weights do.
    pub fn save(&self, path: &Path) -> Result<(), PolicyError> {
        let named: Vec<(String, Tensor)> =
            self.tracked.iter().map(|(n, a, _)| (n.clone(), a.shallow_clone())).collect();
        Tensor::write_safetensors(&named, path).map_err(|source| PolicyError::Tensors {
            action: "writing",
            path: path.to_path_buf(),
            source,
        })
    }

    /// Restores the average from a file written by [`Ema::save`].
    pub fn load(&mut self, path: &Path) -> Result<(), PolicyError> {
        let saved: BTreeMap<String, Tensor> = Tensor::read_safetensors(path)
            .map_err(|source| PolicyError::Tensors {
                action: "reading EMA weights",
                path: path.to_path_buf(),
                source,
            })?
            .into_iter()
            .collect();
        tch::no_grad(|| {
            for (name, avg, _) in &mut self.tracked {
                let t = saved
                    .get(name)
                    .ok_or_else(|| PolicyError::config(format!("{} lacks {name}", path.display())))?;
                avg.copy_(&t.to_device(avg.device()));
            }
            Ok(())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn cosine_schedule_by_hand() {
        assert_eq!(cosine_lr(0, 1e-4, 500, 10_500), 0.0);
        assert!((cosine_lr(250, 1e-4, 500, 10_500) - 5e-5).abs() < 1e-15);
        assert!((cosine_lr(500, 1e-4, 500, 10_500) - 1e-4).abs() < 1e-15);
        assert!((cosine_lr(5_500, 1e-4, 500, 10_500) - 5e-5).abs() < 1e-12);
        assert!(cosine_lr(10_500, 1e-4, 500, 10_500).abs() < 1e-15);
    }

    #[test]
    fn adamw_matches_pytorch_by_hand() {
        // One parameter, gradient 2 (loss = 2p), p0 = 1, lr 0.1, wd 0.01, β (0.9, 0.999):
        // p ← p(1 − lr·wd) = 0.999; m = 0.2, v = 0.004; m̂ = 2, v̂ = 4 → p −= 0.1·2/(2 + ε).
        let vs = nn::VarStore::new(Device::Cpu);
        let p = vs.root().var("p", &[1], nn::Init::Const(1.0));
        let mut opt =
            AdamW::new(&vs, AdamWConfig { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.01 });
        let grads = opt.gradients(&(&p * 2.0).sum(Kind::Float));
        opt.step(&grads, 0.1);
        let expected = 0.999 - 0.1 * 2.0 / (2.0 + 1e-8);
        assert!((p.double_value(&[0]) - expected).abs() < 1e-6, "{}", p.double_value(&[0]));
    }

    #[test]
    fn clipping_scales_to_the_global_norm() {
        let vs = nn::VarStore::new(Device::Cpu);
        let a = vs.root().var("a", &[1], nn::Init::Const(0.0));
        let b = vs.root().var("b", &[1], nn::Init::Const(0.0));
        let opt = AdamW::new(&vs, AdamWConfig { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 });
        let mut grads = opt.gradients(&(&a * 3.0 + &b * 4.0).sum(Kind::Float));
        let norm = clip_grad_norm(&mut grads, 1.0);
        assert!((norm - 5.0).abs() < 1e-6);
        assert!((grads[0].double_value(&[0]) - 0.6).abs() < 1e-5);
        assert!((grads[1].double_value(&[0]) - 0.8).abs() < 1e-5);
        assert!(!a.grad().defined(), "nothing accumulates into the variables' .grad");
    }

    #[test]
    fn ema_warms_up_then_follows_slowly() {
        let vs = nn::VarStore::new(Device::Cpu);
        let mut p = vs.root().var("p", &[1], nn::Init::Const(0.0));
        let mut ema = Ema::new(&vs, 0.99);
        assert!((ema.decay_at(1) - 2.0 / 11.0).abs() < 1e-12);
        assert_eq!(ema.decay_at(10_000), 0.99);
        tch::no_grad(|| {
            let _ = p.fill_(1.0);
        });
        ema.update(10_000);
        assert!((ema.tracked[0].1.double_value(&[0]) - 0.01).abs() < 1e-7);
    }
}
