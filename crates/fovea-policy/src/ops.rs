//! Small pure tensor functions of the policy (SPEC §5). Shape letters: see the crate docs.

use tch::Tensor;

/// Spatial softmax: the expected (x, y) of a heatmap under its softmax (no temperature), on
/// the pixel-centre grid x_j = (2j + 1)/W − 1, y_i = (2i + 1)/H − 1.
///
/// # Shapes
/// `heatmap`: (B, 1, H, W) logits → (B, 2) as (x, y) in [−1, 1].
pub fn spatial_softmax(heatmap: &Tensor) -> Tensor {
    let (_, _, h, w) = heatmap.size4().expect("heatmap must be (B, 1, H, W)");
    let opts = (heatmap.kind(), heatmap.device());
    let xs = (Tensor::arange(w, opts) * 2.0 + 1.0) / (w as f64) - 1.0; // (W)
    let ys = (Tensor::arange(h, opts) * 2.0 + 1.0) / (h as f64) - 1.0; // (H)
    expected_position(heatmap, &xs, &ys)
}

/// The original implementation's spatial softmax (human-vision's `SpatialSoftmax`): the same
/// expectation on the corner-aligned grid x_j = 2j/(W − 1) − 1, y_i = 2i/(H − 1) − 1 (numpy's
/// `linspace(−1, 1, n)`, computed in float64 and rounded to float32 as there), which puts the
/// centres of the first and last pixels at ±1. For the same heatmap it is the pixel-centre
/// value times W/(W − 1) in x and H/(H − 1) in y.
///
/// # Shapes
/// `heatmap`: (B, 1, H, W) logits → (B, 2) as (x, y).
pub fn spatial_softmax_corners(heatmap: &Tensor) -> Tensor {
    let (_, _, h, w) = heatmap.size4().expect("heatmap must be (B, 1, H, W)");
    let (xs, ys) = (corner_grid(w), corner_grid(h));
    let on = |g: Vec<f32>| Tensor::from_slice(&g).to_kind(heatmap.kind()).to_device(heatmap.device());
    expected_position(heatmap, &on(xs), &on(ys))
}

/// numpy's `linspace(−1, 1, n)` in float64, as float32 (a single point is −1, as numpy's).
pub(crate) fn corner_grid(n: i64) -> Vec<f32> {
    if n == 1 {
        return vec![-1.0];
    }
    let step = 2.0 / (n - 1) as f64;
    (0..n).map(|j| if j == n - 1 { 1.0 } else { (-1.0 + j as f64 * step) as f32 }).collect()
}

/// E[x], E[y] of the softmax of `heatmap` (B, 1, H, W) over the grid `xs` (W), `ys` (H) → (B, 2).
fn expected_position(heatmap: &Tensor, xs: &Tensor, ys: &Tensor) -> Tensor {
    let (b, _, h, w) = heatmap.size4().expect("heatmap must be (B, 1, H, W)");
    let p = heatmap.reshape([b, h * w]).softmax(-1, heatmap.kind()).reshape([b, h, w]);
    let ex = (p.sum_dim_intlist([1i64].as_slice(), false, heatmap.kind()) * xs).sum_dim_intlist(
        [1i64].as_slice(),
        false,
        heatmap.kind(),
    ); // (B)
    let ey = (p.sum_dim_intlist([2i64].as_slice(), false, heatmap.kind()) * ys).sum_dim_intlist(
        [1i64].as_slice(),
        false,
        heatmap.kind(),
    ); // (B)
    Tensor::stack(&[ex, ey], 1)
}

/// The foveal crop: a `crop_h × crop_w` patch at native resolution centred on `centers`,
/// bilinear, zeros outside the image. Gradients reach `centers` unless they are detached by the
/// caller (the reference's ROI-align passes none).
///
/// # Shapes
/// `images`: (B, C, H, W); `centers`: (B, 2) as (x, y) in [−1, 1] → (B, C, crop_h, crop_w).
pub fn crop_at(images: &Tensor, centers: &Tensor, (crop_h, crop_w): (i64, i64)) -> Tensor {
    let (b, c, h, w) = images.size4().expect("images must be (B, C, H, W)");
    let kind = images.kind();
    let sx = crop_w as f64 / w as f64;
    let sy = crop_h as f64 / h as f64;
    let zeros = Tensor::zeros([b], (kind, images.device()));
    let cx = centers.select(1, 0);
    let cy = centers.select(1, 1);
    // theta (B, 2, 3): [[sx, 0, cx], [0, sy, cy]] maps crop coordinates to image coordinates.
    let row0 = Tensor::stack(&[zeros.shallow_clone() + sx, zeros.shallow_clone(), cx], 1);
    let row1 = Tensor::stack(&[zeros.shallow_clone(), zeros + sy, cy], 1);
    let theta = Tensor::stack(&[row0, row1], 1);
    let grid = Tensor::affine_grid_generator(&theta, [b, c, crop_h, crop_w], false); // (B, h, w, 2)
                                                                                     // interpolation 0 = bilinear, padding 0 = zeros.
    images.grid_sampler(&grid, 0, 0, false)
}

