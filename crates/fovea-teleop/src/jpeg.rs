//! JPEG encoding of the streamed images (pure Rust, SIMD where the CPU has it).

use crate::TeleopError;
use fovea_sim::Image;

/// `image` as a baseline JPEG of `quality` 1..=100 (4:2:0 below 90).
pub fn encode(image: &Image, quality: u8) -> Result<Vec<u8>, TeleopError> {
    let (w, h) = (image.width, image.height);
    if w > u16::MAX as u32 || h > u16::MAX as u32 {
        return Err(TeleopError::Config(format!("image {w}x{h} is too large for JPEG")));
    }
    let mut out = Vec::with_capacity((w * h / 4) as usize);
    jpeg_encoder::Encoder::new(&mut out, quality)
        .encode(&image.rgb, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
        .map_err(|e| TeleopError::Config(format!("JPEG encoding failed: {e}")))?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_is_a_jpeg_that_shrinks_with_quality() {
        let mut img = Image::black(64, 48);
        for (i, v) in img.rgb.iter_mut().enumerate() {
            *v = (i * 7 % 251) as u8;
        }
        let hi = encode(&img, 95).unwrap();
        let lo = encode(&img, 20).unwrap();
        assert_eq!(&hi[..2], &[0xFF, 0xD8], "SOI marker");
        assert_eq!(&hi[hi.len() - 2..], &[0xFF, 0xD9], "EOI marker");
        assert!(lo.len() < hi.len(), "{} vs {}", lo.len(), hi.len());
    }
}
