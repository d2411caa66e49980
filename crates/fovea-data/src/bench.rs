//! The data path's benchmarks: recording memory (`fovea dataset bench-recording`: one long
//! stereo episode streamed through the recorder, the resident set before, at the peak and
//! after the commit) and loader speed (`fovea dataset bench-loader`: the frame cache built or
//! loaded, then training windows assembled into batches).

use crate::format::{DatasetError, DatasetFormat, Frame};
use crate::reader::Dataset;
use crate::recorder::{Recorder, RecordingConfig};
use crate::windows::{default_cache_dir, Batch, FrameCache, Sampler, WindowSpec};
use fovea_sim::bench::{current_rss_bytes, peak_rss_bytes};
use fovea_sim::{Camera, Env, EnvConfig, Task, TaskVariant};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// What the recording benchmark records.
#[derive(Clone, Debug)]
pub struct RecordingBench {
    /// The scene recorded (its first frame, shifted a column a frame).
    pub task: Task,
    /// Frames of the one episode.
    pub frames: usize,
    /// Image width, pixels (both stereo cameras).
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Images as AV1 video instead of PNG.
    pub video: bool,
    /// Where the dataset goes (must not exist; removed afterwards). `None`: a temporary folder.
    pub out: Option<PathBuf>,
}

/// What the recording benchmark measured (memory in MiB, times in seconds).
#[derive(Clone, Debug, Serialize)]
pub struct RecordingReport {
    /// Frames recorded.
    pub frames: usize,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Cameras per frame.
    pub cameras: usize,
    /// AV1 video instead of PNG.
    pub video: bool,
    /// Resident set before the first frame.
    pub rss_before_mb: f64,
    /// Its peak through the commit.
    pub rss_peak_mb: f64,
    /// After the commit.
    pub rss_after_mb: f64,
    /// Peak minus before.
    pub growth_mb: f64,
    /// The episode's frames uncompressed: what holding them until the commit would cost.
    pub raw_frames_mb: f64,
    /// Recording, up to the last frame.
    pub record_s: f64,
    /// Recording and the commit.
    pub total_s: f64,
}

/// Two lines: the memory, then the raw frames' size and the times.
impl std::fmt::Display for RecordingReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} stereo frames at {}x{} ({}): RSS {:.0} MB before, {:.0} MB at the peak through the commit (+{:.1} MB), {:.0} MB after it",
            self.frames,
            self.width,
            self.height,
            if self.video { "AV1 video" } else { "PNG" },
            self.rss_before_mb,
            self.rss_peak_mb,
            self.growth_mb,
            self.rss_after_mb
        )?;
        write!(
            f,
            "the episode's raw frames: {:.0} MB (what holding them until the commit would cost); recorded in {:.1} s, committed after {:.1} s",
            self.raw_frames_mb, self.record_s, self.total_s
        )
    }
}

