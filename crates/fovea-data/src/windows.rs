//! Training samples (SPEC §5): episode-aware windows of observations and action chunks, and a
//! compact uint8 frame cache so that training never decodes PNG in its hot loop.
//!
//! A window is anchored at a frame `t` of an episode: observations at
//! `t − (H−1)·s, …, t − s, t` (history `H`, stride `s` frames) and actions at
//! `t + o, t + o + a, …, t + o + (C−1)·a` (chunk `C`, stride `a`, offset `o`, 0 in the
//! reference). Indices outside the episode are clamped
//! to its first or last frame and flagged in the padding masks, as LeRobot's
//! `delta_timestamps` do; at rollout start the history is likewise filled with copies of the
//! first observation.

use crate::features;
use crate::format::DatasetError;
use crate::reader::Dataset;
use fovea_sim::{Camera, Image};

/// How windows are cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WindowSpec {
    /// Observations per window (1 or 8 in the paper).
    pub history: usize,
    /// Frames between observations (3: 0.12 s at 25 fps, the policy's rate).
    pub history_stride: usize,
    /// Actions per chunk (16).
    pub chunk: usize,
    /// Frames between actions (3).
    pub action_stride: usize,
    /// Frames from the anchor to the first action (0, the reference's). At the policy rate
    /// the environment ramps each target over 3 ticks, so a chunk action reaches the joints
    /// `ticks − 1` frames after the recorded one did; an offset of 2 labels each chunk slot
    /// with the action recorded when the ramp ends.
    pub action_offset: usize,
}

impl WindowSpec {
    /// The paper's windows: `history` observations 3 frames apart, 16 actions 3 frames apart.
    pub fn paper(history: usize) -> Self {
        WindowSpec { history, history_stride: 3, chunk: 16, action_stride: 3, action_offset: 0 }
    }
}

/// Frame indices (within one episode) of a window, with padding masks.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Window {
    /// Observation frames, oldest first.
    pub observations: Vec<usize>,
    /// True where an observation index fell before the episode start (clamped to frame 0).
    pub observation_pad: Vec<bool>,
    /// Action frames, in order.
    pub actions: Vec<usize>,
    /// True where an action index fell past the episode end (clamped to the last frame).
    pub action_pad: Vec<bool>,
}

/// The window anchored at frame `anchor` of an episode of `len` frames.
pub fn window(spec: &WindowSpec, len: usize, anchor: usize) -> Window {
    assert!(anchor < len, "anchor {anchor} outside an episode of {len} frames");
    let mut w = Window { observations: vec![], observation_pad: vec![], actions: vec![], action_pad: vec![] };
    for k in (0..spec.history).rev() {
        let back = k * spec.history_stride;
        w.observations.push(anchor.saturating_sub(back));
        w.observation_pad.push(back > anchor);
    }
    for k in 0..spec.chunk {
        let i = anchor + spec.action_offset + k * spec.action_stride;
        w.actions.push(i.min(len - 1));
        w.action_pad.push(i >= len);
    }
    w
}

/// Bilinear resize of an RGB image (pixel centres aligned, as `align_corners=False`).
pub fn resize_bilinear(img: &Image, width: u32, height: u32) -> Image {
    if (img.width, img.height) == (width, height) {
        return img.clone();
    }
    let mut out = Image::black(width, height);
    let sx = img.width as f32 / width as f32;
    let sy = img.height as f32 / height as f32;
    for y in 0..height {
        let fy = ((y as f32 + 0.5) * sy - 0.5).clamp(0.0, (img.height - 1) as f32);
        let (y0, ty) = (fy.floor() as u32, fy - fy.floor());
        let y1 = (y0 + 1).min(img.height - 1);
        for x in 0..width {
            let fx = ((x as f32 + 0.5) * sx - 0.5).clamp(0.0, (img.width - 1) as f32);
            let (x0, tx) = (fx.floor() as u32, fx - fx.floor());
            let x1 = (x0 + 1).min(img.width - 1);
            let (a, b, c, d) = (img.pixel(x0, y0), img.pixel(x1, y0), img.pixel(x0, y1), img.pixel(x1, y1));
            let i = ((y * width + x) * 3) as usize;
            for ch in 0..3 {
                let top = a[ch] as f32 * (1.0 - tx) + b[ch] as f32 * tx;
                let bottom = c[ch] as f32 * (1.0 - tx) + d[ch] as f32 * tx;
                out.rgb[i + ch] = (top * (1.0 - ty) + bottom * ty).round() as u8;
            }
        }
    }
    out
}