/// The original implementation's foveal crop: torchvision's `roi_align(images, boxes,
/// (crop_h, crop_w), spatial_scale = 1, sampling_ratio = −1, aligned = false)` on the box
/// [px − crop_w/2, py − crop_h/2, px + crop_w/2, py + crop_h/2] around px = (x + 1)/2·W,
/// py = (y + 1)/2·H, every step in float32 as there.
///
/// Output pixel (i, j) is the mean of g_y × g_x bilinear samples at x = x₁ + j·bin +
/// (s + ½)·bin/g (index coordinates: pixel k at k; so px − crop_w/2 + j + ½ when g = 1), with
/// g = ⌈box side / output side⌉: 1, or 2 where float32 rounding makes the side exceed the
/// output's. A sample more than one pixel outside the image is 0; within that pixel it takes
/// the edge value. No gradient reaches `centers`.
///
/// # Shapes
/// `images`: (B, C, H, W); `centers`: (B, 2) as (x, y) → (B, C, crop_h, crop_w).
pub fn roi_align_crop(images: &Tensor, centers: &Tensor, (crop_h, crop_w): (i64, i64)) -> Tensor {
    let (b, c, h, w) = images.size4().expect("images must be (B, C, H, W)");
    let centers: Vec<f32> =
        Vec::try_from(centers.detach().to_device(tch::Device::Cpu).to_kind(tch::Kind::Float).reshape([-1]))
            .expect("centers are (B, 2)");
    assert_eq!(centers.len() as i64, 2 * b, "centers must be (B, 2)");
    let xs: Vec<AxisSamples> = (0..b as usize).map(|k| AxisSamples::new(centers[2 * k], w, crop_w)).collect();
    let ys: Vec<AxisSamples> =
        (0..b as usize).map(|k| AxisSamples::new(centers[2 * k + 1], h, crop_h)).collect();
    let dev = images.device();
    // Rows, then columns: the bilinear weights and the in-range masks factor by axis.
    let (index, weight, taps) = AxisSamples::batch(&ys);
    let index = Tensor::from_slice(&index).to_device(dev).view([b, 1, crop_h * taps, 1]);
    let weight =
        Tensor::from_slice(&weight).to_kind(images.kind()).to_device(dev).view([b, 1, crop_h * taps, 1]);
    let rows = images.detach().gather(2, &index.expand([b, c, crop_h * taps, w], false), false) * weight;
    let rows = rows.view([b, c, crop_h, taps, w]).sum_dim_intlist([3i64].as_slice(), false, images.kind()); // (B, C, crop_h, W)
    let (index, weight, taps) = AxisSamples::batch(&xs);
    let index = Tensor::from_slice(&index).to_device(dev).view([b, 1, 1, crop_w * taps]);
    let weight =
        Tensor::from_slice(&weight).to_kind(images.kind()).to_device(dev).view([b, 1, 1, crop_w * taps]);
    let cols = rows.gather(3, &index.expand([b, c, crop_h, crop_w * taps], false), false) * weight;
    cols.view([b, c, crop_h, crop_w, taps]).sum_dim_intlist([4i64].as_slice(), false, images.kind())
}

/// One axis of one `roi_align` box: for each output position, its g samples' two bilinear
/// taps (pixel indices and weights, the 1/g of the mean and the in-range mask included).
struct AxisSamples {
    /// g samples per output position.
    per_output: usize,
    /// (output, sample, tap) pixel indices and weights, flattened.
    taps: Vec<(i64, f32)>,
}

