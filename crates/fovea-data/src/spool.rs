//! The images of the episode being recorded, streamed out of memory as they arrive, so that a
//! recorder's resident memory stays flat over an episode of any length (a 60 s teleoperated
//! episode at 640×480 stereo is 2.8 GB of raw frames).
//!
//! A worker thread takes each frame's images from a bounded queue ([`QUEUE_FRAMES`] frames at
//! most wait in memory; a full queue makes `push` wait, which bounds a slow disk's cost to
//! back-pressure), accumulates their statistics, and either PNG-encodes them into a spool
//! file beside the dataset (`data/.spool-E.tmpPID`; the parquet is written from it at commit)
//! or pipes them into one ffmpeg per camera (video datasets; the MP4 is moved into place at
//! commit). An episode dropped before its commit leaves nothing: the worker removes its spool
//! and its half-encoded videos, and a crash leaves only `.tmp` names, which opening the
//! dataset again removes.

use crate::lerobot::DatasetError;
use crate::stats::{FeatureStats, StatsAccumulator};
use crate::video::VideoEncoder;
use fovea_sim::Image;
use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc::{sync_channel, SyncSender};
use std::thread::JoinHandle;

/// Frames that may wait for the worker.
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

/// The PNG bytes of an episode's frames, in a file: frame-major, camera-minor.
pub(crate) struct Spool {
    path: PathBuf,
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
        let err = |e: std::io::Error| spool_err(&self.path, "reading", e);
        let mut file = File::open(&self.path).map_err(err)?;
        let mut out = vec![Vec::with_capacity(to - from); self.cameras];
        for f in from..to {
            for (c, images) in out.iter_mut().enumerate() {
                let (offset, len) = self.index[f * self.cameras + c];
                file.seek(SeekFrom::Start(offset)).map_err(err)?;
                let mut bytes = vec![0; len as usize];
                file.read_exact(&mut bytes).map_err(err)?;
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
    DatasetError::File { path: path.to_path_buf(), message: sim.to_string() }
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
            Sink::Spool(path) => {
                if let Some(dir) = path.parent() {
                    std::fs::create_dir_all(dir).map_err(|e| spool_err(dir, "creating", e))?;
                }
                let file = File::create(path).map_err(|e| spool_err(path, "creating", e))?;
                Some((path.clone(), BufWriter::new(file), Vec::new(), 0u64))
            }
            Sink::Videos(..) => None,
        };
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
                            crate::lerobot::image_stats(img, &mut stats[c]);
                            if let Some((path, file, index, offset)) = spool.as_mut() {
                                let png = img.encode_png();
                                file.write_all(&png).map_err(|e| spool_err(path, "writing", e))?;
                                index.push((*offset, png.len() as u64));
                                *offset += png.len() as u64;
                            } else {
                                encoders[c].push(img)?;
                            }
                        }
                        frames += 1;
                    }
                    Ok(false) // the sender went away: the episode is dropped
                })();
                let remove_spool = |spool: &Option<(PathBuf, BufWriter<File>, Vec<(u64, u64)>, u64)>| {
                    if let Some((path, ..)) = spool {
                        let _ = std::fs::remove_file(path);
                    }
                };
                match result {
                    Ok(true) => {
                        for e in encoders {
                            e.finish()?;
                        }
                        let spool = match spool {
                            Some((path, file, index, _)) => {
                                let flushed = file.into_inner().map_err(|e| e.into_error());
                                if let Err(e) = flushed.and_then(|f| f.sync_data()) {
                                    let _ = std::fs::remove_file(&path);
                                    return Err(spool_err(&path, "writing", e));
                                }
                                Some(Spool { path, index, cameras })
                            }
                            None => None,
                        };
                        Ok(Some(Streamed {
                            frames,
                            stats: stats.into_iter().map(|a| a.finish()).collect(),
                            spool,
                        }))
                    }
                    Ok(false) => {
                        remove_spool(&spool);
                        Ok(None) // encoders dropped unfinished remove their files
                    }
                    Err(e) => {
                        remove_spool(&spool);
                        Err(e)
                    }
                }
            })
            .map_err(|e| DatasetError::File { path: PathBuf::from("."), message: e.to_string() })?;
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
                message: "the episode's image writer stopped".into(),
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
            message: "the episode's image writer stopped before the commit".into(),
        })
    }

    fn join(&mut self) -> Result<Option<Streamed>, DatasetError> {
        self.sender = None;
        match self.worker.take().map(|w| w.join()) {
            Some(Ok(r)) => r,
            Some(Err(_)) => Err(DatasetError::File {
                path: PathBuf::from("."),
                message: "the episode's image writer panicked".into(),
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