/// Every frame of a dataset, decoded once: one camera's images as uint8 at the training
/// resolution, and the vectors training needs, contiguous in memory.
#[derive(Clone, Debug)]
pub struct FrameCache {
    /// The camera cached.
    pub camera: Camera,
    /// Image width and height, pixels.
    pub image_size: (u32, u32),
    /// `(N, H, W, 3)` uint8.
    pub images: Vec<u8>,
    /// `(N, 21)` joint states.
    pub states: Vec<f32>,
    /// `(N, 21)` actions.
    pub actions: Vec<f32>,
    /// `(N, 2)` left-eye gaze, [−1, 1]; `None` where the dataset records none (no
    /// `observation.left_eye` feature): nothing stands in for it.
    pub gaze: Option<Vec<f32>>,
    /// Length of the task's `observation.environment_state`.
    pub env_state_dim: usize,
    /// `(N, E)` environment states (object poses).
    pub env_states: Vec<f32>,
    /// First frame and length of each episode, in cache order.
    pub episodes: Vec<(usize, usize)>,
}

impl FrameCache {
    /// Decodes `camera` of every episode of `dataset`, resized to `image_size` if needed.
    pub fn build(dataset: &Dataset, camera: Camera, image_size: (u32, u32)) -> Result<Self, DatasetError> {
        if !dataset.spec().cameras.contains(&camera) {
            return Err(DatasetError::BadFrame(format!("the dataset stores no {camera} images")));
        }
        let total = dataset.total_frames() as usize;
        let env_state_dim = dataset.env_state_names().len();
        let (w, h) = image_size;
        let mut c = FrameCache {
            camera,
            image_size,
            images: Vec::with_capacity(total * (w * h * 3) as usize),
            states: Vec::with_capacity(total * 21),
            actions: Vec::with_capacity(total * 21),
            gaze: dataset.has_feature(features::LEFT_EYE).then(|| Vec::with_capacity(total * 2)),
            env_state_dim,
            env_states: Vec::with_capacity(total * env_state_dim),
            episodes: Vec::with_capacity(dataset.episodes.len()),
        };
        // State and action must be in every frame; gaze and the environment state in every
        // frame of a dataset that has them as features.
        dataset.for_each_episode(|episode, frames| {
            c.episodes.push((c.states.len() / 21, frames.len()));
            for (i, f) in frames.iter().enumerate() {
                c.images.extend_from_slice(&resize_bilinear(&f.images[&camera], w, h).rgb);
                let get = |k: &str, n: usize| match f.vectors.get(k) {
                    Some(v) if v.len() == n => Ok(v.clone()),
                    found => Err(DatasetError::BadFrame(format!(
                        "{}: episode {} frame {i}: {k} {}, where the dataset's features say {n} values: validate it (fovea dataset validate)",
                        dataset.root.display(),
                        episode.episode_index,
                        found.map_or("is missing".to_string(), |v| format!("has {} values", v.len()))
                    ))),
                };
                c.states.extend(get(features::STATE, 21)?);
                c.actions.extend(get(features::ACTION, 21)?);
                if let Some(gaze) = &mut c.gaze {
                    gaze.extend(get(features::LEFT_EYE, 2)?);
                }
                if env_state_dim > 0 {
                    c.env_states.extend(get(features::ENVIRONMENT_STATE, env_state_dim)?);
                }
            }
            Ok(())
        })?;
        Ok(c)
    }