impl AxisSamples {
    /// The box of side `out` around the gaze coordinate `centre` ∈ [−1, 1] on an axis of
    /// `size` pixels, as torchvision's CPU kernel computes it.
    fn new(centre: f32, size: i64, out: i64) -> Self {
        let p = (centre + 1.0) / 2.0 * size as f32;
        let half = out as f32 / 2.0;
        let (start, end) = (p - half, p + half);
        let side = (end - start).max(1.0);
        let bin = side / out as f32;
        let g = (side / out as f32).ceil().max(1.0) as usize;
        let mut taps = Vec::with_capacity(out as usize * g * 2);
        for o in 0..out {
            for s in 0..g {
                let x = start + o as f32 * bin + (s as f32 + 0.5) * bin / g as f32;
                let ((i0, w0), (i1, w1)) = bilinear_taps(x, size);
                taps.push((i0, w0 / g as f32));
                taps.push((i1, w1 / g as f32));
            }
        }
        AxisSamples { per_output: g, taps }
    }

    /// A batch's axes padded to the largest g (padding taps weigh 0): (indices, weights, taps
    /// per output position).
    fn batch(axes: &[AxisSamples]) -> (Vec<i64>, Vec<f32>, i64) {
        let g = axes.iter().map(|a| a.per_output).max().unwrap_or(1);
        let (mut index, mut weight) = (Vec::new(), Vec::new());
        for a in axes {
            for chunk in a.taps.chunks(2 * a.per_output) {
                for k in 0..2 * g {
                    let (i, w) = chunk.get(k).copied().unwrap_or((0, 0.0));
                    index.push(i);
                    weight.push(w);
                }
            }
        }
        (index, weight, 2 * g as i64)
    }
}

/// torchvision's `bilinear_interpolate` (roi_align, CPU) along one axis of `size` pixels: the
/// two taps at coordinate `x` (index coordinates), or zero weights beyond one pixel outside.
fn bilinear_taps(x: f32, size: i64) -> ((i64, f32), (i64, f32)) {
    if x < -1.0 || x > size as f32 {
        return ((0, 0.0), (0, 0.0));
    }
    let x = x.max(0.0);
    let low = x as i64;
    let (low, high, x) =
        if low >= size - 1 { (size - 1, size - 1, (size - 1) as f32) } else { (low, low + 1, x) };
    let frac = x - low as f32;
    ((low, 1.0 - frac), (high, frac))
}

/// Antialiased bilinear resize (`align_corners = false`): torchvision's `Resize` on a tensor,
/// which the original implementation applies to whole frames (its downscaled variant, and
/// frames of another size than it trained on).
///
/// # Shapes
/// `images`: (B, C, H, W) → (B, C, out_h, out_w).
pub fn resize_antialiased(images: &Tensor, (out_h, out_w): (i64, i64)) -> Tensor {
    images.internal_upsample_bilinear2d_aa([out_h, out_w], false, None, None)
}

/// Bilinear resize of whole images (the gaze branch's 48×64 input and the "downscaled"
/// variants), `align_corners = false`, no antialiasing (as the reference's interpolate).
///
/// # Shapes
/// `images`: (B, C, H, W) → (B, C, out_h, out_w).
pub fn resize(images: &Tensor, (out_h, out_w): (i64, i64)) -> Tensor {
    images.upsample_bilinear2d([out_h, out_w], false, None, None)
}

/// Sinusoidal embedding of (flow) times `t`: `[sin(t·f_k), cos(t·f_k)]` with
/// f_k = 10000^(−k/(d/2 − 1)), k = 0..d/2 — the DiT embedding. The reference feeds the raw
/// flow time t ∈ [0, 1]; `PolicyConfig::time_scale` scales it first.
///
/// # Shapes
/// `t`: (B) → (B, dim); `dim` even.
pub fn sinusoidal_embedding(t: &Tensor, dim: i64) -> Tensor {
    assert!(dim % 2 == 0 && dim >= 4, "embedding dim must be even and at least 4, got {dim}");
    let half = dim / 2;
    let opts = (t.kind(), t.device());
    let freqs = (Tensor::arange(half, opts) * (-(10000f64.ln()) / (half - 1) as f64)).exp(); // (half)
    let args = t.unsqueeze(1) * freqs.unsqueeze(0); // (B, half)
    Tensor::cat(&[args.sin(), args.cos()], 1)
}

