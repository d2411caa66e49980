//! The frame-id round trip: the time from sending frame `f` to receiving the first control
//! message that names `f` as displayed by the left eye (frames a client skipped measure
//! nothing). It covers the
//! network both ways, the client's decoding and display, and its reply.

use crate::protocol::LatencyStats;
use std::collections::VecDeque;
use std::time::Instant;

/// Frames remembered for matching acknowledgements (10 s at 25 Hz).
const SENT_HISTORY: usize = 256;
/// Round trips in the rolling window shown to the operator.
const WINDOW: usize = 100;

/// Mean, nearest-rank 95th percentile and maximum of `samples_ms`.
pub fn latency_stats(samples_ms: &[f64]) -> LatencyStats {
    if samples_ms.is_empty() {
        return LatencyStats::default();
    }
    let mut sorted = samples_ms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    let rank = ((0.95 * n as f64).ceil() as usize).clamp(1, n);
    LatencyStats {
        count: n,
        mean_ms: sorted.iter().sum::<f64>() / n as f64,
        p95_ms: sorted[rank - 1],
        max_ms: sorted[n - 1],
    }
}

/// Matches sent frames with their acknowledgements.
#[derive(Debug, Default)]
pub struct RoundTrips {
    sent: VecDeque<(u32, Instant)>,
    last_acknowledged: Option<u32>,
    window: VecDeque<f64>,
    episode: Vec<f64>,
}

impl RoundTrips {
    /// Frame `id` went out at `at`.
    pub fn sent(&mut self, id: u32, at: Instant) {
        if self.sent.len() == SENT_HISTORY {
            self.sent.pop_front();
        }
        self.sent.push_back((id, at));
    }

    /// A client reported frame `id` as displayed at `at`; returns the round trip in
    /// milliseconds the first time a frame is acknowledged (later reports of the same or an
    /// older frame measure nothing).
    pub fn displayed(&mut self, id: u32, at: Instant) -> Option<f64> {
        if self.last_acknowledged.is_some_and(|last| id <= last) {
            return None;
        }
        let sent_at = self.sent.iter().rev().find(|(i, _)| *i == id)?.1;
        self.last_acknowledged = Some(id);
        let ms = at.saturating_duration_since(sent_at).as_micros() as f64 / 1e3;
        if self.window.len() == WINDOW {
            self.window.pop_front();
        }
        self.window.push_back(ms);
        self.episode.push(ms);
        Some(ms)
    }

    /// Statistics of the last [`WINDOW`] round trips.
    pub fn window_stats(&self) -> LatencyStats {
        latency_stats(&self.window.iter().copied().collect::<Vec<f64>>())
    }

    /// Statistics since the last call (the episode's), and a fresh start for the next one.
    pub fn take_episode(&mut self) -> LatencyStats {
        let stats = latency_stats(&self.episode);
        self.episode.clear();
        stats
    }

    /// Forgets everything (a new connection).
    pub fn reset(&mut self) {
        *self = RoundTrips::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn statistics_by_hand() {
        let s = latency_stats(&(1..=20).map(f64::from).collect::<Vec<_>>());
        // Nearest rank: ceil(0.95 · 20) = 19th smallest.
        assert_eq!((s.count, s.mean_ms, s.p95_ms, s.max_ms), (20, 10.5, 19.0, 20.0));
        let s = latency_stats(&[4.0]);
        assert_eq!((s.mean_ms, s.p95_ms, s.max_ms), (4.0, 4.0, 4.0));
        assert_eq!(latency_stats(&[]).count, 0);
    }

    #[test]
    fn each_frame_is_measured_once_and_old_frames_not_at_all() {
        let t0 = Instant::now();
        let mut rt = RoundTrips::default();
        rt.sent(7, t0);
        rt.sent(8, t0 + Duration::from_millis(40));
        assert_eq!(rt.displayed(7, t0 + Duration::from_millis(12)), Some(12.0));
        assert_eq!(rt.displayed(7, t0 + Duration::from_millis(30)), None);
        assert_eq!(rt.displayed(99, t0 + Duration::from_millis(30)), None, "never sent");
        assert_eq!(rt.displayed(8, t0 + Duration::from_millis(48)), Some(8.0));
        assert_eq!(rt.window_stats().count, 2);
        assert_eq!(rt.take_episode().mean_ms, 10.0);
        assert_eq!(rt.take_episode().count, 0);
    }
}