/// Why a benchmark could not run.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// Writing, reading or checking the dataset failed.
    #[error(transparent)]
    Dataset(#[from] DatasetError),
    /// The benchmark's scene could not be built.
    #[error("the benchmark's scene: {0}")]
    Sim(#[from] fovea_sim::SimError),
    /// The request cannot be carried out, said plainly.
    #[error("{0}")]
    Config(String),
}

impl RecordingBench {
    /// Records the episode, checks the dataset and removes it.
    pub fn run(&self) -> Result<RecordingReport, BenchError> {
        let out = match &self.out {
            Some(o) if o.exists() => {
                return Err(BenchError::Config(format!(
                    "--out {} exists: name a folder that does not (it is removed afterwards)",
                    o.display()
                )))
            }
            Some(o) => o.clone(),
            None => std::env::temp_dir().join(format!("fovea-bench-recording-{}", std::process::id())),
        };
        let (w, h) = (self.width, self.height);
        let cameras = vec![Camera::ZedLeft, Camera::ZedRight];
        let mut env = Env::new(EnvConfig {
            task: self.task,
            cameras: cameras.clone(),
            image_width: w,
            image_height: h,
            ..Default::default()
        })?;
        let first = env.reset(0, TaskVariant::InDistribution)?;
        let config = RecordingConfig {
            task: self.task,
            cameras: cameras.clone(),
            image_size: (w, h),
            format: DatasetFormat::V3_0,
            video: self.video,
            action_noise: None,
        };
        let mut recorder = Recorder::open(&out, &config, Some(0))?;
        let mb = |b: u64| b as f64 / 1048576.0;
        let before = current_rss_bytes();
        let mut peak = before;
        let t = Instant::now();
        for i in 0..self.frames {
            // The rendered scene, shifted a column a frame: realistic content, never twice the same.
            let mut observation = first.clone();
            for img in observation.images.values_mut() {
                let row = (img.width * 3) as usize;
                for line in img.rgb.chunks_mut(row) {
                    line.rotate_left((i * 3) % row);
                }
            }
            let frame = Frame::recorded(observation, &first.state, [0.0; 2], [0.0; 2], &[[0.0; 16]; 3]);
            recorder.add_frame(frame)?;
            if i % 50 == 0 {
                peak = peak.max(current_rss_bytes());
            }
        }
        let record_s = t.elapsed().as_secs_f64();
        peak = peak.max(current_rss_bytes());
        recorder.finish_episode(0)?;
        let after = current_rss_bytes();
        // The kernel's high-water mark covers the commit too (it can only overstate the growth).
        let peak = peak.max(peak_rss_bytes());
        let total_s = t.elapsed().as_secs_f64();
        let raw = (self.frames * cameras.len()) as u64 * (w * h * 3) as u64;
        let problems = Dataset::open(&out)?.validate();
        std::fs::remove_dir_all(&out)
            .map_err(|e| DatasetError::File { path: out.clone(), source: e.into() })?;
        if !problems.is_empty() {
            return Err(BenchError::Config(format!(
                "the benchmark's dataset is invalid: {}",
                problems.join("; ")
            )));
        }
        Ok(RecordingReport {
            frames: self.frames,
            width: w,
            height: h,
            cameras: cameras.len(),
            video: self.video,
            rss_before_mb: mb(before),
            rss_peak_mb: mb(peak),
            rss_after_mb: mb(after),
            growth_mb: mb(peak.saturating_sub(before)),
            raw_frames_mb: mb(raw),
            record_s,
            total_s,
        })
    }
}

/// What the loader benchmark assembles.
#[derive(Clone, Debug)]
pub struct LoaderBench {
    /// Windows per batch.
    pub batch: usize,
    /// Observations per window.
    pub history: usize,
    /// Batches timed (after one warm-up batch).
    pub batches: usize,
    /// Load the frame cache from (or save it to) its file; `false`: decode every frame.
    pub cache_file: bool,
}

/// What the loader benchmark measured.
#[derive(Clone, Debug, Serialize)]
pub struct LoaderReport {
    /// Frames in the cache (`zed_cam_left` at the dataset's size).
    pub frames: usize,
    /// Building or loading the cache, seconds.
    pub cache_build_s: f64,
    /// Whether the cache came from its file.
    pub cache_from_file: bool,
    /// Windows assembled per second.
    pub samples_per_s: f64,
    /// Windows per batch.
    pub batch: usize,
    /// Observations per window.
    pub history: usize,
    /// A byte of every batch summed, so that the work cannot be optimised away.
    pub checksum: u64,
    /// The cache's image bytes, MB.
    #[serde(skip)]
    pub cache_mb: f64,
}

/// Two lines: the cache, then the loader's rate.
impl std::fmt::Display for LoaderReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "cache: {} frames of zed_cam_left {} in {:.1} s ({:.0} MB)",
            self.frames,
            if self.cache_from_file { "loaded from the cache file" } else { "decoded" },
            self.cache_build_s,
            self.cache_mb
        )?;
        write!(
            f,
            "loader: {:.0} samples/s (batch {}, history {} at stride 3, 16 actions at stride 3)",
            self.samples_per_s, self.batch, self.history
        )
    }
}

impl LoaderBench {
    /// Builds (or loads) `dataset`'s frame cache and times the batches.
    pub fn run(&self, dataset: &Dataset) -> Result<LoaderReport, BenchError> {
        let size = dataset.spec().image_size;
        let t = Instant::now();
        let (cache, from_file) = if self.cache_file {
            FrameCache::load_or_build(dataset, Camera::ZedLeft, size, &default_cache_dir())?
        } else {
            (FrameCache::build(dataset, Camera::ZedLeft, size)?, false)
        };
        let cache_build_s = t.elapsed().as_secs_f64();
        let windows = WindowSpec::paper(self.history);
        let mut sampler = Sampler::new(&cache, 0);
        let mut batch = Batch::default();
        cache.fill_batch(&windows, &sampler.next_batch(self.batch), &mut batch); // warm-up: buffers grow once
        let t = Instant::now();
        let mut checksum = 0u64;
        for _ in 0..self.batches {
            cache.fill_batch(&windows, &sampler.next_batch(self.batch), &mut batch);
            checksum = checksum.wrapping_add(batch.images[batch.images.len() / 2] as u64);
        }
        let secs = t.elapsed().as_secs_f64();
        Ok(LoaderReport {
            frames: cache.len(),
            cache_build_s,
            cache_from_file: from_file,
            samples_per_s: (self.batches * self.batch) as f64 / secs,
            batch: self.batch,
            history: self.history,
            checksum,
            cache_mb: cache.images.len() as f64 / 1e6,
        })
    }
}
