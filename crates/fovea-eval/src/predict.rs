//! One call of the policy's network for a group of rollouts, taken out of the rollouts so that
//! it can run on another thread, and a pool of threads that runs such calls side by side.
//!
//! With [`crate::rollout::Batching::PerRollout`] every call holds one rollout. A call on one
//! intra-op thread gives the same numbers whichever thread runs it and whatever runs beside it,
//! so [`PredictionPool`] runs as many calls at once as it has threads, each on one intra-op
//! thread: the rollouts stay independent of their neighbours (and of `--threads`) and the cores
//! are kept busy without batching across rollouts.

use fovea_policy::model::FrameEncoding;
use fovea_policy::Policy;
use fovea_sim::robot::ACTION_DIM;
use fovea_sim::Image;
use std::collections::VecDeque;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use tch::{Kind, Tensor};

/// The inputs of one network call for `rows` rollouts (one row each).
pub(crate) struct ChunkCall {
    /// The agent's slot of each row.
    pub slots: Vec<usize>,
    /// Per row, its T history frames' encodings, moved out of the slot (`None`: not encoded
    /// yet, or to be encoded again); they come back, all encoded, in the prediction.
    pub encoded: Vec<VecDeque<Option<FrameEncoding>>>,
    /// (row, history index) of each frame to encode, oldest row first.
    pub missing: Vec<(usize, usize)>,
    /// (M, H, W, 3) bytes of the frames in `missing`.
    pub missing_bytes: Vec<u8>,
    /// (B, T, 21) joint states, raw.
    pub states: Vec<f32>,
    /// (B, T, E) environment states, raw (empty unless the policy sees them).
    pub env_states: Vec<f32>,
    /// (B, K, A) the flow's initial noise, from each rollout's own generator.
    pub noise: Vec<f32>,
}

/// What an agent showed at one step, for media: the predicted gaze, the gaze heatmap and the
/// history of foveal crops (Figures 4 and 5).
#[derive(Clone, Debug, Default)]
pub struct Annotation {
    /// Predicted gaze of the newest frame, [−1, 1] of the image.
    pub gaze: Option<[f32; 2]>,
    /// Heatmap probabilities of the newest frame, (rows, cols, values).
    pub heatmap: Option<(usize, usize, Vec<f32>)>,
    /// The crops the encoder saw, oldest first (de-normalised to RGB).
    pub crops: Vec<Image>,
}

/// What went wrong predicting chunks: the prediction threads stopped or could not start.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct PredictError(pub String);

/// What one call predicted, row by row.
pub(crate) struct ChunkPrediction {
    /// The agent's slot of each row.
    pub slots: Vec<usize>,
    /// Per row, its T history frames' encodings, every one now computed (all `None` for
    /// policies without images).
    pub encoded: Vec<VecDeque<Option<FrameEncoding>>>,
    /// Per row, the (K·A) action chunk, unnormalised.
    pub chunks: Vec<Vec<f32>>,
    /// Per row, the gaze, heatmap and crops of the call, for media.
    pub annotations: Vec<Annotation>,
}

