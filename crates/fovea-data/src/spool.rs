//! The images of the episode being recorded, streamed out of memory as they arrive, so that a
//! recorder's resident memory stays flat over an episode of any length (a 60 s teleoperated
//! episode at 640×480 stereo is 2.8 GB of raw frames).
//!
//! A worker thread takes each frame's images from a bounded queue (at most [`QUEUE_FRAMES`]
//! frames wait, plus the one the worker holds; a full queue makes `push` wait, which turns a
//! slow disk into back-pressure), accumulates their statistics, and either PNG-encodes them
//! into a spool file beside the dataset (`data/.spool-E.tmpPID`; the parquet is written from
//! it at commit) or pipes them into one ffmpeg per camera (video datasets; the MP4s are moved
//! to their final names when the stream is committed, just before the parquet). An episode
//! dropped while streaming leaves nothing: the worker removes its spool and its half-encoded
//! videos. A crash leaves only `.tmp` names, and MP4s of an episode that was never committed,
//! which opening the dataset again removes (temporaries of a process still running are left
//! alone).

use crate::format::DatasetError;
use crate::stats::{FeatureStats, StatsAccumulator};
use crate::video::VideoEncoder;
use fovea_sim::Image;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// Frames that may wait for the worker (beyond the one it holds).
pub const QUEUE_FRAMES: usize = 8;

/// Where a streamed episode's images go.
pub(crate) enum Sink {
    /// PNG bytes into a spool file at this path.
    Spool(PathBuf),
    /// One MP4 per camera (final path of each), at `fps`.
    Videos(Vec<PathBuf>, u32),
}

enum Message {
    Frame(Vec<Image>),
    Commit,
}

/// The PNG bytes of an episode's frames, in a file: frame-major, camera-minor. Read through
/// the handle that wrote it, so that another process's clean-up of `.tmp` names cannot take
/// the bytes away mid-episode.
pub(crate) struct Spool {
    path: PathBuf,
    file: File,
    /// (offset, length) of each image, `frame * cameras + camera`.
    index: Vec<(u64, u64)>,
    cameras: usize,
}

impl Spool {
    /// Image bytes in the spool.
    pub(crate) fn bytes(&self) -> u64 {
        self.index.iter().map(|(_, len)| len).sum()
    }

    /// The PNG bytes of frames `from..to`, per camera: `[camera][frame - from]`.
    pub(crate) fn read(&self, from: usize, to: usize) -> Result<Vec<Vec<Vec<u8>>>, DatasetError> {
        use std::os::unix::fs::FileExt;
        let mut out = vec![Vec::with_capacity(to - from); self.cameras];
        for f in from..to {
            for (c, images) in out.iter_mut().enumerate() {
                let (offset, len) = self.index[f * self.cameras + c];
                let mut bytes = vec![0; len as usize];
                self.file
                    .read_exact_at(&mut bytes, offset)
                    .map_err(|e| spool_err(&self.path, "reading", e))?;
                images.push(bytes);
            }
        }
        Ok(out)
    }
}

