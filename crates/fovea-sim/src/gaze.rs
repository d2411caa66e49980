//! Synthetic, human-like gaze for scripted demonstrations (SPEC §3, the paper's §2.1: the eyes
//! go where useful information is expected next).
//!
//! The model, per control tick:
//! - **Fixation target**: the world point the current task stage concerns; the eyes switch to
//!   the *next* stage's target [`GazeConfig::lead_s`] before the hands get there.
//! - **Saccades**: a change of target is a fast minimum-jerk movement of
//!   [`GazeConfig::saccade_s`], not a jump or a drift.
//! - **Glances**: now and then (a Poisson process of rate [`GazeConfig::glance_rate_hz`]) the
//!   eyes visit another object for 0.2–0.4 s and come back.
//! - **Fixational jitter**: small Gaussian noise in degrees of visual angle on every sample.
//! - **Head**: the camera arm follows the fixation target with a first-order lag
//!   ([`GazeConfig::head_time_constant_s`]), slower than the eyes, and ignores glances.
//!
//! The gaze point is projected through the actual intrinsics and extrinsics of both stereo
//! cameras and stored as `left_eye` / `right_eye` in [−1, 1] (x right, y down).
//! Deterministic: the same seed and inputs give the same gaze.

use crate::camera::{pixel_to_normalized, project_to_pixel};
use crate::geometry::{self, Vec3};
use crate::{Camera, Env, SimError};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Parameters of the gaze model. Defaults follow the eye-movement literature for visually
/// guided manipulation (look-ahead fixations ~0.3–1 s ahead of the hand, saccades 30–80 ms,
/// fixational jitter ~0.1–0.5°).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GazeConfig {
    /// How long before a stage change the eyes move to the next stage's target, s. Default: 0.35.
    pub lead_s: f64,
    /// Duration of a saccade, s. Default: 0.05.
    pub saccade_s: f64,
    /// Targets closer than this are the same fixation (no saccade), m. Default: 0.01.
    pub same_target_m: f64,
    /// Mean rate of glances at other objects, 1/s. Default: 0.15.
    pub glance_rate_hz: f64,
    /// Shortest and longest glance, s. Default: 0.2..0.4.
    pub glance_duration_s: (f64, f64),
    /// Standard deviation of the fixational jitter, degrees of visual angle. Default: 0.3.
    pub jitter_deg: f64,
    /// Time constant of the head (camera arm) following the fixation target, s. Default: 0.5.
    pub head_time_constant_s: f64,
}

impl Default for GazeConfig {
    fn default() -> Self {
        GazeConfig {
            lead_s: 0.35,
            saccade_s: 0.05,
            same_target_m: 0.01,
            glance_rate_hz: 0.15,
            glance_duration_s: (0.2, 0.4),
            jitter_deg: 0.3,
            head_time_constant_s: 0.5,
        }
    }
}

/// One gaze sample.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GazeSample {
    /// The fixated world point (before jitter).
    pub point: Vec3,
    /// Where the head (camera arm) should look.
    pub head_target: Vec3,
    /// Left-eye gaze in the left stereo image, [−1, 1], x right, y down.
    pub left_eye: [f32; 2],
    /// Right-eye gaze in the right stereo image, same convention.
    pub right_eye: [f32; 2],
    /// A glance away from the task target is under way.
    pub glancing: bool,
}

#[derive(Clone, Copy, Debug)]
struct Saccade {
    from: Vec3,
    to: Vec3,
    start_s: f64,
}

/// The gaze model's state over one episode.
pub struct SyntheticGaze {
    config: GazeConfig,
    rng: ChaCha8Rng,
    saccade: Saccade,
    task_target: Vec3,
    glance_until_s: Option<f64>,
    head: Vec3,
}

