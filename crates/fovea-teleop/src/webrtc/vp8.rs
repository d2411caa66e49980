//! VP8 through libvpx (the `env-libvpx-sys` bindings; `libvpx-dev` at build time): the video
//! codec of the WebRTC link. One encoder per eye, tuned for live teleoperation (real-time
//! deadline, constant bit rate, no look-ahead, one thread, keyframes on request), and a
//! decoder for the tests and the in-process peer.
//!
//! Images are RGB (rows of `width·3` bytes); the codec works on I420, to which [`rgb_to_i420`]
//! converts with BT.601 limited-range coefficients, as browsers and PyAV assume for VP8.

use crate::TeleopError;
use std::mem::MaybeUninit;
use std::ptr;
use vpx_sys as vpx;

/// The RTP clock of video: 90 kHz.
pub const RTP_CLOCK_HZ: u32 = 90_000;

/// How an eye's stream is encoded.
#[derive(Clone, Debug, PartialEq)]
pub struct Vp8Config {
    /// Width in pixels (even).
    pub width: u32,
    /// Height in pixels (even).
    pub height: u32,
    /// Target bit rate, kbit/s (500: aiortc's default per stream).
    pub bitrate_kbps: u32,
    /// libvpx's speed setting for real time, −16..16: higher is faster and worse (−6).
    pub cpu_used: i32,
    /// Longest run of frames without a keyframe (keyframes also come on request).
    pub keyframe_max_distance: u32,
}

impl Vp8Config {
    /// The link's defaults at `width × height`.
    pub fn new(width: u32, height: u32) -> Self {
        Vp8Config { width, height, bitrate_kbps: 500, cpu_used: -6, keyframe_max_distance: 3000 }
    }
}

/// One encoded frame.
#[derive(Clone, Debug, PartialEq)]
pub struct EncodedFrame {
    /// The VP8 bitstream of the frame.
    pub data: Vec<u8>,
    /// Whether it is a keyframe (decodable on its own).
    pub keyframe: bool,
}

fn codec_error(what: &str, code: vpx::vpx_codec_err_t) -> TeleopError {
    TeleopError::Codec(format!("libvpx {what}: error {}", code as i32))
}

/// RGB → I420 (planar Y, then U and V at half resolution), BT.601 limited range: Y in 16..235,
/// U and V in 16..240, chroma the mean of each 2×2 block.
///
/// `rgb`: `width·height·3` bytes; `out`: `width·height·3/2` bytes. Sides must be even.
pub fn rgb_to_i420(rgb: &[u8], width: usize, height: usize, out: &mut [u8]) {
    assert!(
        width.is_multiple_of(2) && height.is_multiple_of(2),
        "I420 needs even sides, got {width}×{height}"
    );
    assert_eq!(rgb.len(), width * height * 3, "rgb must be width·height·3 bytes");
    assert_eq!(out.len(), width * height * 3 / 2, "out must be width·height·3/2 bytes");
    let (y_plane, chroma) = out.split_at_mut(width * height);
    let (u_plane, v_plane) = chroma.split_at_mut(width * height / 4);
    let luma = |r: i32, g: i32, b: i32| ((66 * r + 129 * g + 25 * b + 128) >> 8) + 16;
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        y_plane[i] = luma(px[0] as i32, px[1] as i32, px[2] as i32) as u8;
    }
    for cy in 0..height / 2 {
        for cx in 0..width / 2 {
            let (mut r, mut g, mut b) = (0i32, 0i32, 0i32);
            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let p = ((2 * cy + dy) * width + 2 * cx + dx) * 3;
                r += rgb[p] as i32;
                g += rgb[p + 1] as i32;
                b += rgb[p + 2] as i32;
            }
            let (r, g, b) = ((r + 2) / 4, (g + 2) / 4, (b + 2) / 4);
            let i = cy * (width / 2) + cx;
            u_plane[i] = (((-38 * r - 74 * g + 112 * b + 128) >> 8) + 128) as u8;
            v_plane[i] = (((112 * r - 94 * g - 18 * b + 128) >> 8) + 128) as u8;
        }
    }
}

/// A libvpx VP8 encoder for one stream.
pub struct Vp8Encoder {
    config: Vp8Config,
    ctx: Box<vpx::vpx_codec_ctx_t>,
    /// The I420 frame libvpx reads (`image` points into it; never reallocated).
    i420: Vec<u8>,
    image: Box<vpx::vpx_image_t>,
}