    /// Frames cached.
    pub fn len(&self) -> usize {
        self.states.len() / 21
    }

    /// True when no frame is cached.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every (episode, anchor) pair: each frame anchors one window.
    pub fn anchors(&self) -> Vec<(usize, usize)> {
        self.episodes.iter().enumerate().flat_map(|(e, &(_, len))| (0..len).map(move |t| (e, t))).collect()
    }

    /// The (episode, anchor) pairs of the cache episodes `episodes` only.
    pub fn anchors_of(&self, episodes: &[usize]) -> Vec<(usize, usize)> {
        self.anchors().into_iter().filter(|(e, _)| episodes.contains(e)).collect()
    }

    /// The image of global frame `i`, `(H, W, 3)` bytes.
    pub fn image(&self, i: usize) -> &[u8] {
        let n = (self.image_size.0 * self.image_size.1 * 3) as usize;
        &self.images[i * n..(i + 1) * n]
    }

    /// The window at `anchor` of cache episode `episode`, with global frame indices.
    pub fn window(&self, spec: &WindowSpec, episode: usize, anchor: usize) -> Window {
        let (start, len) = self.episodes[episode];
        let mut w = window(spec, len, anchor);
        w.observations.iter_mut().chain(w.actions.iter_mut()).for_each(|i| *i += start);
        w
    }
}

/// Where frame caches are kept: `$FOVEA_CACHE/frames`, else `$XDG_CACHE_HOME/fovea/frames`,
/// else `~/.cache/fovea/frames` (the set-up's cache folder).
pub fn default_cache_dir() -> std::path::PathBuf {
    let base = std::env::var_os("FOVEA_CACHE").map(std::path::PathBuf::from).unwrap_or_else(|| {
        std::env::var_os("XDG_CACHE_HOME")
            .map(std::path::PathBuf::from)
            .or_else(|| std::env::var_os("HOME").map(|h| std::path::PathBuf::from(h).join(".cache")))
            .unwrap_or_else(std::env::temp_dir)
            .join("fovea")
    });
    base.join("frames")
}

/// First line of a cache file; the version changes whenever the layout does.
const CACHE_MAGIC: &[u8] = b"FOVEA-FRAME-CACHE 3\n";

/// FNV-1a, 64 bit: a stable fingerprint (std's hasher is not stable across releases).
fn fnv1a(bytes: &[u8], mut h: u64) -> u64 {
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x100000001b3);
    }
    h
}

impl FrameCache {
    /// The cache file name for `camera` at `image_size` of `dataset`: it changes whenever the
    /// dataset's info or stats do (appending, re-collecting).
    pub fn cache_key(dataset: &Dataset, camera: Camera, image_size: (u32, u32)) -> String {
        let mut h = 0xcbf29ce484222325;
        for f in ["meta/info.json", "meta/stats.json"] {
            h = fnv1a(&std::fs::read(dataset.root.join(f)).unwrap_or_default(), h);
        }
        h = fnv1a(format!("{camera}:{}x{}", image_size.0, image_size.1).as_bytes(), h);
        format!("{h:016x}.fvcache")
    }

    /// Loads the cache of `dataset` from `cache_dir` if a current one is there, else builds it
    /// and saves it (atomically) for the next run. Returns the cache and whether it was loaded.
    pub fn load_or_build(
        dataset: &Dataset,
        camera: Camera,
        image_size: (u32, u32),
        cache_dir: &std::path::Path,
    ) -> Result<(Self, bool), DatasetError> {
        let path = cache_dir.join(Self::cache_key(dataset, camera, image_size));
        if let Ok(bytes) = std::fs::read(&path) {
            if let Some(c) = Self::decode(&bytes, camera) {
                return Ok((c, true));
            }
        }
        let c = Self::build(dataset, camera, image_size)?;
        // Saving is an optimisation for the next run: a full disk or a read-only cache folder
        // must not fail this one.
        if let Err(e) = fovea_sim::image::write_atomic(&path, &c.encode()) {
            tracing::warn!("could not save the frame cache to {}: {e}", path.display());
        }
        Ok((c, false))
    }