/// Runs the network on `call`: encodes the frames not encoded yet, in one batch, then samples
/// the flow for every row from its own noise. Pure: the numbers depend only on the call's
/// inputs, its batch shape and the thread settings of the calling thread.
pub(crate) fn predict(policy: &Policy, call: ChunkCall) -> ChunkPrediction {
    let cfg = &policy.config;
    let (h, w) = cfg.image_size;
    let t = cfg.variant.history as i64;
    let b = call.slots.len() as i64;
    let e = cfg.env_state_dim;
    let dev = policy.device();
    let mut encoded = call.encoded;
    let frames = cfg.variant.uses_images().then(|| {
        if !call.missing.is_empty() {
            let batch = Tensor::from_slice(&call.missing_bytes)
                .view([call.missing.len() as i64, h, w, 3])
                .to_device(dev);
            let enc = policy.encode_frames(&batch);
            for (i, &(row, j)) in call.missing.iter().enumerate() {
                encoded[row][j] = Some(enc.select(&Tensor::from_slice(&[i as i64])));
            }
        }
        let rows: Vec<&FrameEncoding> =
            encoded.iter().flat_map(|history| history.iter().map(|e| e.as_ref().expect("encoded"))).collect();
        FrameEncoding::cat(&rows) // (B·T) rows in (B, T) order
    });
    let states = Tensor::from_slice(&call.states).view([b, t, ACTION_DIM as i64]).to_device(dev);
    let noise = Tensor::from_slice(&call.noise).view([b, cfg.chunk, cfg.action_dim]);
    let env_states = Tensor::from_slice(&call.env_states).view([b, t, e]).to_device(dev);
    let out = policy.act_from_encoding(frames.as_ref(), &states, (e > 0).then_some(&env_states), &noise);
    let actions = out.actions.to_device(tch::Device::Cpu).to_kind(Kind::Float);
    let rows = 0..call.slots.len() as i64;
    let chunks = rows.clone().map(|k| actions.get(k).view([-1]).try_into().expect("f32 actions")).collect();
    let annotations = rows
        .map(|k| {
            let gaze = out.gaze.as_ref().map(|g| {
                let v: Vec<f32> = g.get(k).get(t - 1).to_device(tch::Device::Cpu).try_into().expect("gaze");
                [v[0], v[1]]
            });
            let heatmap = out.heatmap.as_ref().map(|hm| {
                let last = hm.get(k).get(t - 1).to_device(tch::Device::Cpu);
                let (r, c) = (last.size()[0] as usize, last.size()[1] as usize);
                (r, c, Vec::<f32>::try_from(last.view([-1])).expect("heatmap"))
            });
            let crops =
                out.crops.as_ref().map_or(vec![], |c| (0..t).map(|j| crop_image(&c.get(k).get(j))).collect());
            Annotation { gaze, heatmap, crops }
        })
        .collect();
    ChunkPrediction { slots: call.slots, encoded, chunks, annotations }
}

/// ImageNet-normalised (3, h, w) crop → RGB image.
fn crop_image(t: &Tensor) -> Image {
    let mean = Tensor::from_slice(&fovea_policy::model::IMAGENET_MEAN).view([3, 1, 1]);
    let std = Tensor::from_slice(&fovea_policy::model::IMAGENET_STD).view([3, 1, 1]);
    let rgb = ((t.to_device(tch::Device::Cpu) * std + mean) * 255.0).clamp(0.0, 255.0).to_kind(Kind::Uint8);
    let (h, w) = (rgb.size()[1], rgb.size()[2]);
    let bytes: Vec<u8> = rgb.permute([1, 2, 0]).contiguous().view([-1]).try_into().expect("u8 crop");
    Image { width: w as u32, height: h as u32, rgb: bytes }
}

type Job = (usize, ChunkCall);
type Done = (usize, Result<ChunkPrediction, String>);

/// Threads that run network calls side by side, each on one intra-op thread and with its own
/// copy of the weights (tch's tensors may move between threads but not be shared by them).
///
/// The threads live as long as the pool: the thread counts of OpenMP and MKL are each
/// thread's own, and changing them clears oneDNN's cache of compiled kernels, so each thread
/// sets them once, when it starts. (libtorch's `set_num_threads` also stores the count that
/// threads started later begin with and turns MKL's dynamic threading off process-wide; the
/// CLI sets the thread count at start-up so that those are the same before and after a pool.)
pub(crate) struct PredictionPool {
    jobs: Option<mpsc::Sender<Job>>,
    done: mpsc::Receiver<Done>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl PredictionPool {
    /// `threads` (≥ 1) threads, each calling its own copy of `policy`.
    pub fn new(policy: &Policy, threads: usize) -> Result<PredictionPool, PredictError> {
        let (jobs, job_queue) = mpsc::channel::<Job>();
        let (done_tx, done) = mpsc::channel::<Done>();
        let job_queue = Arc::new(Mutex::new(job_queue));
        let copies = (0..threads.max(1))
            .map(|_| policy.duplicate().map_err(|e| PredictError(e.to_string())))
            .collect::<Result<Vec<_>, _>>()?;
        let threads = copies
            .into_iter()
            .enumerate()
            .map(|(k, policy)| {
                let (job_queue, done_tx) = (job_queue.clone(), done_tx.clone());
                std::thread::Builder::new().name(format!("fovea-predict-{k}")).spawn(move || {
                    tch::set_num_threads(1);
                    loop {
                        let job = job_queue.lock().map(|q| q.recv());
                        let Ok(Ok((index, call))) = job else { return };
                        let prediction =
                            std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| predict(&policy, call)))
                                .map_err(|panic| {
                                    panic
                                        .downcast_ref::<String>()
                                        .cloned()
                                        .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                                        .unwrap_or_else(|| "the policy's network panicked".into())
                                });
                        if done_tx.send((index, prediction)).is_err() {
                            return;
                        }
                    }
                })
            })
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| PredictError(format!("starting a prediction thread: {e}")))?;
        Ok(PredictionPool { jobs: Some(jobs), done, threads })
    }

    /// Runs every call, as many at once as the pool has threads; the predictions in the calls'
    /// order.
    pub fn run(&self, calls: Vec<ChunkCall>) -> Result<Vec<ChunkPrediction>, PredictError> {
        let n = calls.len();
        let jobs = self.jobs.as_ref().expect("the pool is running");
        for job in calls.into_iter().enumerate() {
            jobs.send(job).map_err(|_| PredictError("the prediction threads stopped".into()))?;
        }
        // Every answer is collected, failed or not, so that none is left for the next run.
        let mut out: Vec<Option<Result<ChunkPrediction, String>>> = (0..n).map(|_| None).collect();
        for _ in 0..n {
            let (index, prediction) =
                self.done.recv().map_err(|_| PredictError("the prediction threads stopped".into()))?;
            out[index] = Some(prediction);
        }
        out.into_iter().map(|p| p.expect("every call answered").map_err(PredictError)).collect()
    }
}