// SAFETY: the encoder owns its libvpx context and buffers and is used from one thread at a
// time (`&mut self`); libvpx keeps no thread-local state.
unsafe impl Send for Vp8Encoder {}

impl Vp8Encoder {
    /// An encoder for `config`.
    pub fn new(config: Vp8Config) -> Result<Self, TeleopError> {
        let (w, h) = (config.width, config.height);
        if w == 0 || h == 0 || !w.is_multiple_of(2) || !h.is_multiple_of(2) {
            return Err(TeleopError::Config(format!(
                "VP8 frames must have even, non-zero sides; got {w}×{h}"
            )));
        }
        // SAFETY: libvpx fills `cfg` with its defaults before we read it; `ctx` is initialised
        // by vpx_codec_enc_init_ver and destroyed in Drop; `image` wraps `i420`, which lives as
        // long as the encoder and is never resized.
        unsafe {
            let iface = vpx::vpx_codec_vp8_cx();
            let mut cfg = MaybeUninit::<vpx::vpx_codec_enc_cfg_t>::zeroed().assume_init();
            let rc = vpx::vpx_codec_enc_config_default(iface, &mut cfg, 0);
            if rc != vpx::VPX_CODEC_OK {
                return Err(codec_error("default configuration", rc));
            }
            cfg.g_w = w;
            cfg.g_h = h;
            cfg.g_timebase = vpx::vpx_rational { num: 1, den: RTP_CLOCK_HZ as i32 };
            cfg.g_threads = 1;
            cfg.g_lag_in_frames = 0;
            cfg.g_error_resilient = vpx::VPX_ERROR_RESILIENT_DEFAULT;
            cfg.rc_end_usage = vpx::vpx_rc_mode::VPX_CBR;
            cfg.rc_target_bitrate = config.bitrate_kbps;
            cfg.rc_min_quantizer = 2;
            cfg.rc_max_quantizer = 56;
            cfg.rc_undershoot_pct = 100;
            cfg.rc_overshoot_pct = 15;
            cfg.rc_buf_initial_sz = 500;
            cfg.rc_buf_optimal_sz = 600;
            cfg.rc_buf_sz = 1000;
            cfg.kf_mode = vpx::vpx_kf_mode::VPX_KF_AUTO;
            cfg.kf_max_dist = config.keyframe_max_distance;
            let mut ctx = Box::new(MaybeUninit::<vpx::vpx_codec_ctx_t>::zeroed().assume_init());
            let rc =
                vpx::vpx_codec_enc_init_ver(&mut *ctx, iface, &cfg, 0, vpx::VPX_ENCODER_ABI_VERSION as i32);
            if rc != vpx::VPX_CODEC_OK {
                return Err(codec_error("encoder initialisation", rc));
            }
            let controls = [
                (vpx::vp8e_enc_control_id::VP8E_SET_CPUUSED as i32, config.cpu_used),
                (vpx::vp8e_enc_control_id::VP8E_SET_NOISE_SENSITIVITY as i32, 0),
                (vpx::vp8e_enc_control_id::VP8E_SET_TOKEN_PARTITIONS as i32, 0),
            ];
            for (id, value) in controls {
                let rc = vpx::vpx_codec_control_(&mut *ctx, id, value as std::os::raw::c_int);
                if rc != vpx::VPX_CODEC_OK {
                    vpx::vpx_codec_destroy(&mut *ctx);
                    return Err(codec_error("encoder control", rc));
                }
            }
            let mut i420 = vec![0u8; (w * h * 3 / 2) as usize];
            let mut image = Box::new(MaybeUninit::<vpx::vpx_image_t>::zeroed().assume_init());
            let wrapped = vpx::vpx_img_wrap(
                &mut *image,
                vpx::vpx_img_fmt::VPX_IMG_FMT_I420,
                w,
                h,
                1,
                i420.as_mut_ptr(),
            );
            if wrapped.is_null() {
                vpx::vpx_codec_destroy(&mut *ctx);
                return Err(TeleopError::Codec("libvpx could not wrap the I420 buffer".into()));
            }
            Ok(Vp8Encoder { config, ctx, i420, image })
        }
    }

    /// The stream's settings.
    pub fn config(&self) -> &Vp8Config {
        &self.config
    }

