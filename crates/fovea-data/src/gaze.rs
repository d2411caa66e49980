//! Gaze synchronisation (SPEC §3): gaze samples tagged with frame ids → one gaze point per
//! recorded frame.
//!
//! Rules: a sample belongs to the frame whose id it carries, and a later sample for the same
//! id replaces an earlier one (the newest estimate of where the operator looked at that
//! frame); frames without a sample are interpolated linearly between the nearest labelled
//! frames before and after; frames before the first or after the last labelled frame hold the
//! nearest labelled value. Samples for ids that were not recorded are ignored.
//!
//! Gaze points are in whatever unit the caller uses (pixels, or the datasets' normalised
//! [-1, 1] with x right and y down); interpolation is linear in that unit, over frame order.

use std::collections::HashMap;

/// One gaze sample: where the eye looked while frame `frame_id` was displayed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GazeSample {
    /// Id of the frame the sample refers to (e.g. the simulation step index).
    pub frame_id: u64,
    /// The gaze point, (x, y).
    pub point: [f32; 2],
}

/// Why gaze could not be synchronised.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum GazeError {
    /// No sample refers to any recorded frame.
    #[error("none of the {samples} gaze samples refers to one of the {frames} recorded frames (ids {first}..={last}): was the gaze stream connected?")]
    NoSamples {
        /// Samples received.
        samples: usize,
        /// Frames recorded.
        frames: usize,
        /// First recorded frame id.
        first: u64,
        /// Last recorded frame id.
        last: u64,
    },
    /// The same frame id appears twice among the recorded frames.
    #[error("frame id {0} is recorded twice: frame ids must be unique")]
    DuplicateFrame(u64),
}

/// One gaze point per frame of `frame_ids` (in that order), from `samples` (in arrival order).
pub fn synchronize(samples: &[GazeSample], frame_ids: &[u64]) -> Result<Vec<[f32; 2]>, GazeError> {
    let mut position = HashMap::with_capacity(frame_ids.len());
    for (i, id) in frame_ids.iter().enumerate() {
        if position.insert(*id, i).is_some() {
            return Err(GazeError::DuplicateFrame(*id));
        }
    }
    let mut labelled: Vec<Option<[f32; 2]>> = vec![None; frame_ids.len()];
    for s in samples {
        if let Some(&i) = position.get(&s.frame_id) {
            labelled[i] = Some(s.point); // a later sample replaces an earlier one
        }
    }
    let anchors: Vec<usize> = (0..labelled.len()).filter(|&i| labelled[i].is_some()).collect();
    let (Some(&first), Some(&last)) = (anchors.first(), anchors.last()) else {
        return Err(GazeError::NoSamples {
            samples: samples.len(),
            frames: frame_ids.len(),
            first: frame_ids.first().copied().unwrap_or(0),
            last: frame_ids.last().copied().unwrap_or(0),
        });
    };
    let value = |i: usize| labelled[i].unwrap_or_default();
    let mut out = Vec::with_capacity(frame_ids.len());
    for i in 0..frame_ids.len() {
        let point = if i <= first {
            value(first)
        } else if i >= last {
            value(last)
        } else {
            // The labelled frames just before and after i.
            let k = anchors.partition_point(|&a| a <= i);
            let (a, b) = (anchors[k - 1], anchors[k]);
            lerp(value(a), value(b), (i - a) as f32 / (b - a) as f32)
        };
        out.push(point);
    }
    Ok(out)
}

/// `a + t (b − a)`, per coordinate.
pub fn lerp(a: [f32; 2], b: [f32; 2], t: f32) -> [f32; 2] {
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(frame_id: u64, x: f32, y: f32) -> GazeSample {
        GazeSample { frame_id, point: [x, y] }
    }

    #[test]
    fn interpolates_between_labelled_frames_and_holds_the_ends() {
        // Frames 10..=16; samples at 11 and 15.
        let frames: Vec<u64> = (10..=16).collect();
        let got = synchronize(&[s(11, 0.0, 1.0), s(15, 0.4, -1.0)], &frames).unwrap();
        let want = [[0.0, 1.0], [0.0, 1.0], [0.1, 0.5], [0.2, 0.0], [0.3, -0.5], [0.4, -1.0], [0.4, -1.0]];
        for (g, w) in got.iter().zip(want) {
            assert!((g[0] - w[0]).abs() < 1e-6 && (g[1] - w[1]).abs() < 1e-6, "{got:?}");
        }
    }

    #[test]
    fn a_later_sample_for_the_same_frame_wins() {
        let got = synchronize(&[s(2, 0.9, 0.9), s(1, 0.0, 0.0), s(2, 0.5, 0.5)], &[1, 2, 3]).unwrap();
        assert_eq!(got, vec![[0.0, 0.0], [0.5, 0.5], [0.5, 0.5]]);
    }

    #[test]
    fn samples_for_unrecorded_frames_are_ignored() {
        let got = synchronize(&[s(99, 1.0, 1.0), s(5, -0.5, 0.25)], &[4, 5, 6]).unwrap();
        assert_eq!(got, vec![[-0.5, 0.25]; 3]);
    }

    #[test]
    fn no_usable_sample_is_an_error_that_says_so() {
        let err = synchronize(&[s(99, 1.0, 1.0)], &[4, 5, 6]).unwrap_err();
        assert_eq!(err, GazeError::NoSamples { samples: 1, frames: 3, first: 4, last: 6 });
        assert!(err.to_string().contains("was the gaze stream connected?"));
        assert_eq!(synchronize(&[s(4, 0.0, 0.0)], &[4, 4]).unwrap_err(), GazeError::DuplicateFrame(4));
    }

    #[test]
    fn uneven_gaps_interpolate_over_frame_order() {
        // Frame ids need not be contiguous: interpolation follows the recorded order.
        let got = synchronize(&[s(0, 0.0, 0.0), s(30, 1.0, 0.0)], &[0, 10, 20, 30]).unwrap();
        assert!((got[1][0] - 1.0 / 3.0).abs() < 1e-6 && (got[2][0] - 2.0 / 3.0).abs() < 1e-6);
    }
}
