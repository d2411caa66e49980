//! Does a sample's output depend on the batch it is computed in? Measured stage by stage of
//! inference ([`Policy::encode_frames`], [`Policy::act_from_encoding`]): each sample computed on
//! its own against the same sample as one row of a larger batch. What a rollout's
//! reproducibility rests on (fovea-eval's `Batching`, docs/eval.md § Reproducibility).

use crate::model::{FrameEncoding, Policy};
use tch::{Device, Kind, Tensor};

/// The largest difference one stage showed between a sample alone and the same sample in a
/// batch of `batch` samples.
#[derive(Clone, Debug, PartialEq)]
pub struct StageDeviation {
    /// The stage (`heatmap logits`, `gaze`, `crops`, `image features`, `actions`).
    pub stage: &'static str,
    /// Samples in the larger batch: frames for the image branch's stages, observation
    /// histories for `actions`.
    pub batch: i64,
    /// max |batched − alone| over every value of every sample.
    pub max_abs: f64,
    /// Values that differ at all (bitwise), of `values`.
    pub differing: i64,
    /// Values compared.
    pub values: i64,
}

impl StageDeviation {
    /// Whether every value is bit for bit the same.
    pub fn is_exact(&self) -> bool {
        self.differing == 0
    }
}

fn deviation(stage: &'static str, batch: i64, batched: &Tensor, alone: &Tensor) -> StageDeviation {
    let (a, b) = (
        batched.to_device(Device::Cpu).to_kind(Kind::Float),
        alone.to_device(Device::Cpu).to_kind(Kind::Float),
    );
    let diff = (&a - &b).abs();
    StageDeviation {
        stage,
        batch,
        max_abs: diff.max().double_value(&[]),
        differing: a.ne_tensor(&b).sum(Kind::Int64).int64_value(&[]),
        values: a.numel() as i64,
    }
}

/// For each batch size of `batches`, the deviation of every inference stage between the
/// first `batch` samples computed together and each computed alone (batch 1).
///
/// `frames`: (N, H, W, 3) u8 at the policy's image size, N ≥ T·max(batches) for image
/// variants (window b holds frames b·T .. b·T + T); `states`: (N', T, S) raw, N' ≥ max(batches);
/// `noise`: (N', K, A). The policy must not be a `state+Nobs` variant.
pub fn batch_deviations(
    policy: &Policy,
    frames: &Tensor,
    states: &Tensor,
    noise: &Tensor,
    batches: &[i64],
) -> Vec<StageDeviation> {
    let t = policy.config.variant.history as i64;
    let mut out = vec![];
    for &b in batches {
        let frames_b = frames.narrow(0, 0, b * t);
        let together = policy.encode_frames(&frames_b);
        let alone = encode_alone(policy, &frames_b, b * t);
        out.extend(image_stages(b * t, &together, &alone));
        // The network after the image branch, on identical inputs (the frames encoded alone).
        let actions_together = policy
            .act_from_encoding(Some(&alone), &states.narrow(0, 0, b), None, &noise.narrow(0, 0, b))
            .actions;
        out.push(deviation("actions", b, &actions_together, &act_alone(policy, &alone, states, noise, b)));
    }
    out
}

/// The deviation of every stage between each sample computed alone with `threads.0` and with
/// `threads.1` torch threads (restores the thread count it found). Same inputs as
/// [`batch_deviations`]; `samples` windows.
pub fn thread_deviations(
    policy: &Policy,
    frames: &Tensor,
    states: &Tensor,
    noise: &Tensor,
    samples: i64,
    threads: (i32, i32),
) -> Vec<StageDeviation> {
    let t = policy.config.variant.history as i64;
    let before = tch::get_num_threads();
    let run = |n: i32| {
        tch::set_num_threads(n);
        let enc = encode_alone(policy, frames, samples * t);
        let actions = act_alone(policy, &enc, states, noise, samples);
        (enc, actions)
    };
    let (a, actions_a) = run(threads.0);
    let (b, actions_b) = run(threads.1);
    tch::set_num_threads(before);
    let mut out = image_stages(samples * t, &a, &b);
    out.push(deviation("actions", samples, &actions_a, &actions_b));
    out
}

/// The first `n` frames of `frames`, each encoded in a call of its own, as one encoding.
fn encode_alone(policy: &Policy, frames: &Tensor, n: i64) -> FrameEncoding {
    let rows: Vec<FrameEncoding> = (0..n).map(|i| policy.encode_frames(&frames.narrow(0, i, 1))).collect();
    FrameEncoding::cat(&rows.iter().collect::<Vec<_>>())
}

/// The actions of the first `samples` histories of `enc` (T rows each), each predicted in a
/// call of its own: (samples, K, A).
fn act_alone(policy: &Policy, enc: &FrameEncoding, states: &Tensor, noise: &Tensor, samples: i64) -> Tensor {
    let t = policy.config.variant.history as i64;
    let actions: Vec<Tensor> = (0..samples)
        .map(|i| {
            let rows = enc.select(&Tensor::arange_start(i * t, (i + 1) * t, (Kind::Int64, Device::Cpu)));
            policy
                .act_from_encoding(Some(&rows), &states.narrow(0, i, 1), None, &noise.narrow(0, i, 1))
                .actions
        })
        .collect();
    Tensor::cat(&actions, 0)
}