    /// Encodes one RGB image (`width·height·3` bytes) shown at `pts` (RTP clock, 90 kHz) for
    /// `duration` ticks of it; `keyframe` forces a keyframe (a new receiver, a lost picture).
    /// Returns the frame, or `None` where the rate control dropped it.
    pub fn encode(
        &mut self,
        rgb: &[u8],
        pts: i64,
        duration: u64,
        keyframe: bool,
    ) -> Result<Option<EncodedFrame>, TeleopError> {
        let (w, h) = (self.config.width as usize, self.config.height as usize);
        if rgb.len() != w * h * 3 {
            return Err(TeleopError::Config(format!(
                "a {w}×{h} stream was given {} bytes, not an RGB image of that size",
                rgb.len()
            )));
        }
        rgb_to_i420(rgb, w, h, &mut self.i420);
        let flags = if keyframe { vpx::VPX_EFLAG_FORCE_KF as vpx::vpx_enc_frame_flags_t } else { 0 };
        // SAFETY: `ctx` is an initialised encoder and `image` wraps `i420`, both owned by self;
        // the packets libvpx returns are valid until the next call into the encoder, and are
        // copied out before it.
        unsafe {
            let rc = vpx::vpx_codec_encode(
                &mut *self.ctx,
                &*self.image,
                pts,
                duration as std::os::raw::c_ulong,
                flags,
                vpx::VPX_DL_REALTIME as std::os::raw::c_ulong,
            );
            if rc != vpx::VPX_CODEC_OK {
                return Err(codec_error("encode", rc));
            }
            let mut iter: vpx::vpx_codec_iter_t = ptr::null();
            let mut frame = None;
            loop {
                let packet = vpx::vpx_codec_get_cx_data(&mut *self.ctx, &mut iter);
                if packet.is_null() {
                    break;
                }
                if (*packet).kind == vpx::vpx_codec_cx_pkt_kind::VPX_CODEC_CX_FRAME_PKT {
                    let f = (*packet).data.frame;
                    let data = std::slice::from_raw_parts(f.buf as *const u8, f.sz as usize).to_vec();
                    frame = Some(EncodedFrame { data, keyframe: f.flags & vpx::VPX_FRAME_IS_KEY != 0 });
                }
            }
            Ok(frame)
        }
    }
}

impl Drop for Vp8Encoder {
    fn drop(&mut self) {
        // SAFETY: `ctx` was initialised in `new` and is destroyed once.
        unsafe {
            vpx::vpx_codec_destroy(&mut *self.ctx);
        }
    }
}

/// A libvpx VP8 decoder: frames back to I420 (the tests and the in-process peer).
pub struct Vp8Decoder {
    ctx: Box<vpx::vpx_codec_ctx_t>,
}

// SAFETY: as for the encoder: owned context, used through `&mut self`.
unsafe impl Send for Vp8Decoder {}

/// A decoded picture.
#[derive(Clone, Debug, PartialEq)]
pub struct DecodedFrame {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// I420 planes, tightly packed: Y (`width·height`), then U and V.
    pub i420: Vec<u8>,
}

impl Vp8Decoder {
    /// A decoder.
    pub fn new() -> Result<Self, TeleopError> {
        // SAFETY: `ctx` is initialised by vpx_codec_dec_init_ver and destroyed in Drop.
        unsafe {
            let mut ctx = Box::new(MaybeUninit::<vpx::vpx_codec_ctx_t>::zeroed().assume_init());
            let rc = vpx::vpx_codec_dec_init_ver(
                &mut *ctx,
                vpx::vpx_codec_vp8_dx(),
                ptr::null(),
                0,
                vpx::VPX_DECODER_ABI_VERSION as i32,
            );
            if rc != vpx::VPX_CODEC_OK {
                return Err(codec_error("decoder initialisation", rc));
            }
            Ok(Vp8Decoder { ctx })
        }
    }

    /// Decodes one frame's bitstream; `None` when it yields no picture.
    pub fn decode(&mut self, data: &[u8]) -> Result<Option<DecodedFrame>, TeleopError> {
        // SAFETY: `ctx` is an initialised decoder; the image libvpx returns is valid until the
        // next decode and is copied out before it, row by row within its strides.
        unsafe {
            let rc =
                vpx::vpx_codec_decode(&mut *self.ctx, data.as_ptr(), data.len() as u32, ptr::null_mut(), 0);
            if rc != vpx::VPX_CODEC_OK {
                return Err(codec_error("decode", rc));
            }
            let mut iter: vpx::vpx_codec_iter_t = ptr::null();
            let image = vpx::vpx_codec_get_frame(&mut *self.ctx, &mut iter);
            if image.is_null() {
                return Ok(None);
            }
            let img = &*image;
            let (w, h) = (img.d_w as usize, img.d_h as usize);
            let mut i420 = Vec::with_capacity(w * h * 3 / 2);
            for (plane, (pw, ph)) in [(w, h), (w.div_ceil(2), h.div_ceil(2)), (w.div_ceil(2), h.div_ceil(2))]
                .into_iter()
                .enumerate()
            {
                let stride = img.stride[plane] as usize;
                for row in 0..ph {
                    let start = img.planes[plane].add(row * stride);
                    i420.extend_from_slice(std::slice::from_raw_parts(start, pw));
                }
            }
            Ok(Some(DecodedFrame { width: w, height: h, i420 }))
        }
    }
}