    fn encode(&self) -> Vec<u8> {
        let header = format!(
            "{} {} {} {} {} {}\n",
            self.image_size.0,
            self.image_size.1,
            self.len(),
            self.env_state_dim,
            self.gaze.is_some() as u8,
            self.episodes.iter().map(|(s, l)| format!("{s}:{l}")).collect::<Vec<_>>().join(",")
        );
        let mut out = Vec::with_capacity(
            CACHE_MAGIC.len()
                + header.len()
                + self.images.len()
                + 4 * (42 + 2 * self.gaze.is_some() as usize + self.env_state_dim) * self.len(),
        );
        out.extend_from_slice(CACHE_MAGIC);
        out.extend_from_slice(header.as_bytes());
        out.extend_from_slice(&self.images);
        for v in [&self.states, &self.actions].into_iter().chain(&self.gaze).chain([&self.env_states]) {
            v.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
        }
        out
    }

    /// Parses a cache file; `None` if it is damaged or of another layout (then it is rebuilt).
    fn decode(bytes: &[u8], camera: Camera) -> Option<Self> {
        let rest = bytes.strip_prefix(CACHE_MAGIC)?;
        let nl = rest.iter().position(|b| *b == b'\n')?;
        let header = std::str::from_utf8(&rest[..nl]).ok()?;
        let mut parts = header.split(' ');
        let w: u32 = parts.next()?.parse().ok()?;
        let h: u32 = parts.next()?.parse().ok()?;
        let n: usize = parts.next()?.parse().ok()?;
        let e: usize = parts.next()?.parse().ok()?;
        let has_gaze = match parts.next()? {
            "0" => false,
            "1" => true,
            _ => return None,
        };
        let g = if has_gaze { 2 } else { 0 };
        let episodes: Vec<(usize, usize)> = parts
            .next()?
            .split(',')
            .filter(|s| !s.is_empty())
            .map(|e| e.split_once(':').and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?))))
            .collect::<Option<_>>()?;
        let body = &rest[nl + 1..];
        let img_len = n * (w * h * 3) as usize;
        let floats = |from: usize, count: usize| -> Option<Vec<f32>> {
            let b = body.get(from..from + 4 * count)?;
            Some(b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
        };
        if body.len() != img_len + 4 * (42 + g + e) * n {
            return None;
        }
        Some(FrameCache {
            camera,
            image_size: (w, h),
            images: body[..img_len].to_vec(),
            states: floats(img_len, 21 * n)?,
            actions: floats(img_len + 4 * 21 * n, 21 * n)?,
            gaze: if has_gaze { Some(floats(img_len + 8 * 21 * n, 2 * n)?) } else { None },
            env_state_dim: e,
            env_states: floats(img_len + 4 * (42 + g) * n, e * n)?,
            episodes,
        })
    }
}

/// A batch of training windows, in flat row-major buffers (shape letters: `B` batch, `T`
/// history, `C` chunk, `U` distinct frames, `H`/`W` image). Each distinct frame is stored once:
/// windows of one episode a stride apart share all but one observation, and the policy
/// encodes each stored frame once (`frame_index` maps window slots to frames).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// Windows in the batch.
    pub size: usize,
    /// Distinct frames stored in `images`.
    pub frames: usize,
    /// `(U, H, W, 3)` uint8 images, in order of first use.
    pub images: Vec<u8>,
    /// `(B, T)` index into `images` of each window slot's observation.
    pub frame_index: Vec<i64>,
    /// `(B, T, 21)` joint states.
    pub states: Vec<f32>,
    /// `(B, T, 2)` left-eye gaze; empty where the cache has none.
    pub gaze: Vec<f32>,
    /// `(B, T, E)` environment states.
    pub env_states: Vec<f32>,
    /// `(B, T)` true where the observation is padding.
    pub observation_pad: Vec<bool>,
    /// `(B, C, 21)` actions.
    pub actions: Vec<f32>,
    /// `(B, C)` true where the action is padding.
    pub action_pad: Vec<bool>,
}