/// The deviations of the image branch's stages between two encodings of the same `frames`
/// frames (the gaze stages where the variant has them).
fn image_stages(frames: i64, a: &FrameEncoding, b: &FrameEncoding) -> Vec<StageDeviation> {
    let pairs = [
        ("heatmap logits", a.heatmap.as_ref(), b.heatmap.as_ref()),
        ("gaze", a.gaze.as_ref(), b.gaze.as_ref()),
        ("crops", a.crops.as_ref(), b.crops.as_ref()),
        ("image features", Some(&a.features), Some(&b.features)),
    ];
    pairs.into_iter().filter_map(|(name, x, y)| Some(deviation(name, frames, x?, y?))).collect()
}

/// Inputs for the measurements: `windows` observation histories of pseudo-random frames (the
/// kernels a shape gets do not depend on the pixels) and states inside the policy's range, and
/// standard normal noise, all from torch's generator seeded with `seed`.
///
/// Returns (frames (windows·T, H, W, 3) u8, states (windows, T, S), noise (windows, K, A)).
pub fn probe_inputs(policy: &Policy, windows: i64, seed: i64) -> (Tensor, Tensor, Tensor) {
    let c = &policy.config;
    let t = c.variant.history as i64;
    let (h, w) = c.image_size;
    tch::manual_seed(seed);
    let opts = (Kind::Float, Device::Cpu);
    let frames = Tensor::randint(256, [windows * t, h, w, 3], (Kind::Uint8, Device::Cpu));
    let stats = policy.norm_stats();
    let lo = Tensor::from_slice(&stats.state_min);
    let hi = Tensor::from_slice(&stats.state_max);
    let states = Tensor::rand([windows, t, c.state_dim], opts) * (&hi - &lo) + &lo;
    let noise = Tensor::randn([windows, c.chunk, c.action_dim], opts);
    (frames, states, noise)
}

/// `fovea policy invariance`'s measurement as a Markdown table under a heading line: each
/// stage of `policy` alone against `batches` (sizes ≥ 1) and alone at the two thread counts,
/// on probe inputs of `seed`.
pub fn invariance_table(policy: &Policy, batches: &[i64], threads: (i32, i32), seed: i64) -> String {
    let windows = batches.iter().copied().max().unwrap_or(1).max(2);
    let (frames, states, noise) = probe_inputs(policy, windows, seed);
    let row = |what: String, d: &StageDeviation| {
        format!("| {what} | {} | {:.3e} | {} of {} |", d.stage, d.max_abs, d.differing, d.values)
    };
    let mut lines = vec![
        format!(
            "{} ({} preset), torch threads {}; probe seed {seed}",
            policy.config.variant,
            policy.config.preset,
            tch::get_num_threads()
        ),
        "| compared | stage | max abs difference | values differing |".to_string(),
        "|---|---|---|---|".to_string(),
    ];
    for d in batch_deviations(policy, &frames, &states, &noise, batches) {
        let unit = if d.stage == "actions" { "histories" } else { "frames" };
        lines.push(row(format!("alone vs {} {unit} together", d.batch), &d));
    }
    let (t0, t1) = threads;
    for d in thread_deviations(policy, &frames, &states, &noise, windows, threads) {
        lines.push(row(format!("alone, {t0} vs {t1} threads"), &d));
    }
    lines.join("\n")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NormStats;
    use crate::{PolicyConfig, PolicyVariant};

    fn tiny(variant: &str) -> Policy {
        tch::manual_seed(0);
        let config = PolicyConfig::tiny(PolicyVariant::parse(variant).unwrap());
        let stats = NormStats::symmetric(&config, 1.0);
        Policy::new(config, &stats, Device::Cpu).unwrap()
    }

    #[test]
    fn a_batch_of_one_against_itself_is_exact_and_every_stage_is_measured() {
        tch::set_num_threads(1);
        // With one observation, a batch of one is the sample alone: nothing may differ.
        let single = tiny("crop+1obs");
        let (frames, states, noise) = probe_inputs(&single, 3, 1);
        let one = batch_deviations(&single, &frames, &states, &noise, &[1]);
        let stages: Vec<&str> = one.iter().map(|d| d.stage).collect();
        assert_eq!(stages, ["heatmap logits", "gaze", "crops", "image features", "actions"]);
        assert!(one.iter().all(StageDeviation::is_exact), "{one:?}");
        // With eight, one history is eight frames encoded together: the image stages compare
        // them with each frame alone; the actions, from the same encodings, are exact.
        let policy = tiny("crop+8obs");
        let (frames, states, noise) = probe_inputs(&policy, 3, 1);
        let one = batch_deviations(&policy, &frames, &states, &noise, &[1]);
        assert!(one.iter().filter(|d| d.stage != "actions").all(|d| d.batch == 8), "{one:?}");
        assert!(one.iter().find(|d| d.stage == "actions").unwrap().is_exact(), "{one:?}");
        // Larger batches are measured, value by value (whether they differ is the kernels' say).
        let three = batch_deviations(&policy, &frames, &states, &noise, &[3]);
        let actions = three.iter().find(|d| d.stage == "actions").unwrap();
        assert_eq!((actions.batch, actions.values), (3, 3 * 16 * 21));
        assert!(three.iter().all(|d| d.max_abs.is_finite() && d.max_abs < 1e-2), "{three:?}");
        // The same thread count twice is exact.
        let same = thread_deviations(&policy, &frames, &states, &noise, 2, (1, 1));
        assert!(same.iter().all(StageDeviation::is_exact), "{same:?}");
    }
}