/// Flow matching (rectified flow, σ = 0; t = 0 is noise, t = 1 is data): the point
/// `x_t = t·x₁ + (1 − t)·ε` on the straight path from noise to data.
///
/// # Shapes
/// `x1`, `noise`: (B, K, A); `t`: (B) → (B, K, A).
pub fn flow_point(x1: &Tensor, noise: &Tensor, t: &Tensor) -> Tensor {
    let t = t.reshape([-1, 1, 1]);
    &t * x1 + (1.0 - &t) * noise
}

/// The velocity the denoiser learns along the path: `x₁ − ε` (constant in t).
pub fn flow_target(x1: &Tensor, noise: &Tensor) -> Tensor {
    x1 - noise
}

/// Euler integration from noise at t = 0 to data at t = 1 in `steps` equal steps (6 in the
/// paper): `x ← x + v(x, t)/steps`.
///
/// `velocity(x, t)` gets `x` of the noise's shape and `t` as (B).
pub fn euler_sample(
    noise: &Tensor,
    steps: usize,
    mut velocity: impl FnMut(&Tensor, &Tensor) -> Tensor,
) -> Tensor {
    assert!(steps > 0, "at least one Euler step");
    let b = noise.size()[0];
    let dt = 1.0 / steps as f64;
    let mut x = noise.shallow_clone();
    for k in 0..steps {
        let t = Tensor::full([b], k as f64 * dt, (noise.kind(), noise.device()));
        x = &x + velocity(&x, &t) * dt;
    }
    x
}

/// RMSNorm without its learned gain: `x / sqrt(mean(x²) + eps)` over the last dimension
/// (the DiT's normalisation, SPEC §5).
///
/// # Shapes
/// `x`: (..., D) → (..., D).
pub fn rms_norm(x: &Tensor, eps: f64) -> Tensor {
    let ms = x.square().mean_dim([-1i64].as_slice(), true, x.kind());
    x * (ms + eps).rsqrt()
}

/// RMSNorm with a learned gain, as timm's `RmsNorm` (the original's blocks, ε 1e-5):
/// `x / sqrt(mean(x²) + eps) · gain`.
///
/// # Shapes
/// `x`: (..., D), `gain`: (D) → (..., D).
pub fn rms_norm_gain(x: &Tensor, gain: &Tensor, eps: f64) -> Tensor {
    rms_norm(x, eps) * gain
}

/// Rotary position embedding (RoPE) over the sequence dimension: each consecutive pair of
/// features `(x₂ᵢ, x₂ᵢ₊₁)` at position `p` is rotated by the angle `p · θᵢ`, θᵢ = 10000^(−2i/D).
/// Applied to queries and keys, it makes attention depend on relative positions only.
///
/// # Shapes
/// `x`: (B, heads, K, D) with D even → same.
pub fn rotary_embedding(x: &Tensor) -> Tensor {
    let (_, _, k, d) = x.size4().expect("x must be (B, heads, K, D)");
    assert!(d % 2 == 0, "rotary embedding needs an even feature size, got {d}");
    let opts = (x.kind(), x.device());
    let theta = (Tensor::arange(d / 2, opts) * (-2.0 * 10000f64.ln() / d as f64)).exp(); // (D/2)
    let angles = Tensor::arange(k, opts).unsqueeze(1) * theta.unsqueeze(0); // (K, D/2)
    rotate_pairs(x, &angles)
}

/// The original implementation's RoPE (human-vision's `RotaryPosEmbed`, built over the model
/// width rather than a head's): the frequencies θⱼ = 1/10000^(2j/(heads·D)) run on across the
/// heads, so head h's pair i turns by p·θ_{h·D/2 + i} and each head has its own band (head 0
/// the fastest). The same rotation as [`rotary_embedding`] otherwise.
///
/// # Shapes
/// `x`: (B, heads, K, D) with D even → same.
pub fn rotary_embedding_full_width(x: &Tensor) -> Tensor {
    let (_, heads, k, d) = x.size4().expect("x must be (B, heads, K, D)");
    assert!(d % 2 == 0, "rotary embedding needs an even feature size, got {d}");
    let width = heads * d;
    let theta: Vec<f32> =
        (0..width / 2).map(|j| 1.0 / 10000f32.powf((2 * j) as f32 / width as f32)).collect();
    let opts = (x.kind(), x.device());
    let theta = Tensor::from_slice(&theta).to_kind(x.kind()).to_device(x.device()).view([heads, 1, d / 2]);
    let angles = Tensor::arange(k, opts).view([1, k, 1]) * theta; // (heads, K, D/2)
    rotate_pairs(x, &angles)
}