impl SyntheticGaze {
    /// Starts with the eyes and the head on `initial`.
    pub fn new(seed: u64, config: GazeConfig, initial: Vec3) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(7);
        SyntheticGaze {
            config,
            rng,
            saccade: Saccade { from: initial, to: initial, start_s: f64::NEG_INFINITY },
            task_target: initial,
            glance_until_s: None,
            head: initial,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &GazeConfig {
        &self.config
    }

    fn eye_point(&self, now_s: f64) -> Vec3 {
        let s = &self.saccade;
        let t = if self.config.saccade_s > 0.0 { (now_s - s.start_s) / self.config.saccade_s } else { 1.0 };
        geometry::lerp3(s.from, s.to, geometry::min_jerk(t))
    }

    fn saccade_to(&mut self, to: Vec3, now_s: f64) {
        let from = self.eye_point(now_s);
        self.saccade = Saccade { from, to, start_s: now_s };
    }

    /// Advances the model to `now_s` (a step of `dt_s`): `target` is the task's current
    /// fixation target (already leading the hands), `elsewhere` the points a glance may visit.
    /// Returns the fixated point and the head target.
    pub fn advance(&mut self, now_s: f64, dt_s: f64, target: Vec3, elsewhere: &[Vec3]) -> (Vec3, Vec3, bool) {
        let moved = norm(geometry::sub(target, self.task_target)) > self.config.same_target_m;
        self.task_target = target;
        match self.glance_until_s {
            Some(until) if now_s >= until => {
                self.glance_until_s = None;
                self.saccade_to(target, now_s);
            }
            Some(_) => {}
            None => {
                let p_glance = 1.0 - (-self.config.glance_rate_hz * dt_s).exp();
                if !elsewhere.is_empty() && self.rng.gen_bool(p_glance.clamp(0.0, 1.0)) {
                    let k = self.rng.gen_range(0..elsewhere.len());
                    let (lo, hi) = self.config.glance_duration_s;
                    self.glance_until_s = Some(now_s + self.rng.gen_range(lo..hi.max(lo + 1e-9)));
                    self.saccade_to(elsewhere[k], now_s);
                } else if moved {
                    self.saccade_to(target, now_s);
                } else {
                    // Same fixation: follow the target as it moves (smooth pursuit).
                    self.saccade.to = target;
                }
            }
        }
        let alpha = 1.0 - (-dt_s / self.config.head_time_constant_s.max(1e-9)).exp();
        self.head = geometry::lerp3(self.head, self.task_target, alpha);
        (self.eye_point(now_s), self.head, self.glance_until_s.is_some())
    }

    /// Projects the fixated `point` into both stereo images of `env` at `size` (width,
    /// height), adding the fixational jitter (the same visual angle for both eyes).
    pub fn sample(
        &mut self,
        env: &Env,
        point: Vec3,
        head: Vec3,
        glancing: bool,
        size: (u32, u32),
    ) -> Result<GazeSample, SimError> {
        let (_, _, fovy_deg) = env.camera_pose(Camera::ZedLeft)?;
        let px_per_deg = size.1 as f64 / fovy_deg;
        let jitter = [
            gaussian(&mut self.rng) * self.config.jitter_deg * px_per_deg,
            gaussian(&mut self.rng) * self.config.jitter_deg * px_per_deg,
        ];
        let eye = |cam: Camera| -> Result<[f32; 2], SimError> {
            let (pos, mat, fovy) = env.camera_pose(cam)?;
            let px = project_to_pixel(pos, &mat, fovy, size, point)
                .unwrap_or([0.5 * size.0 as f64, 0.5 * size.1 as f64]);
            let n = pixel_to_normalized([px[0] + jitter[0], px[1] + jitter[1]], size);
            // An operator cannot look outside the display.
            Ok([n[0].clamp(-1.0, 1.0) as f32, n[1].clamp(-1.0, 1.0) as f32])
        };
        let left_eye = eye(Camera::ZedLeft)?;
        let right_eye = eye(Camera::ZedRight)?;
        Ok(GazeSample { point, head_target: head, left_eye, right_eye, glancing })
    }
}

fn norm(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// A standard normal draw (Box–Muller).
fn gaussian(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn saccades_are_fast_and_fixations_hold() {
        let config = GazeConfig { glance_rate_hz: 0.0, ..GazeConfig::default() };
        let mut g = SyntheticGaze::new(0, config, [0.0; 3]);
        let dt = 0.01;
        let (p, _, _) = g.advance(0.0, dt, [0.0; 3], &[]);
        assert_eq!(p, [0.0; 3]);
        // The target jumps 10 cm: halfway after half a saccade, there after a full one.
        g.advance(1.0, dt, [0.1, 0.0, 0.0], &[]);
        let (mid, _, _) = g.advance(1.025, dt, [0.1, 0.0, 0.0], &[]);
        assert!((mid[0] - 0.05).abs() < 1e-9, "{mid:?}");
        let (end, head, _) = g.advance(1.06, dt, [0.1, 0.0, 0.0], &[]);
        assert!((end[0] - 0.1).abs() < 1e-12);
        assert!(head[0] < 0.05, "the head lags the eyes: {head:?}");
    }

    #[test]
    fn glances_happen_at_about_the_configured_rate_and_return() {
        let config = GazeConfig { glance_rate_hz: 1.0, ..GazeConfig::default() };
        let mut g = SyntheticGaze::new(3, config, [0.0; 3]);
        let (mut glances, mut was, mut ticks_since_glance) = (0, false, 0);
        let dt = 0.04;
        for k in 0..2500 {
            let (p, _, glancing) = g.advance(k as f64 * dt, dt, [0.0; 3], &[[1.0, 0.0, 0.0]]);
            if glancing && !was {
                glances += 1;
            }
            ticks_since_glance = if glancing { 0 } else { ticks_since_glance + 1 };
            if glances > 0 && ticks_since_glance >= 3 {
                // Two ticks (80 ms) after a glance ends, the 50 ms saccade back is over.
                assert!(p[0].abs() < 1e-12, "tick {k}: still away at {p:?}");
            }
            if glancing && ticks_since_glance == 0 && was {
                assert!(p[0] > 0.0, "tick {k}: a glance that never left");
            }
            was = glancing;
        }
        // 100 s at 1/s, minus the time spent glancing (~0.3 s each): ~75 expected.
        assert!((50..=100).contains(&glances), "{glances} glances");
    }

    #[test]
    fn same_seed_same_gaze() {
        let run = |seed| {
            let mut g = SyntheticGaze::new(seed, GazeConfig::default(), [0.0; 3]);
            (0..300)
                .map(|k| {
                    g.advance(k as f64 * 0.04, 0.04, [0.0, 0.0, (k / 50) as f64 * 0.1], &[[1.0, 0.0, 0.0]]).0
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
    }
}
