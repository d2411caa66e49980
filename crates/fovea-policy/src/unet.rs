//! The gaze branch's heatmap network (SPEC §5): a UNet with a ResNet18 encoder (BatchNorm)
//! and decoder channels 256/128/64/32/16, in the layout of segmentation_models_pytorch's
//! `Unet`: each decoder block upsamples (nearest) to the next skip's size, concatenates it and
//! applies two conv3×3–BN–ReLU; the last block has no skip and returns to the input size; a
//! conv3×3 head gives one logit channel.
//!
//! Upsampling goes to the skip's *size* rather than by ×2 so that inputs whose sides are not
//! multiples of 32 (the paper's 48×64 gives a 2×2 deepest map over a 3×4 skip) work.

use crate::resnet::{Norm, ResNet18};
use tch::nn::{self, ModuleT};
use tch::Tensor;

#[derive(Debug)]
struct ConvBnRelu {
    conv: nn::Conv2D,
    bn: nn::BatchNorm,
}

impl ConvBnRelu {
    fn new(vs: nn::Path, cin: i64, cout: i64) -> Self {
        let cfg = nn::ConvConfig { padding: 1, bias: false, ..Default::default() };
        ConvBnRelu {
            conv: nn::conv2d(&vs / "0", cin, cout, 3, cfg),
            bn: nn::batch_norm2d(&vs / "1", cout, Default::default()),
        }
    }

    fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        self.bn.forward_t(&x.apply(&self.conv), train).relu()
    }
}

/// The heatmap UNet.
#[derive(Debug)]
pub struct GazeUnet {
    encoder: ResNet18,
    blocks: Vec<(ConvBnRelu, ConvBnRelu)>,
    head: nn::Conv2D,
}

impl GazeUnet {
    /// `width`: the encoder's base width (64 = ResNet18); `decoder`: five channel counts,
    /// deepest first.
    pub fn new(vs: nn::Path, width: i64, decoder: &[i64]) -> Self {
        assert_eq!(decoder.len(), 5, "the UNet decoder has five blocks");
        let encoder = ResNet18::new(&vs / "encoder", Norm::Batch, width);
        // Skips for blocks 1..4 are layer3, layer2, layer1, the stem; block 5 has none.
        let skips = [4 * width, 2 * width, width, width, 0];
        let mut cin = 8 * width;
        let mut blocks = Vec::new();
        for (i, (&cout, &skip)) in decoder.iter().zip(&skips).enumerate() {
            let b = &vs / "decoder" / "blocks" / i;
            blocks.push((
                ConvBnRelu::new(&b / "conv1", cin + skip, cout),
                ConvBnRelu::new(&b / "conv2", cout, cout),
            ));
            cin = cout;
        }
        let head = nn::conv2d(
            &vs / "segmentation_head" / 0,
            cin,
            1,
            3,
            nn::ConvConfig { padding: 1, ..Default::default() },
        );
        GazeUnet { encoder, blocks, head }
    }

    /// # Shapes
    /// `x`: (B, 3, H, W) normalised image → (B, 1, H, W) heatmap logits.
    pub fn forward_t(&self, x: &Tensor, train: bool) -> Tensor {
        let (_, _, h, w) = x.size4().expect("images must be (B, 3, H, W)");
        let mut maps = self.encoder.features(x, train).maps; // stem, layer1..layer4
        let mut y = maps.pop().expect("deepest map");
        for (i, (c1, c2)) in self.blocks.iter().enumerate() {
            let skip = maps.pop().filter(|_| i < 4);
            let size = skip.as_ref().map_or([h, w], |s| [s.size()[2], s.size()[3]]);
            y = y.upsample_nearest2d(size, None, None);
            if let Some(s) = skip {
                y = Tensor::cat(&[y, s], 1);
            }
            y = c2.forward_t(&c1.forward_t(&y, train), train);
        }
        y.apply(&self.head)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn paper_unet_maps_48x64_to_a_48x64_heatmap() {
        let vs = nn::VarStore::new(Device::Cpu);
        let net = GazeUnet::new(vs.root(), 64, &[256, 128, 64, 32, 16]);
        let x = Tensor::zeros([2, 3, 48, 64], (Kind::Float, Device::Cpu));
        assert_eq!(net.forward_t(&x, false).size(), vec![2, 1, 48, 64]);
        let decoder: i64 = vs
            .variables()
            .iter()
            .filter(|(n, _)| !n.starts_with("encoder"))
            .map(|(_, t)| t.numel() as i64)
            .sum();
        // Decoder convs (no bias) + BN (weight, bias, running mean/var) + head, by hand:
        // block k: 9·(cin + skip)·cout + 9·cout² + 8·cout; head 9·16 + 1.
        let by_hand: i64 = [(512, 256, 256), (256, 128, 128), (128, 64, 64), (64, 64, 32), (32, 0, 16)]
            .iter()
            .map(|&(cin, skip, cout)| 9 * (cin + skip) * cout + 9 * cout * cout + 8 * cout)
            .sum::<i64>()
            + 9 * 16
            + 1;
        assert_eq!(decoder, by_hand);
    }
}