impl Drop for Spool {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A spool being written: PNGs appended through a buffer, the reading handle kept.
struct SpoolWriter {
    path: PathBuf,
    file: File,
    writer: BufWriter<File>,
    index: Vec<(u64, u64)>,
    offset: u64,
}

impl SpoolWriter {
    fn create(path: &Path) -> Result<Self, DatasetError> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| spool_err(dir, "creating", e))?;
        }
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .map_err(|e| spool_err(path, "creating", e))?;
        let writer = BufWriter::new(file.try_clone().map_err(|e| spool_err(path, "creating", e))?);
        Ok(SpoolWriter { path: path.to_path_buf(), file, writer, index: vec![], offset: 0 })
    }

    fn append(&mut self, png: &[u8]) -> Result<(), DatasetError> {
        self.writer.write_all(png).map_err(|e| spool_err(&self.path, "writing", e))?;
        self.index.push((self.offset, png.len() as u64));
        self.offset += png.len() as u64;
        Ok(())
    }

    /// Flushed, not synced: the spool is read back and removed at once.
    fn finish(self, cameras: usize) -> Result<Spool, DatasetError> {
        let SpoolWriter { path, file, writer, index, .. } = self;
        if let Err(e) = writer.into_inner().map_err(|e| e.into_error()) {
            let _ = std::fs::remove_file(&path);
            return Err(spool_err(&path, "writing", e));
        }
        Ok(Spool { path, file, index, cameras })
    }

    fn remove(self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// What the worker produced for a committed episode.
pub(crate) struct Streamed {
    /// Frames streamed.
    pub frames: usize,
    /// Per camera, in the sink's order: the `observation.images.*` statistics.
    pub stats: Vec<FeatureStats>,
    /// The PNG spool (PNG datasets), removed when dropped.
    pub spool: Option<Spool>,
}

fn spool_err(path: &Path, action: &'static str, e: std::io::Error) -> DatasetError {
    // Through the simulation's I/O error: a full disk's message says how much space is left.
    let sim = fovea_sim::SimError::io(action, path, e);
    DatasetError::File { path: path.to_path_buf(), source: sim.into() }
}

/// The images of one episode on their way out of memory.
pub(crate) struct ImageStream {
    sender: Option<SyncSender<Message>>,
    worker: Option<JoinHandle<Result<Option<Streamed>, DatasetError>>>,
}

impl ImageStream {
    /// Starts the worker for images of `cameras`, each `image_size`, into `sink`.
    pub(crate) fn start(cameras: usize, image_size: (u32, u32), sink: Sink) -> Result<Self, DatasetError> {
        let (sender, receiver) = sync_channel::<Message>(QUEUE_FRAMES);
        let mut encoders = match &sink {
            Sink::Videos(paths, fps) => paths
                .iter()
                .map(|p| VideoEncoder::start(p, image_size, (*fps, 1)))
                .collect::<Result<Vec<_>, _>>()?,
            Sink::Spool(_) => vec![],
        };
        let mut spool = match &sink {
            Sink::Spool(path) => Some(SpoolWriter::create(path)?),
            Sink::Videos(..) => None,
        };
        let spool_path = spool.as_ref().map(|s| s.path.clone());
        let worker = std::thread::Builder::new()
            .name("fovea-episode-images".into())
            .spawn(move || -> Result<Option<Streamed>, DatasetError> {
                let mut stats: Vec<StatsAccumulator> =
                    (0..cameras).map(|_| StatsAccumulator::new(3)).collect();
                let mut frames = 0;
                let result = (|| {
                    for message in receiver {
                        let images = match message {
                            Message::Frame(images) => images,
                            Message::Commit => return Ok(true),
                        };
                        for (c, img) in images.iter().enumerate() {
                            crate::stats::image_stats(img, &mut stats[c]);
                            match spool.as_mut() {
                                Some(s) => s.append(&img.encode_png())?,
                                None => encoders[c].push(img)?,
                            }
                        }
                        frames += 1;
                    }
                    Ok(false) // the sender went away: the episode is dropped
                })();
                match result {
                    Ok(true) => {
                        for e in encoders {
                            e.finish()?;
                        }
                        let spool = spool.map(|s| s.finish(cameras)).transpose()?;
                        let stats = stats.into_iter().map(|a| a.finish()).collect();
                        Ok(Some(Streamed { frames, stats, spool }))
                    }
                    // Encoders dropped unfinished remove their files.
                    Ok(false) => {
                        if let Some(s) = spool {
                            s.remove();
                        }
                        Ok(None)
                    }
                    Err(e) => {
                        if let Some(s) = spool {
                            s.remove();
                        }
                        Err(e)
                    }
                }
            })
            .map_err(|e| {
                if let Some(p) = &spool_path {
                    let _ = std::fs::remove_file(p);
                }
                DatasetError::File { path: PathBuf::from("."), source: e.into() }
            })?;
        Ok(ImageStream { sender: Some(sender), worker: Some(worker) })
    }

    /// Queues one frame's images (in the sink's camera order); waits while the queue is full.
    /// A failure of the worker (a full disk, ffmpeg) is returned here, at the latest.
    pub(crate) fn push(&mut self, images: Vec<Image>) -> Result<(), DatasetError> {
        let sent = self.sender.as_ref().map(|s| s.send(Message::Frame(images)));
        match sent {
            Some(Ok(())) => Ok(()),
            // The worker stopped: its error says why.
            _ => Err(self.join().err().unwrap_or_else(|| DatasetError::File {
                path: PathBuf::from("."),
                source: "the episode's image writer stopped".into(),
            })),
        }
    }

    /// Ends the stream for a commit: everything queued is written, the videos are in place.
    pub(crate) fn commit(mut self) -> Result<Streamed, DatasetError> {
        if let Some(s) = self.sender.as_ref() {
            // A worker that already stopped reports its error on join.
            let _ = s.send(Message::Commit);
        }
        self.join()?.ok_or_else(|| DatasetError::File {
            path: PathBuf::from("."),
            source: "the episode's image writer stopped before the commit".into(),
        })
    }

    fn join(&mut self) -> Result<Option<Streamed>, DatasetError> {
        self.sender = None;
        match self.worker.take().map(|w| w.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(DatasetError::File {
                path: PathBuf::from("."),
                source: "the episode's image writer panicked".into(),
            }),
            None => Ok(None),
        }
    }
}

impl Drop for ImageStream {
    /// An uncommitted episode: the worker removes what it wrote.
    fn drop(&mut self) {
        let _ = self.join();
    }
}