/// Rotates each pair `(x₂ᵢ, x₂ᵢ₊₁)` of `x` (B, heads, K, D) by `angles`, (K, D/2) or
/// (heads, K, D/2).
fn rotate_pairs(x: &Tensor, angles: &Tensor) -> Tensor {
    let (b, h, k, d) = x.size4().expect("x must be (B, heads, K, D)");
    let (cos, sin) = (angles.cos(), angles.sin());
    let pairs = x.reshape([b, h, k, d / 2, 2]);
    let (x0, x1) = (pairs.select(-1, 0), pairs.select(-1, 1)); // (B, heads, K, D/2)
    let r0 = &x0 * &cos - &x1 * &sin;
    let r1 = &x0 * &sin + &x1 * &cos;
    Tensor::stack(&[r0, r1], -1).reshape([b, h, k, d])
}

/// Min–max normalisation to [−1, 1] per component (state and action, SPEC §5); components
/// with max = min map to 0.
pub fn normalize_min_max(x: &Tensor, min: &Tensor, max: &Tensor) -> Tensor {
    let range = (max - min).clamp_min(1e-8);
    ((x - min) / range) * 2.0 - 1.0
}

/// The original implementation's min–max normalisation (LeRobot's `Normalize`):
/// `(x − min)/(max − min + 1e-8)·2 − 1`.
pub fn normalize_min_max_lerobot(x: &Tensor, min: &Tensor, max: &Tensor) -> Tensor {
    ((x - min) / ((max - min) + 1e-8)) * 2.0 - 1.0
}

