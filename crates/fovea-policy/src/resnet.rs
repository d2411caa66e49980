//! ResNet18 (He et al.; torchvision's layout and parameter names) with a chosen normalisation
//! and base width: BatchNorm in the gaze UNet's encoder, GroupNorm of channels/16 groups in
//! the image encoder (SPEC §5). Width 64 is torchvision's ResNet18; the `cpu` preset narrows it.
//!
//! Parameter names match torchvision's state dict (`conv1.weight`, `bn1.running_mean`,
//! `layer2.0.downsample.0.weight`, …) so ImageNet weights load by name
//! ([`load_torchvision_weights`]).

use crate::error::PolicyError;
use tch::nn::{self, ModuleT};
use tch::Tensor;

/// Which normalisation follows each convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Norm {
    /// BatchNorm with running statistics (train/eval differ).
    Batch,
    /// GroupNorm with max(1, channels/16) groups (batch-independent).
    Group,
}

#[derive(Debug)]
enum NormLayer {
    Batch(nn::BatchNorm),
    Group(nn::GroupNorm),
}

impl NormLayer {
    fn new(vs: nn::Path, norm: Norm, channels: i64) -> Self {
        match norm {
            Norm::Batch => NormLayer::Batch(nn::batch_norm2d(vs, channels, Default::default())),
            Norm::Group => {
                NormLayer::Group(nn::group_norm(vs, (channels / 16).max(1), channels, Default::default()))
            }
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        match self {
            NormLayer::Batch(bn) => bn.forward_t(x, train),
            NormLayer::Group(gn) => x.apply(gn),
        }
    }
}

fn conv(vs: nn::Path, cin: i64, cout: i64, k: i64, stride: i64, padding: i64) -> nn::Conv2D {
    let cfg = nn::ConvConfig { stride, padding, bias: false, ..Default::default() };
    nn::conv2d(vs, cin, cout, k, cfg)
}

#[derive(Debug)]
struct BasicBlock {
    conv1: nn::Conv2D,
    bn1: NormLayer,
    conv2: nn::Conv2D,
    bn2: NormLayer,
    downsample: Option<(nn::Conv2D, NormLayer)>,
}

impl BasicBlock {
    fn new(vs: nn::Path, norm: Norm, cin: i64, cout: i64, stride: i64) -> Self {
        let downsample = (stride != 1 || cin != cout).then(|| {
            (
                conv(&vs / "downsample" / 0, cin, cout, 1, stride, 0),
                NormLayer::new(&vs / "downsample" / 1, norm, cout),
            )
        });
        BasicBlock {
            conv1: conv(&vs / "conv1", cin, cout, 3, stride, 1),
            bn1: NormLayer::new(&vs / "bn1", norm, cout),
            conv2: conv(&vs / "conv2", cout, cout, 3, 1, 1),
            bn2: NormLayer::new(&vs / "bn2", norm, cout),
            downsample,
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let y = self.bn1.forward_t(&x.apply(&self.conv1), train).relu();
        let y = self.bn2.forward_t(&y.apply(&self.conv2), train);
        let skip = match &self.downsample {
            Some((c, n)) => n.forward_t(&x.apply(c), train),
            None => x.shallow_clone(),
        };
        (y + skip).relu()
    }
}

/// A ResNet18 trunk without its classifier.
#[derive(Debug)]
pub struct ResNet18 {
    conv1: nn::Conv2D,
    bn1: NormLayer,
    layers: Vec<[BasicBlock; 2]>,
    width: i64,
}

/// The trunk's feature maps, shallow to deep: after the stem (width, H/2), then layer1..4
/// (width·{1, 2, 4, 8}, H/{4, 8, 16, 32}). The UNet takes its skips from these.
pub struct Features {
    /// (B, w, H/2, W/2), (B, w, H/4, W/4), (B, 2w, H/8, W/8), (B, 4w, H/16, W/16), (B, 8w, H/32, W/32).
    pub maps: Vec<Tensor>,
}

impl ResNet18 {
    /// Parameters under `vs`, in torchvision's names.
    pub fn new(vs: nn::Path, norm: Norm, width: i64) -> Self {
        let mut layers = Vec::new();
        let mut cin = width;
        for (i, mult) in [1, 2, 4, 8].into_iter().enumerate() {
            let cout = width * mult;
            let stride = if i == 0 { 1 } else { 2 };
            let l = &vs / format!("layer{}", i + 1);
            layers.push([
                BasicBlock::new(&l / 0, norm, cin, cout, stride),
                BasicBlock::new(&l / 1, norm, cout, cout, 1),
            ]);
            cin = cout;
        }
        ResNet18 {
            conv1: conv(&vs / "conv1", 3, width, 7, 2, 3),
            bn1: NormLayer::new(&vs / "bn1", norm, width),
            layers,
            width,
        }
    }

    /// Channels of the deepest feature map (8 × base width; 512 for ResNet18).
    pub fn out_channels(&self) -> i64 {
        8 * self.width
    }

    /// Every stage's output.
    ///
    /// # Shapes
    /// `x`: (B, 3, H, W) normalised image → see [`Features`].
    pub fn features(&self, x: &Tensor, train: bool) -> Features {
        let stem = self.bn1.forward_t(&x.apply(&self.conv1), train).relu();
        let mut maps = vec![stem.shallow_clone()];
        let mut h = stem.max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for [a, b] in &self.layers {
            h = b.forward_t(&a.forward_t(&h, train), train);
            maps.push(h.shallow_clone());
        }
        Features { maps }
    }