impl Drop for Vp8Decoder {
    fn drop(&mut self) {
        // SAFETY: `ctx` was initialised in `new` and is destroyed once.
        unsafe {
            vpx::vpx_codec_destroy(&mut *self.ctx);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_to_i420_by_hand() {
        // A 2×2 image: white, black, red, blue. Y: 235 for white, 16 for black,
        // (66·255 + 128 >> 8) + 16 = 82 for red, (25·255 + 128 >> 8) + 16 = 41 for blue.
        let rgb = [255, 255, 255, 0, 0, 0, 255, 0, 0, 0, 0, 255];
        let mut out = [0u8; 6];
        rgb_to_i420(&rgb, 2, 2, &mut out);
        assert_eq!(&out[..4], &[235, 16, 82, 41]);
        // Chroma of the mean (128, 64, 128): U = ((−38·128 − 74·64 + 112·128 + 128) >> 8) + 128
        // = (4864 >> 8) + 128 = 147, V = ((112·128 − 94·64 − 18·128 + 128) >> 8) + 128 = 152.
        assert_eq!(&out[4..], &[147, 152]);
        // Grey stays grey: chroma 128.
        let grey = [100u8; 12];
        rgb_to_i420(&grey, 2, 2, &mut out);
        assert_eq!(&out[4..], &[128, 128]);
    }

    /// A moving pattern: smooth gradients and a bright square at `t`.
    fn scene(w: usize, h: usize, t: usize) -> Vec<u8> {
        let mut rgb = vec![0u8; w * h * 3];
        for y in 0..h {
            for x in 0..w {
                let p = (y * w + x) * 3;
                rgb[p] = (x * 255 / w) as u8;
                rgb[p + 1] = (y * 255 / h) as u8;
                rgb[p + 2] = 90;
                if (x + w - 4 * t % w) % w < 40 && y > h / 3 && y < h / 3 + 40 {
                    rgb[p..p + 3].copy_from_slice(&[250, 250, 250]);
                }
            }
        }
        rgb
    }

    fn psnr(a: &[u8], b: &[u8]) -> f64 {
        let mse = a.iter().zip(b).map(|(&x, &y)| (x as f64 - y as f64).powi(2)).sum::<f64>() / a.len() as f64;
        10.0 * (255.0f64.powi(2) / mse.max(1e-9)).log10()
    }

    #[test]
    fn frames_encode_and_decode_back_to_the_picture() {
        let (w, h) = (320, 240);
        let mut encoder = Vp8Encoder::new(Vp8Config::new(w as u32, h as u32)).unwrap();
        let mut decoder = Vp8Decoder::new().unwrap();
        let mut bytes = 0;
        for t in 0..25 {
            let rgb = scene(w, h, t);
            let frame =
                encoder.encode(&rgb, t as i64 * 3600, 3600, t == 10).unwrap().expect("a frame per image");
            assert_eq!(frame.keyframe, t == 0 || t == 10, "keyframes first and on request (frame {t})");
            bytes += frame.data.len();
            let picture = decoder.decode(&frame.data).unwrap().expect("a picture per frame");
            assert_eq!((picture.width, picture.height), (w, h));
            let mut want = vec![0u8; w * h * 3 / 2];
            rgb_to_i420(&rgb, w, h, &mut want);
            let quality = psnr(&picture.i420[..w * h], &want[..w * h]);
            assert!(quality > 30.0, "frame {t}: luma PSNR {quality:.1} dB");
        }
        // About 500 kbit/s at 25 frames/s once the rate control settles: well under JPEG's.
        let kbps = bytes as f64 * 8.0 / 1000.0;
        assert!(kbps < 2000.0, "{kbps:.0} kbit in one second");
        assert!(Vp8Encoder::new(Vp8Config::new(321, 240)).is_err(), "odd sides are refused");
        assert!(encoder.encode(&[0; 10], 0, 3600, false).is_err(), "a wrong-sized image is refused");
    }
}