impl FrameCache {
    /// Fills `out` with the windows anchored at `picks` (cache episode, anchor frame), reusing
    /// its buffers: no allocation once they have grown to size.
    pub fn fill_batch(&self, spec: &WindowSpec, picks: &[(usize, usize)], out: &mut Batch) {
        let img_len = (self.image_size.0 * self.image_size.1 * 3) as usize;
        let (b, t, c) = (picks.len(), spec.history, spec.chunk);
        out.size = b;
        out.frames = 0;
        out.images.clear();
        out.frame_index.resize(b * t, 0);
        out.states.resize(b * t * 21, 0.0);
        out.gaze.resize(if self.gaze.is_some() { b * t * 2 } else { 0 }, 0.0);
        let e = self.env_state_dim;
        out.env_states.resize(b * t * e, 0.0);
        out.observation_pad.resize(b * t, false);
        out.actions.resize(b * c * 21, 0.0);
        out.action_pad.resize(b * c, false);
        // Global frame → its row in `images`.
        let mut stored: std::collections::HashMap<usize, i64> = std::collections::HashMap::new();
        for (k, &(episode, anchor)) in picks.iter().enumerate() {
            let w = self.window(spec, episode, anchor);
            for (j, (&i, &pad)) in w.observations.iter().zip(&w.observation_pad).enumerate() {
                let slot = k * t + j;
                out.frame_index[slot] = *stored.entry(i).or_insert_with(|| {
                    out.images.extend_from_slice(self.image(i));
                    out.frames += 1;
                    out.frames as i64 - 1
                });
                out.states[slot * 21..(slot + 1) * 21].copy_from_slice(&self.states[i * 21..(i + 1) * 21]);
                if let Some(gaze) = &self.gaze {
                    out.gaze[slot * 2..(slot + 1) * 2].copy_from_slice(&gaze[i * 2..(i + 1) * 2]);
                }
                out.env_states[slot * e..(slot + 1) * e]
                    .copy_from_slice(&self.env_states[i * e..(i + 1) * e]);
                out.observation_pad[slot] = pad;
            }
            for (j, (&i, &pad)) in w.actions.iter().zip(&w.action_pad).enumerate() {
                let slot = k * c + j;
                out.actions[slot * 21..(slot + 1) * 21].copy_from_slice(&self.actions[i * 21..(i + 1) * 21]);
                out.action_pad[slot] = pad;
            }
        }
        debug_assert_eq!(out.images.len(), out.frames * img_len);
    }

    /// The anchors of a strip of `length` windows of `episode`, `stride` frames apart, that
    /// starts at `anchor` (moved back so that the strip fits the episode; clamped to its last
    /// frame when the episode is shorter than the strip).
    pub fn strip(&self, episode: usize, anchor: usize, length: usize, stride: usize) -> Vec<(usize, usize)> {
        let len = self.episodes[episode].1;
        let span = length.saturating_sub(1) * stride;
        let start = anchor.min(len.saturating_sub(1 + span));
        (0..length).map(|j| (episode, (start + j * stride).min(len - 1))).collect()
    }
}

/// Splits `episodes` cache episodes into (training, validation): the last
/// `round(fraction · episodes)` are held out, at least one when `fraction > 0` and at least one
/// stays for training.
pub fn split_episodes(episodes: usize, fraction: f64) -> (Vec<usize>, Vec<usize>) {
    let mut held = (fraction.clamp(0.0, 1.0) * episodes as f64).round() as usize;
    if fraction > 0.0 {
        held = held.max(1);
    }
    let held = held.min(episodes.saturating_sub(1));
    ((0..episodes - held).collect(), (episodes - held..episodes).collect())
}