/// The inverse of [`normalize_min_max`].
pub fn unnormalize_min_max(x: &Tensor, min: &Tensor, max: &Tensor) -> Tensor {
    let range = (max - min).clamp_min(1e-8);
    (x + 1.0) / 2.0 * range + min
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Kind;

    fn v(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.flatten(0, -1).to_kind(Kind::Float)).unwrap()
    }

    fn close(a: &[f32], b: &[f32], tol: f32) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() < tol)
    }

    #[test]
    fn spatial_softmax_by_hand() {
        // 2x2 heatmap, all mass on the bottom-right pixel: its centre is (0.5, 0.5).
        let hm = Tensor::from_slice(&[-1e4f32, -1e4, -1e4, 0.0]).reshape([1, 1, 2, 2]);
        assert!(close(&v(&spatial_softmax(&hm)), &[0.5, 0.5], 1e-5));
        // Uniform 1x4: the mean of x = -0.75, -0.25, 0.25, 0.75 is 0; y of a 1-row map is 0.
        let hm = Tensor::zeros([1, 1, 1, 4], (Kind::Float, tch::Device::Cpu));
        assert!(close(&v(&spatial_softmax(&hm)), &[0.0, 0.0], 1e-6));
        // Logits (0, ln 3) on a 1x2 map: probabilities 1/4, 3/4 → x = -0.5/4 + 1.5/4 = 0.25.
        let hm = Tensor::from_slice(&[0.0f32, 3f32.ln()]).reshape([1, 1, 1, 2]);
        assert!(close(&v(&spatial_softmax(&hm)), &[0.25, 0.0], 1e-6));
    }

    #[test]
    fn corner_grid_softmax_by_hand() {
        // All mass on the bottom-right pixel of a 2×3 map: its centre is (1, 1) on the corner
        // grid (the pixel-centre grid says (2/3, 1/2)).
        let mut logits = vec![-1e4f32; 6];
        logits[5] = 0.0;
        let hm = Tensor::from_slice(&logits).reshape([1, 1, 2, 3]);
        assert!(close(&v(&spatial_softmax_corners(&hm)), &[1.0, 1.0], 1e-5));
        assert!(close(&v(&spatial_softmax(&hm)), &[2.0 / 3.0, 0.5], 1e-5));
        // Any heatmap: the corner value is the pixel-centre value times W/(W − 1), H/(H − 1).
        let hm = Tensor::randn([3, 1, 48, 64], (Kind::Float, tch::Device::Cpu));
        let scaled = spatial_softmax(&hm) * Tensor::from_slice(&[64.0f32 / 63.0, 48.0 / 47.0]);
        assert!(close(&v(&spatial_softmax_corners(&hm)), &v(&scaled), 1e-5));
        assert_eq!(corner_grid(5), vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
    }

    #[test]
    fn roi_align_crop_by_hand() {
        // 4×4 image, pixel (i, j) = 10i + j; a 2×2 crop at the centre: the box [1, 3] on both
        // axes, samples at 1.5 and 2.5 (index coordinates).
        let img = (Tensor::arange(4, (Kind::Float, tch::Device::Cpu)).view([4, 1]) * 10.0
            + Tensor::arange(4, (Kind::Float, tch::Device::Cpu)).view([1, 4]))
        .view([1, 1, 4, 4]);
        let at = |x: f32, y: f32| v(&roi_align_crop(&img, &Tensor::from_slice(&[x, y]).view([1, 2]), (2, 2)));
        assert!(close(&at(0.0, 0.0), &[16.5, 17.5, 26.5, 27.5], 1e-5));
        // At the bottom-right corner: samples at 3.5 take the edge pixel (within one pixel
        // outside), samples at 4.5 are 0 (beyond it).
        assert!(close(&at(1.0, 1.0), &[33.0, 0.0, 0.0, 0.0], 1e-5));
    }

    #[test]
    fn roi_align_crop_matches_torchvision_where_rounding_doubles_the_samples() {
        // Recorded with torchvision 0.26 (`roi_align(img, box, (4, 8), 1.0, -1, False)`): at
        // x = 0.505 the float32 box is 8.000001 wide, so each column averages 2 samples; at
        // y = 0.9 the box reaches past the bottom edge.
        let img =
            (Tensor::arange(12 * 16, (Kind::Int64, tch::Device::Cpu)) * 7).remainder(23).to_kind(Kind::Float);
        let img = img.view([1, 1, 12, 16]);
        let got = v(&roi_align_crop(&img, &Tensor::from_slice(&[0.505f32, 0.9]).view([1, 2]), (4, 8)));
        let want = [
            7.080001, 14.080001, 8.660002, 5.0800076, 12.080008, 17.838, 12.601985, 6.300001, 4.080001,
            11.080001, 16.837997, 11.601985, 9.080008, 16.080008, 10.659986, 3.3000011, 3.7799997, 10.78,
            17.779999, 12.359985, 8.780006, 15.780006, 10.359985, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
            0.0,
        ];
        assert!(close(&got, &want, 1e-4), "{got:?}");
        let x_axis = AxisSamples::new(0.505, 16, 8);
        assert_eq!(x_axis.per_output, 2, "the case must take the two-sample path");
    }

    #[test]
    fn antialiased_resize_by_hand() {
        // 4 → 2 pixels: the triangle filter widened ×2 gives the first output pixel the weights
        // 0.75, 0.75, 0.25 on pixels 0, 1, 2 (normalised): (0·0.75 + 2·0.75 + 4·0.25)/1.75.
        let img = Tensor::from_slice(&[0.0f32, 2.0, 4.0, 6.0]).reshape([1, 1, 1, 4]);
        assert!(close(&v(&resize_antialiased(&img, (1, 2))), &[2.5 / 1.75, 8.0 / 1.75], 1e-5));
        let ones = Tensor::ones([1, 3, 240, 320], (Kind::Float, tch::Device::Cpu));
        assert!(close(&v(&resize_antialiased(&ones, (53, 71)).mean(Kind::Float)), &[1.0], 1e-6));
    }

    /// Bilinear sample of a (H, W) single-channel image at continuous pixel coordinates
    /// (pixel centres at i + 0.5), zero outside: the reference for `crop_at`.
    fn manual_sample(img: &[f32], h: usize, w: usize, x: f32, y: f32) -> f32 {
        let (fx, fy) = (x - 0.5, y - 0.5);
        let (x0, y0) = (fx.floor() as i64, fy.floor() as i64);
        let (tx, ty) = (fx - x0 as f32, fy - y0 as f32);
        let at = |yy: i64, xx: i64| {
            if xx < 0 || yy < 0 || xx >= w as i64 || yy >= h as i64 {
                0.0
            } else {
                img[yy as usize * w + xx as usize]
            }
        };
        let top = at(y0, x0) * (1.0 - tx) + at(y0, x0 + 1) * tx;
        let bottom = at(y0 + 1, x0) * (1.0 - tx) + at(y0 + 1, x0 + 1) * tx;
        top * (1.0 - ty) + bottom * ty
    }

    #[test]
    fn crop_matches_a_manual_bilinear_crop_with_zeros_outside() {
        let (h, w) = (6usize, 8usize);
        let img: Vec<f32> = (0..h * w).map(|i| (i * 7 % 23) as f32).collect();
        let images = Tensor::from_slice(&img).reshape([1, 1, h as i64, w as i64]);
        // Centre near the top-right corner, off the pixel grid, so part of the crop is outside.
        let (cx, cy) = (0.8f32, -0.7f32);
        let centers = Tensor::from_slice(&[cx, cy]).reshape([1, 2]);
        let (ch, cw) = (3usize, 4usize);
        let got = v(&crop_at(&images, &centers, (ch as i64, cw as i64)));
        // Crop pixel (i, j) samples the image at centre + (j + 0.5 - cw/2, i + 0.5 - ch/2) px.
        let (px, py) = ((cx + 1.0) / 2.0 * w as f32, (cy + 1.0) / 2.0 * h as f32);
        let mut want = Vec::new();
        for i in 0..ch {
            for j in 0..cw {
                want.push(manual_sample(
                    &img,
                    h,
                    w,
                    px + j as f32 + 0.5 - cw as f32 / 2.0,
                    py + i as f32 + 0.5 - ch as f32 / 2.0,
                ));
            }
        }
        assert!(close(&got, &want, 1e-4), "{got:?} vs {want:?}");
        // The rightmost crop column samples beyond the last pixel centre: it blends with zeros.
        let last_x = px + (cw - 1) as f32 + 0.5 - cw as f32 / 2.0;
        assert!(last_x > w as f32 - 0.5, "the case must reach outside the image ({last_x})");
    }

    #[test]
    fn crop_passes_gradients_to_the_centre_unless_detached() {
        let images = Tensor::rand([1, 3, 12, 16], (Kind::Float, tch::Device::Cpu));
        let centers = Tensor::from_slice(&[0.1f32, -0.2]).reshape([1, 2]).set_requires_grad(true);
        crop_at(&images, &centers, (4, 4)).sum(Kind::Float).backward();
        assert!(centers.grad().abs().sum(Kind::Float).double_value(&[]) > 0.0);
    }

    #[test]
    fn resize_halves_by_averaging_and_keeps_constants() {
        let img = Tensor::from_slice(&[0.0f32, 2.0, 4.0, 6.0]).reshape([1, 1, 2, 2]);
        assert!(close(&v(&resize(&img, (1, 1))), &[3.0], 1e-6));
        let ones = Tensor::ones([1, 3, 240, 320], (Kind::Float, tch::Device::Cpu));
        assert_eq!(resize(&ones, (48, 64)).size(), vec![1, 3, 48, 64]);
        assert!(close(&v(&resize(&ones, (48, 64)).mean(Kind::Float)), &[1.0], 1e-6));
    }

    #[test]
    fn time_embedding_by_hand() {
        // dim 4: freqs (1, 1e-4); t = 0 → (sin 0, sin 0, cos 0, cos 0).
        let e = sinusoidal_embedding(&Tensor::from_slice(&[0.0f32, 0.5, 500.0]), 4);
        assert_eq!(e.size(), vec![3, 4]);
        let e = v(&e);
        assert!(close(&e[..4], &[0.0, 0.0, 1.0, 1.0], 1e-6));
        // t = 0.5 (raw, the reference's): args (0.5, 5e-5).
        assert!(close(&e[4..8], &[0.5f32.sin(), 5e-5f32.sin(), 0.5f32.cos(), 5e-5f32.cos()], 1e-6));
        // t = 500 (0.5 at fovea's first time scale of 1000): args (500, 0.05).
        assert!(close(&e[8..], &[500f32.sin(), 0.05f32.sin(), 500f32.cos(), 0.05f32.cos()], 1e-4));
    }

    #[test]
    fn flow_path_target_and_euler_by_hand() {
        let x1 = Tensor::from_slice(&[2.0f32, -4.0]).reshape([1, 1, 2]);
        let eps = Tensor::from_slice(&[0.0f32, 4.0]).reshape([1, 1, 2]);
        let t = Tensor::from_slice(&[0.25f32]);
        assert!(close(&v(&flow_point(&x1, &eps, &t)), &[0.5, 2.0], 1e-6));
        assert!(close(&v(&flow_target(&x1, &eps)), &[2.0, -8.0], 1e-6));
        // With the true straight-path velocity, Euler lands on the data exactly in 6 steps.
        let target = flow_target(&x1, &eps);
        let out = euler_sample(&eps, 6, |_, _| target.shallow_clone());
        assert!(close(&v(&out), &[2.0, -4.0], 1e-5));
        // Steps see t = 0, 1/6, ..., 5/6.
        let mut seen = Vec::new();
        let _ = euler_sample(&eps, 6, |x, t| {
            seen.push(t.double_value(&[0]));
            x.zeros_like()
        });
        assert!(seen.iter().enumerate().all(|(k, t)| (t - k as f64 / 6.0).abs() < 1e-6), "{seen:?}");
    }

    #[test]
    fn rms_norm_by_hand() {
        // (3, 4): mean of squares 12.5 → divide by sqrt(12.5).
        let x = Tensor::from_slice(&[3.0f32, 4.0]).reshape([1, 2]);
        let r = 12.5f32.sqrt();
        assert!(close(&v(&rms_norm(&x, 0.0)), &[3.0 / r, 4.0 / r], 1e-6));
    }

    #[test]
    fn rotary_embedding_by_hand() {
        // D = 2: θ₀ = 1, so position p rotates (1, 0) by p radians.
        let x = Tensor::from_slice(&[1.0f32, 0.0, 1.0, 0.0, 1.0, 0.0]).reshape([1, 1, 3, 2]);
        let got = v(&rotary_embedding(&x));
        let want = [1.0, 0.0, 1f32.cos(), 1f32.sin(), 2f32.cos(), 2f32.sin()];
        assert!(close(&got, &want, 1e-6), "{got:?}");
        // Relative positions only: q·k between positions (p, p + 1) is the same for every p.
        let q = Tensor::from_slice(&[0.3f32, -0.7, 0.2, 0.9]).reshape([1, 1, 1, 4]).repeat([1, 1, 4, 1]);
        let rq = rotary_embedding(&q);
        let dot = |i: i64, j: i64| (rq.select(2, i) * rq.select(2, j)).sum(Kind::Float).double_value(&[]);
        assert!((dot(0, 1) - dot(2, 3)).abs() < 1e-6);
    }

    #[test]
    fn full_width_rotary_gives_each_head_its_band() {
        // 2 heads of width 2 (model width 4): θ = (1, 10000^(−1/2) = 0.01), head h turns by
        // p·θ_h.
        let x = Tensor::from_slice(&[1.0f32, 0.0]).reshape([1, 1, 1, 2]).repeat([1, 2, 2, 1]); // (1, 2, 2, 2)
        let got = v(&rotary_embedding_full_width(&x));
        let want = [1.0, 0.0, 1f32.cos(), 1f32.sin(), 1.0, 0.0, 0.01f32.cos(), 0.01f32.sin()];
        assert!(close(&got, &want, 1e-6), "{got:?}");
        // One head: the per-head embedding.
        let x = Tensor::randn([2, 1, 5, 8], (Kind::Float, tch::Device::Cpu));
        assert!(close(&v(&rotary_embedding_full_width(&x)), &v(&rotary_embedding(&x)), 1e-5));
    }

    #[test]
    fn rms_norm_gain_and_lerobot_normalisation_by_hand() {
        let x = Tensor::from_slice(&[3.0f32, 4.0]).reshape([1, 2]);
        let r = 12.5f32.sqrt();
        let gain = Tensor::from_slice(&[2.0f32, 0.5]);
        assert!(close(&v(&rms_norm_gain(&x, &gain, 0.0)), &[6.0 / r, 2.0 / r], 1e-6));
        let (min, max) = (Tensor::from_slice(&[0.0f32, 5.0]), Tensor::from_slice(&[2.0f32, 5.0]));
        // A zero range gives −1 (x − min = 0), not a division by zero.
        let n = normalize_min_max_lerobot(&Tensor::from_slice(&[1.0f32, 5.0]), &min, &max);
        assert!(close(&v(&n), &[0.0, -1.0], 1e-6));
    }

    #[test]
    fn min_max_normalisation_round_trips() {
        let min = Tensor::from_slice(&[0.0f32, -1.0, 5.0]);
        let max = Tensor::from_slice(&[2.0f32, 1.0, 5.0]);
        let x = Tensor::from_slice(&[1.0f32, 1.0, 5.0]);
        let n = normalize_min_max(&x, &min, &max);
        assert!(close(&v(&n), &[0.0, 1.0, -1.0], 1e-6));
        assert!(close(&v(&unnormalize_min_max(&n, &min, &max)), &[1.0, 1.0, 5.0], 1e-5));
    }
}