impl Drop for PredictionPool {
    fn drop(&mut self) {
        self.jobs.take(); // the threads' queue closes: each returns
        for thread in self.threads.drain(..) {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use fovea_policy::invariance::probe_inputs;
    use fovea_policy::model::NormStats;
    use fovea_policy::{PolicyConfig, PolicyVariant};

    /// One call per window of the probe inputs, every history frame still to encode.
    fn calls(policy: &Policy, windows: i64) -> Vec<ChunkCall> {
        let t = policy.config.variant.history;
        let (frames, states, noise) = probe_inputs(policy, windows, 3);
        let frame_bytes = frames.numel() / (windows as usize * t);
        let (frames, states, noise): (Vec<u8>, Vec<f32>, Vec<f32>) = (
            frames.view([-1]).try_into().unwrap(),
            states.view([-1]).try_into().unwrap(),
            noise.view([-1]).try_into().unwrap(),
        );
        let per = |v: &[f32], k: usize| v.chunks(v.len() / windows as usize).nth(k).unwrap().to_vec();
        (0..windows as usize)
            .map(|k| ChunkCall {
                slots: vec![k],
                encoded: vec![(0..t).map(|_| None).collect()],
                missing: (0..t).map(|j| (0, j)).collect(),
                missing_bytes: frames[k * t * frame_bytes..(k + 1) * t * frame_bytes].to_vec(),
                states: per(&states, k),
                env_states: vec![],
                noise: per(&noise, k),
            })
            .collect()
    }

    #[test]
    fn calls_side_by_side_predict_what_calls_one_after_another_do() {
        tch::set_num_threads(1);
        tch::manual_seed(0);
        let config = PolicyConfig::tiny(PolicyVariant::parse("crop+8obs").unwrap());
        let stats = NormStats::symmetric(&config, 1.0);
        let policy = Policy::new(config, &stats, tch::Device::Cpu).unwrap();
        let alone: Vec<ChunkPrediction> =
            calls(&policy, 3).into_iter().map(|c| predict(&policy, c)).collect();
        let pool = PredictionPool::new(&policy, 2).unwrap();
        let side_by_side = pool.run(calls(&policy, 3)).unwrap();
        assert_eq!(side_by_side.len(), 3);
        for (a, b) in alone.iter().zip(&side_by_side) {
            assert_eq!(a.slots, b.slots, "the predictions come back in the calls' order");
            assert_eq!(a.chunks, b.chunks, "bit for bit");
            assert_eq!(a.annotations[0].gaze, b.annotations[0].gaze);
            assert_eq!(a.encoded[0].len(), 8);
            assert!(b.encoded[0].iter().all(Option::is_some), "every frame comes back encoded");
        }
        // The pool is reusable: a second round gives the same again.
        let again = pool.run(calls(&policy, 3)).unwrap();
        assert!(again.iter().zip(&side_by_side).all(|(a, b)| a.chunks == b.chunks));
    }
}