/// Shuffled passes over every anchor of a cache, deterministic for a seed.
pub struct Sampler {
    anchors: Vec<(usize, usize)>,
    position: usize,
    rng: rand_chacha::ChaCha8Rng,
}

impl Sampler {
    /// A sampler over `cache`'s anchors.
    pub fn new(cache: &FrameCache, seed: u64) -> Self {
        Self::over(cache, &(0..cache.episodes.len()).collect::<Vec<_>>(), seed)
    }

    /// A sampler over the anchors of the cache episodes `episodes` only.
    pub fn over(cache: &FrameCache, episodes: &[usize], seed: u64) -> Self {
        use rand::SeedableRng;
        Sampler {
            anchors: cache.anchors_of(episodes),
            position: usize::MAX,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed),
        }
    }

    /// The next `batch` anchors (a new shuffled pass starts when one runs out).
    pub fn next_batch(&mut self, batch: usize) -> Vec<(usize, usize)> {
        use rand::seq::SliceRandom;
        let mut out = Vec::with_capacity(batch);
        while out.len() < batch && !self.anchors.is_empty() {
            if self.position >= self.anchors.len() {
                self.anchors.shuffle(&mut self.rng);
                self.position = 0;
            }
            out.push(self.anchors[self.position]);
            self.position += 1;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn windows_by_hand() {
        let spec = WindowSpec { history: 3, history_stride: 3, chunk: 4, action_stride: 3, action_offset: 0 };
        // Episode of 10 frames, anchored at 4: observations 4-6 < 0 → 0 (pad), 1, 4;
        // actions 4, 7, 10 → 9 (pad), 13 → 9 (pad).
        let w = window(&spec, 10, 4);
        assert_eq!(w.observations, vec![0, 1, 4]);
        assert_eq!(w.observation_pad, vec![true, false, false]);
        assert_eq!(w.actions, vec![4, 7, 9, 9]);
        assert_eq!(w.action_pad, vec![false, false, true, true]);
        // Offset 2: actions 6, 9, 12 → 9 (pad), 15 → 9 (pad).
        let w = window(&WindowSpec { action_offset: 2, ..spec }, 10, 4);
        assert_eq!(w.observations, vec![0, 1, 4]);
        assert_eq!(w.actions, vec![6, 9, 9, 9]);
        assert_eq!(w.action_pad, vec![false, false, true, true]);
        let first = window(&WindowSpec::paper(8), 185, 0);
        assert_eq!(first.observations, vec![0; 8]);
        assert_eq!(first.observation_pad, [vec![true; 7], vec![false]].concat());
        assert_eq!(first.actions, (0..16).map(|k| 3 * k).collect::<Vec<_>>());
    }

    #[test]
    fn validation_split_by_hand() {
        assert_eq!(split_episodes(10, 0.1), ((0..9).collect(), vec![9]));
        assert_eq!(split_episodes(100, 0.1).1, (90..100).collect::<Vec<_>>());
        assert_eq!(split_episodes(5, 0.01).1, vec![4], "at least one held out");
        assert_eq!(split_episodes(1, 0.5), (vec![0], vec![]), "at least one kept");
        assert_eq!(split_episodes(4, 0.0), ((0..4).collect(), vec![]));
    }

    #[test]
    fn bilinear_resize_by_hand() {
        // 2x1 black/white → 4x1: pixel centres at 0.25 and 0.75 of a source pixel.
        let img = Image { width: 2, height: 1, rgb: vec![0, 0, 0, 200, 200, 200] };
        let r = resize_bilinear(&img, 4, 1);
        let xs: Vec<u8> = (0..4).map(|x| r.pixel(x, 0)[0]).collect();
        assert_eq!(xs, vec![0, 50, 150, 200]);
        // Halving a 2x2 block averages it.
        let img =
            Image { width: 2, height: 2, rgb: vec![0, 0, 0, 100, 100, 100, 100, 100, 100, 200, 200, 200] };
        assert_eq!(resize_bilinear(&img, 1, 1).pixel(0, 0), [100, 100, 100]);
    }
}