    /// The globally average-pooled deepest feature.
    ///
    /// # Shapes
    /// `x`: (B, 3, H, W) → (B, 8·width).
    pub fn pooled(&self, x: &Tensor, train: bool) -> Tensor {
        let deepest = self.features(x, train).maps.pop().expect("five feature maps");
        deepest.mean_dim([2i64, 3].as_slice(), false, deepest.kind())
    }
}

/// Copies torchvision ResNet18 ImageNet weights (a safetensors file of its state dict; see
/// `scripts/convert-resnet18.py`) into every variable of `vs` under `prefix` whose name matches
/// (`prefix.conv1.weight` ← `conv1.weight`). GroupNorm layers take the BatchNorm's affine
/// weight and bias. Returns how many tensors were copied; a shape mismatch (another base
/// width) is an error.
pub fn load_torchvision_weights(
    vs: &nn::VarStore,
    prefix: &str,
    file: &std::path::Path,
) -> Result<usize, PolicyError> {
    let source: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(file)
        .map_err(|source| PolicyError::Tensors {
            action: "reading ResNet18 weights",
            path: file.into(),
            source,
        })?
        .into_iter()
        .collect();
    let mut copied = 0;
    tch::no_grad(|| {
        for (name, mut var) in vs.variables() {
            let Some(key) = name.strip_prefix(prefix).and_then(|k| k.strip_prefix('.')) else { continue };
            let Some(src) = source.get(key) else { continue };
            if src.size() != var.size() {
                return Err(PolicyError::config(format!(
                    "ResNet18 weight {key} has shape {:?} but {name} is {:?}: ImageNet weights fit base width 64 only (the paper preset)",
                    src.size(),
                    var.size()
                )));
            }
            var.copy_(&src.to_kind(var.kind()));
            copied += 1;
        }
        Ok(())
    })?;
    if copied == 0 {
        return Err(PolicyError::config(format!(
            "{} holds no ResNet18 tensor names (conv1.weight, layer1.0.conv1.weight, …)",
            file.display()
        )));
    }
    Ok(copied)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn resnet18_has_torchvision_parameter_count_and_strides() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = ResNet18::new(vs.root() / "r", Norm::Batch, 64);
        let trainable: i64 = vs.trainable_variables().iter().map(|t| t.numel() as i64).sum();
        // torchvision resnet18 has 11 689 512 parameters, 513 000 of them in its fc layer.
        assert_eq!(trainable, 11_689_512 - 513_000);
        let x = Tensor::zeros([1, 3, 64, 96], (Kind::Float, Device::Cpu));
        let f = net.features(&x, false);
        let shapes: Vec<Vec<i64>> = f.maps.iter().map(|m| m.size()).collect();
        assert_eq!(
            shapes,
            vec![
                vec![1, 64, 32, 48],
                vec![1, 64, 16, 24],
                vec![1, 128, 8, 12],
                vec![1, 256, 4, 6],
                vec![1, 512, 2, 3]
            ]
        );
        assert!(vs.variables().contains_key("r.layer2.0.downsample.1.running_var"));
        assert_eq!(net.pooled(&x, false).size(), vec![1, 512]);
    }

    #[test]
    fn torchvision_weights_load_by_name_into_both_norms() {
        tch::manual_seed(2);
        let dir = std::env::temp_dir().join(format!("fovea-resnet-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("resnet18.safetensors");
        // A "torchvision" state dict: a BatchNorm trunk at the root, plus an fc layer.
        let src = nn::VarStore::new(Device::Cpu);
        let _ = ResNet18::new(src.root(), Norm::Batch, 16);
        let _ = (src.root() / "fc").var("weight", &[10, 128], nn::Init::Const(1.0));
        src.save(&file).unwrap();
        let src_vars = src.variables();
        for norm in [Norm::Batch, Norm::Group] {
            let vs = nn::VarStore::new(Device::Cpu);
            let _ = ResNet18::new(vs.root() / "encoder", norm, 16);
            let n = load_torchvision_weights(&vs, "encoder", &file).unwrap();
            let dst = vs.variables();
            assert_eq!(n, dst.len(), "{norm:?}: every variable comes from the file");
            for key in ["conv1.weight", "layer3.1.conv2.weight", "layer2.0.bn1.weight"] {
                assert!(dst[&format!("encoder.{key}")].equal(&src_vars[key]), "{key}");
            }
        }
        // Another width does not fit, and says so.
        let vs = nn::VarStore::new(Device::Cpu);
        let _ = ResNet18::new(vs.root() / "encoder", Norm::Group, 32);
        let e = load_torchvision_weights(&vs, "encoder", &file).unwrap_err().to_string();
        assert!(e.contains("base width 64"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn group_norm_trunk_is_batch_independent() {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = ResNet18::new(vs.root(), Norm::Group, 16);
        let x = Tensor::randn([3, 3, 32, 32], (Kind::Float, Device::Cpu));
        let all = net.pooled(&x, true);
        let one = net.pooled(&x.narrow(0, 1, 1), true);
        assert!((all.get(1) - one.get(0)).abs().max().double_value(&[]) < 1e-5);
    }
}
