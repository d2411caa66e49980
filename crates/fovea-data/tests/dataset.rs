//! Writer → reader round trips, appending, and clear errors for damaged datasets.

use fovea_data::format::{DatasetError, DatasetFormat, DatasetSpec, Frame};
use fovea_data::lerobot::DatasetWriter;
use fovea_data::reader::Dataset;
use fovea_sim::{Camera, Image};
use std::collections::BTreeMap;
use std::path::PathBuf;

const KEYS: [(&str, usize); 8] = [
    ("observation.state", 21),
    ("observation.environment_state", 14),
    ("action", 21),
    ("left_eye", 2),
    ("right_eye", 2),
    ("left_arm_pose", 16),
    ("right_arm_pose", 16),
    ("middle_arm_pose", 16),
];

fn spec() -> DatasetSpec {
    DatasetSpec {
        format: DatasetFormat::V3_0,
        fps: 25,
        robot_type: "av_aloha".into(),
        cameras: vec![Camera::ZedLeft],
        image_size: (8, 6),
        video: false,
        scene_version: Some("test-scene".into()),
        env_state_names: fovea_sim::Task::THREAD_NEEDLE.env_state_names(),
        task: Some(fovea_sim::Task::THREAD_NEEDLE),
        action_noise: None,
    }
}

/// Frame `i` of episode `e`: every vector value is `e + i/100`, the image a gradient.
fn frame(e: usize, i: usize) -> Frame {
    let mut vectors = BTreeMap::new();
    for (k, dim) in KEYS {
        vectors.insert(k, vec![e as f32 + i as f32 / 100.0; dim]);
    }
    let rgb = (0..8 * 6 * 3).map(|k| ((k * 5 + i + 40 * e) % 256) as u8).collect();
    let mut images = BTreeMap::new();
    images.insert(Camera::ZedLeft, Image { width: 8, height: 6, rgb });
    Frame { images, vectors }
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-data-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn write(root: &std::path::Path, episodes: &[usize]) -> DatasetWriter {
    let mut w = DatasetWriter::open_or_create(root, spec()).unwrap();
    for &len in episodes {
        let e = w.episodes().len();
        for i in 0..len {
            w.add_frame(frame(e, i)).unwrap();
        }
        w.finish_episode("thread the needle", None).unwrap();
    }
    w
}

#[test]
fn round_trip_and_append() {
    let root = tempdir("roundtrip");
    write(&root, &[5, 3]);
    let d = Dataset::open(&root).unwrap();
    assert_eq!(d.spec(), spec());
    assert_eq!(d.episodes.len(), 2);
    assert_eq!((d.episodes[1].length, d.episodes[1].dataset_range), (3, (5, 8)));
    assert_eq!(d.tasks, vec!["thread the needle".to_string()]);
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    let frames = d.read_frames(1).unwrap();
    assert_eq!(frames.len(), 3);
    assert_eq!(frames[2], frame(1, 2), "images and vectors survive the round trip exactly");
    // Per-episode stats, by hand: episode 0's state is 0.00 .. 0.04 → mean 0.02.
    let s = &d.episodes[0].stats["observation.state"];
    assert!((s.mean[0] - 0.02).abs() < 1e-6 && s.count == 5);

    // Appending continues the indices and keeps the earlier episodes.
    write(&root, &[4]);
    let d = Dataset::open(&root).unwrap();
    assert_eq!(d.episodes.len(), 3);
    assert_eq!(d.episodes[2].dataset_range, (8, 12));
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stats["observation.state"]["count"][0], 12);
    assert_eq!(stats["observation.images.zed_cam_left"]["mean"].as_array().unwrap().len(), 3);
}

#[test]
fn bad_frames_and_mismatched_appends_are_refused() {
    let root = tempdir("mismatch");
    let mut w = write(&root, &[2]);
    let mut f = frame(0, 0);
    f.vectors.insert("action", vec![0.0; 20]);
    let err = w.add_frame(f).unwrap_err().to_string();
    assert!(err.contains("'action' has 20 values, expected 21"), "{err}");
    let mut f = frame(0, 0);
    f.images.insert(Camera::ZedLeft, Image::black(4, 4));
    assert!(w.add_frame(f).unwrap_err().to_string().contains("image is 4x4, the dataset stores 8x6"));
    let other = DatasetSpec { cameras: vec![Camera::ZedLeft, Camera::Overhead], ..spec() };
    match DatasetWriter::open_or_create(&root, other) {
        Err(DatasetError::Mismatch { .. }) => {}
        Err(e) => panic!("unexpected error {e}"),
        Ok(_) => panic!("a dataset with other cameras was appended to"),
    }
    // The scene version is recorded, read back, and part of what an append must match: one
    // dataset never mixes episodes of two simulations.
    assert_eq!(Dataset::open(&root).unwrap().scene_version(), Some("test-scene"));
    let newer = DatasetSpec { scene_version: Some("other-scene".into()), ..spec() };
    assert!(matches!(DatasetWriter::open_or_create(&root, newer), Err(DatasetError::Mismatch { .. })));
    // So is the noise of noise-injected demonstrations: clean and noisy episodes never mix.
    let noisy = DatasetSpec {
        action_noise: Some(fovea_sim::expert::ActionNoise { std_rad: 0.03, time_constant_s: 0.3 }),
        ..spec()
    };
    assert!(matches!(
        DatasetWriter::open_or_create(&root, noisy.clone()),
        Err(DatasetError::Mismatch { .. })
    ));
    let noisy_root = tempdir("noisy");
    drop(DatasetWriter::open_or_create(&noisy_root, noisy.clone()).unwrap());
    let mut w = DatasetWriter::open_or_create(&noisy_root, noisy.clone()).unwrap();
    w.add_frame(frame(0, 0)).unwrap();
    w.finish_episode("thread the needle", Some(0)).unwrap();
    assert_eq!(Dataset::open(&noisy_root).unwrap().spec().action_noise, noisy.action_noise, "read back");
}

#[test]
fn damaged_datasets_give_clear_errors() {
    let root = tempdir("damaged");
    write(&root, &[3, 3]);
    // A truncated data file: validate names the episode and the file.
    let data = root.join("data/chunk-000/file-001.parquet");
    let bytes = std::fs::read(&data).unwrap();
    std::fs::write(&data, &bytes[..bytes.len() / 2]).unwrap();
    let problems = Dataset::open(&root).unwrap().validate();
    assert!(
        problems.iter().any(|p| p.contains("file-001.parquet") && p.contains("not a readable parquet file")),
        "{problems:?}"
    );
    // A key the spec is made of missing, or of the wrong type: the file and the key.
    let info_path = root.join("meta/info.json");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    let mut no_fps = info.clone();
    no_fps.as_object_mut().unwrap().remove("fps");
    std::fs::write(&info_path, no_fps.to_string()).unwrap();
    let err = Dataset::open(&root).unwrap_err().to_string();
    assert!(err.contains("meta/info.json") && err.contains("missing field `fps`"), "{err}");
    let mut flat_image = info.clone();
    flat_image["features"]["observation.images.zed_cam_left"]["shape"] = serde_json::json!([6]);
    std::fs::write(&info_path, flat_image.to_string()).unwrap();
    let err = Dataset::open(&root).unwrap_err().to_string();
    assert!(err.contains("features.observation.images.zed_cam_left.shape [6]"), "{err}");
    std::fs::write(&info_path, info.to_string()).unwrap();
    // fovea's metadata naming a task fovea does not know: the file and the task.
    let meta_path = root.join("meta/fovea.json");
    let meta = std::fs::read_to_string(&meta_path).unwrap();
    std::fs::write(&meta_path, meta.replace("thread-needle", "threadneedle")).unwrap();
    let err = Dataset::open(&root).unwrap_err().to_string();
    assert!(err.contains("meta/fovea.json") && err.contains("unknown task 'threadneedle'"), "{err}");
    std::fs::write(&meta_path, meta).unwrap();
    assert!(Dataset::open(&root).is_ok());
    // A corrupt info.json: opening says so.
    std::fs::write(root.join("meta/info.json"), b"{ truncated").unwrap();
    let err = Dataset::open(&root).unwrap_err().to_string();
    assert!(err.contains("info.json") && err.contains("not valid JSON"), "{err}");
    // Not a dataset at all.
    let err = Dataset::open(&root.join("nowhere")).unwrap_err().to_string();
    assert!(err.contains("is this a LeRobot dataset folder?"), "{err}");
    // An I/O failure keeps the I/O error as its cause (the CLI prints the whole chain).
    let blocker = root.join("a-file");
    std::fs::write(&blocker, b"not a folder").unwrap();
    let err =
        DatasetWriter::open_or_create(&blocker.join("dataset"), spec()).err().expect("a file is in the way");
    let cause = std::error::Error::source(&err).expect("a cause");
    assert!(cause.downcast_ref::<std::io::Error>().is_some(), "{cause:?}");
    assert!(err.to_string().contains("a-file"), "{err}");
}

#[test]
fn files_of_uncommitted_episodes_are_reported_and_rolled_back() {
    let root = tempdir("orphan");
    write(&root, &[2]);
    // What a run killed between the data file's rename and the commit of info.json leaves.
    std::fs::copy(root.join("data/chunk-000/file-000.parquet"), root.join("data/chunk-000/file-001.parquet"))
        .unwrap();
    // And the video of the same episode, already encoded (no episode names it).
    let video_dir = root.join("videos/observation.images.zed_cam_left/chunk-000");
    std::fs::create_dir_all(&video_dir).unwrap();
    std::fs::write(video_dir.join("file-001.mp4"), b"an encoded episode").unwrap();
    let d = Dataset::open(&root).unwrap();
    for name in ["file-001.parquet", "file-001.mp4"] {
        assert!(
            d.validate().iter().any(|p| p.contains(name) && p.contains("--repair")),
            "{:?}",
            d.validate()
        );
    }
    // Reopening for append rolls it back, and the next episode takes its place.
    write(&root, &[2]);
    assert!(!video_dir.join("file-001.mp4").exists(), "the orphaned video is removed");
    let d = Dataset::open(&root).unwrap();
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    assert_eq!(d.episodes.len(), 2);
}

#[test]
fn frame_cache_holds_every_frame_and_windows_index_it() {
    use fovea_data::windows::{FrameCache, WindowSpec};
    let root = tempdir("cache");
    write(&root, &[5, 7]);
    let d = Dataset::open(&root).unwrap();
    let cache = FrameCache::build(&d, Camera::ZedLeft, (8, 6)).unwrap();
    assert_eq!((cache.len(), cache.episodes.clone()), (12, vec![(0, 5), (5, 7)]));
    assert_eq!(cache.anchors().len(), 12);
    // Global frame 6 is episode 1, frame 1.
    assert_eq!(cache.image(6), &frame(1, 1).images[&Camera::ZedLeft].rgb[..]);
    assert!((cache.states[6 * 21] - 1.01).abs() < 1e-6);
    let w = cache.window(
        &WindowSpec { history: 2, history_stride: 3, chunk: 3, action_stride: 3, action_offset: 0 },
        1,
        2,
    );
    assert_eq!((w.observations, w.observation_pad), (vec![5, 7], vec![true, false]));
    assert_eq!((w.actions, w.action_pad), (vec![7, 10, 11], vec![false, false, true]));
    let small = FrameCache::build(&d, Camera::ZedLeft, (4, 3)).unwrap();
    assert_eq!(small.image(0).len(), 4 * 3 * 3);
    assert!(FrameCache::build(&d, Camera::Overhead, (8, 6)).is_err());

    // A batch holds exactly the windows' frames, and a sampler visits every anchor per pass.
    use fovea_data::windows::{Batch, Sampler};
    let spec = WindowSpec { history: 2, history_stride: 3, chunk: 3, action_stride: 3, action_offset: 0 };
    let mut batch = Batch::default();
    cache.fill_batch(&spec, &[(1, 2), (0, 0)], &mut batch);
    assert_eq!(batch.size, 2);
    // Window (1, 2) sees frames 5 (padding) and 7, window (0, 0) frame 0 twice: 3 distinct.
    assert_eq!((batch.frames, batch.frame_index.clone()), (3, vec![0, 1, 2, 2]));
    assert_eq!(&batch.images[8 * 6 * 3..2 * 8 * 6 * 3], cache.image(7));
    assert_eq!(batch.observation_pad, vec![true, false, true, false]);
    // Episode 0 has 5 frames: actions at 0, 3 and 6 → the last is padding.
    assert_eq!(batch.action_pad, vec![false, false, true, false, false, true]);
    assert!((batch.actions[2 * 21] - cache.actions[11 * 21]).abs() < 1e-12);
    // A strip of windows 3 frames apart shares all but one observation per window.
    let strip = cache.strip(1, 6, 3, 3);
    assert_eq!(strip, vec![(1, 0), (1, 3), (1, 6)], "moved back to fit the 7-frame episode");
    cache.fill_batch(&spec, &strip, &mut batch);
    assert_eq!((batch.frames, batch.frame_index.clone()), (3, vec![0, 0, 0, 1, 1, 2]));
    assert_eq!(cache.strip(0, 1, 4, 3), vec![(0, 0), (0, 3), (0, 4), (0, 4)], "longer than the episode");
    let mut sampler = Sampler::new(&cache, 3);
    let mut seen: Vec<(usize, usize)> = (0..3).flat_map(|_| sampler.next_batch(4)).collect();
    seen.sort();
    assert_eq!(seen, cache.anchors(), "one pass of 12 anchors in 3 batches of 4");
    let again: Vec<_> = {
        let mut s = Sampler::new(&cache, 3);
        s.next_batch(5)
    };
    assert_eq!(
        again,
        {
            let mut s = Sampler::new(&cache, 3);
            s.next_batch(5)
        },
        "seeded"
    );
}

#[test]
fn v2_1_round_trip_and_append() {
    let root = tempdir("v21");
    let spec21 = DatasetSpec { format: DatasetFormat::V2_1, ..spec() };
    for _ in 0..2 {
        let mut w = DatasetWriter::open_or_create(&root, spec21.clone()).unwrap();
        let e = w.episodes().len();
        for i in 0..4 {
            w.add_frame(frame(e, i)).unwrap();
        }
        w.finish_episode("thread the needle", None).unwrap();
    }
    assert!(root.join("data/chunk-000/episode_000001.parquet").is_file());
    for f in ["episodes.jsonl", "tasks.jsonl", "episodes_stats.jsonl"] {
        assert!(root.join("meta").join(f).is_file(), "{f}");
    }
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["codebase_version"], "v2.1");
    assert_eq!(info["data_path"], "data/chunk-{episode_chunk:03d}/episode_{episode_index:06d}.parquet");
    let d = Dataset::open(&root).unwrap();
    assert_eq!(d.spec(), spec21);
    assert_eq!((d.episodes.len(), d.total_frames()), (2, 8));
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    assert_eq!(d.read_frames(1).unwrap()[3], frame(1, 3));
    assert!((d.episodes[1].stats["observation.state"].mean[0] - 1.015).abs() < 1e-6);
    assert_eq!(d.episodes[0].stats["observation.images.zed_cam_left"].mean.len(), 3);
    // A v3.0 writer does not append to a v2.1 dataset.
    assert!(matches!(DatasetWriter::open_or_create(&root, spec()), Err(DatasetError::Mismatch { .. })));
}

#[test]
fn video_features_round_trip_through_ffmpeg() {
    let root = tempdir("video");
    let spec = DatasetSpec { video: true, image_size: (64, 64), ..spec() };
    let mut w = DatasetWriter::open_or_create(&root, spec.clone()).unwrap();
    let flat = |v: u8| Image { width: 64, height: 64, rgb: vec![v; 64 * 64 * 3] };
    for e in 0..2 {
        for i in 0..6 {
            let mut f = frame(e, i);
            f.images.insert(Camera::ZedLeft, flat((20 * i + 100 * e) as u8));
            w.add_frame(f).unwrap();
        }
        w.finish_episode("thread the needle", None).unwrap();
    }
    assert!(root.join("videos/observation.images.zed_cam_left/chunk-000/file-001.mp4").is_file());
    let d = Dataset::open(&root).unwrap();
    assert_eq!(d.spec(), spec);
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    let frames = d.read_frames(1).unwrap();
    assert_eq!(frames.len(), 6);
    for (i, f) in frames.iter().enumerate() {
        let got = f.images[&Camera::ZedLeft].pixel(32, 24)[1] as i32;
        let want = (20 * i + 100) as i32;
        assert!((got - want).abs() <= 4, "frame {i}: grey {got}, wrote {want} (lossy AV1, but close)");
    }
    // One frame alone, decoded from its video: the same as the whole episode's.
    for i in [0, 5] {
        let one = d.read_frame_images(1, i).unwrap();
        assert_eq!(one[&Camera::ZedLeft], frames[i].images[&Camera::ZedLeft], "frame {i} alone");
    }
    assert!(d.read_frame_images(1, 6).is_err(), "episode 1 has 6 frames");
    // PNG bytes are not in the parquet, the video carries them.
    let size: u64 = std::fs::metadata(root.join("data/chunk-000/file-001.parquet")).unwrap().len();
    assert!(size < 40_000, "{size}");
    let tiny = DatasetSpec { image_size: (64, 48), ..spec.clone() };
    let err = DatasetWriter::open_or_create(&tempdir("video-tiny"), tiny).err().unwrap().to_string();
    assert!(err.contains("at least 64x64"), "{err}");
    let v21 = DatasetSpec { format: DatasetFormat::V2_1, ..spec };
    let err = DatasetWriter::open_or_create(&tempdir("video21"), v21).err().unwrap().to_string();
    assert!(err.contains("video features are written for v3.0 only"), "{err}");
}

#[test]
fn a_dataset_without_gaze_caches_and_batches_none() {
    use fovea_data::windows::{Batch, FrameCache, WindowSpec};
    let root = tempdir("no-gaze");
    write(&root, &[5]);
    // A dataset recorded without an eye tracker has no left_eye feature.
    let info_path = root.join("meta/info.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    info["features"].as_object_mut().unwrap().remove("left_eye");
    std::fs::write(&info_path, info.to_string()).unwrap();
    let d = Dataset::open(&root).unwrap();
    let cache_dir = tempdir("no-gaze-cache");
    let (built, loaded) = FrameCache::load_or_build(&d, Camera::ZedLeft, (8, 6), &cache_dir).unwrap();
    assert!(!loaded && built.gaze.is_none(), "no zeros stand in for the gaze");
    let (again, loaded) = FrameCache::load_or_build(&d, Camera::ZedLeft, (8, 6), &cache_dir).unwrap();
    assert!(loaded && again.gaze.is_none());
    assert_eq!((again.images, again.states), (built.images.clone(), built.states.clone()));
    let spec = WindowSpec { history: 2, history_stride: 3, chunk: 3, action_stride: 3, action_offset: 0 };
    let mut batch = Batch::default();
    built.fill_batch(&spec, &[(0, 4)], &mut batch);
    assert!(batch.gaze.is_empty() && batch.states.len() == 2 * 21, "{}", batch.gaze.len());
    // A feature the frames do not match: the dataset, the episode, the frame and the key.
    let state = &mut info["features"]["observation.environment_state"];
    state["names"].as_array_mut().unwrap().push("extra".into());
    state["shape"] = serde_json::json!([15]);
    std::fs::write(&info_path, info.to_string()).unwrap();
    let err =
        FrameCache::build(&Dataset::open(&root).unwrap(), Camera::ZedLeft, (8, 6)).unwrap_err().to_string();
    assert!(
        err.contains(&format!(
            "{}: episode 0 frame 0: observation.environment_state has 14 values",
            root.display()
        )) && err.contains("say 15 values"),
        "{err}"
    );
}

#[test]
fn frame_cache_is_saved_and_reloaded_until_the_dataset_changes() {
    use fovea_data::windows::FrameCache;
    let root = tempdir("cachefile");
    let cache_dir = tempdir("cachefile-store");
    write(&root, &[3, 2]);
    let d = Dataset::open(&root).unwrap();
    let (built, loaded) = FrameCache::load_or_build(&d, Camera::ZedLeft, (8, 6), &cache_dir).unwrap();
    assert!(!loaded);
    let (again, loaded) = FrameCache::load_or_build(&d, Camera::ZedLeft, (8, 6), &cache_dir).unwrap();
    assert!(loaded, "the second run reads the saved cache");
    assert_eq!(
        (again.images, again.states, again.actions, again.gaze, again.episodes),
        (built.images, built.states, built.actions, built.gaze, built.episodes)
    );
    // Appending an episode changes the dataset, so the cache is rebuilt.
    write(&root, &[4]);
    let d = Dataset::open(&root).unwrap();
    let (grown, loaded) = FrameCache::load_or_build(&d, Camera::ZedLeft, (8, 6), &cache_dir).unwrap();
    assert!(!loaded && grown.len() == 9);
    // A damaged cache file is rebuilt, not trusted.
    let file = cache_dir.join(FrameCache::cache_key(&d, Camera::ZedLeft, (8, 6)));
    std::fs::write(&file, b"FOVEA-FRAME-CACHE 1\n8 6 9 0:9\nshort").unwrap();
    let (fixed, loaded) = FrameCache::load_or_build(&d, Camera::ZedLeft, (8, 6), &cache_dir).unwrap();
    assert!(!loaded && fixed.len() == 9);
}

#[test]
fn a_commit_interrupted_before_info_json_is_rolled_back_completely() {
    let root = tempdir("rollback");
    write(&root, &[3]);
    let committed_info = std::fs::read(root.join("meta/info.json")).unwrap();
    // The next episode brings a new task; the run "dies" just before info.json is replaced.
    let mut w = DatasetWriter::open_or_create(&root, spec()).unwrap();
    for i in 0..2 {
        w.add_frame(frame(1, i)).unwrap();
    }
    w.finish_episode("a second task", Some(9)).unwrap();
    std::fs::write(root.join("meta/info.json"), &committed_info).unwrap();

    let d = Dataset::open(&root).unwrap();
    assert_eq!((d.episodes.len(), d.tasks.len()), (1, 1), "only what info.json committed counts");
    assert!(d.validate().iter().any(|p| p.contains("file-001.parquet")), "{:?}", d.validate());
    // Reopening rewrites the episode table, tasks and stats from the committed episodes.
    let w = DatasetWriter::open_or_create(&root, spec()).unwrap();
    assert_eq!(w.episodes().len(), 1);
    let d = Dataset::open(&root).unwrap();
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    let stats: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(root.join("meta/stats.json")).unwrap()).unwrap();
    assert_eq!(stats["observation.state"]["count"][0], 3);
}

#[test]
fn camera_order_does_not_matter_and_seeds_are_kept() {
    let root = tempdir("order");
    let two = |cams: Vec<Camera>| DatasetSpec { cameras: cams, ..spec() };
    let with_both = |e: usize, i: usize| {
        let mut f = frame(e, i);
        f.images.insert(Camera::Overhead, f.images[&Camera::ZedLeft].clone());
        f
    };
    for (k, cams) in [vec![Camera::Overhead, Camera::ZedLeft], vec![Camera::ZedLeft, Camera::Overhead]]
        .into_iter()
        .enumerate()
    {
        let mut w = DatasetWriter::open_or_create(&root, two(cams)).unwrap();
        w.add_frame(with_both(k, 0)).unwrap();
        w.finish_episode("thread the needle", Some(40 + k as u64)).unwrap();
    }
    let d = Dataset::open(&root).unwrap();
    assert_eq!(d.spec().cameras, vec![Camera::ZedLeft, Camera::Overhead]);
    assert_eq!(d.episodes.iter().map(|e| e.seed).collect::<Vec<_>>(), vec![Some(40), Some(41)]);
}

/// The `.spool-*` files of the dataset's data folder.
fn spools(root: &std::path::Path) -> Vec<String> {
    std::fs::read_dir(root.join("data"))
        .map(|entries| {
            entries
                .flatten()
                .map(|e| e.file_name().to_string_lossy().to_string())
                .filter(|n| n.starts_with(".spool-"))
                .collect()
        })
        .unwrap_or_default()
}

#[test]
fn frames_stream_out_of_memory_and_a_long_episode_spans_row_groups() {
    let root = tempdir("stream");
    // Row groups of about 1 kB of images (a few 8×6 PNGs): the commit writes many.
    let mut w = DatasetWriter::open_or_create(&root, spec()).unwrap().with_row_group_image_bytes(1000);
    // Images go to a spool file as they arrive; a discarded episode takes it away.
    for i in 0..10 {
        w.add_frame(frame(0, i)).unwrap();
    }
    assert_eq!(w.pending_frames(), 10);
    let spooled = spools(&root);
    assert_eq!(spooled.len(), 1, "{spooled:?}");
    w.discard_episode();
    assert!(spools(&root).is_empty(), "a discarded episode leaves no spool");
    assert_eq!(w.pending_frames(), 0);

    // 150 frames, gaze set after the fact.
    for i in 0..150 {
        w.add_frame(frame(0, i)).unwrap();
    }
    w.set_pending_vector(149, "left_eye", &[0.25, -0.5]).unwrap();
    assert!(w.set_pending_vector(150, "left_eye", &[0.0, 0.0]).is_err(), "no frame 150");
    assert!(w.set_pending_vector(3, "left_eye", &[0.0]).is_err(), "two values");
    assert!(w.set_pending_vector(3, "gaze", &[0.0, 0.0]).is_err(), "no such feature");
    w.finish_episode("thread the needle", Some(4)).unwrap();
    assert!(spools(&root).is_empty(), "a committed episode's spool is removed");
    let d = Dataset::open(&root).unwrap();
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    let frames = d.read_frames(0).unwrap();
    assert_eq!(frames.len(), 150);
    for i in [0, 63, 64, 127, 128, 148] {
        assert_eq!(frames[i], frame(0, i), "frame {i} across the row groups");
    }
    assert_eq!(frames[149].vectors["left_eye"], vec![0.25, -0.5]);
    assert_eq!(frames[149].images, frame(0, 149).images);
    // The vectors alone, and one frame's images alone, as a viewer reads them.
    let vectors = d.read_vectors(0).unwrap();
    assert_eq!(vectors.len(), 150);
    assert!(vectors.iter().all(|f| f.images.is_empty()), "no image decoded");
    assert_eq!(vectors[77].vectors, frames[77].vectors);
    for i in [0, 77, 149] {
        assert_eq!(d.read_frame_images(0, i).unwrap(), frames[i].images, "frame {i} alone");
    }
    let groups = parquet::file::reader::FileReader::metadata(
        &parquet::file::serialized_reader::SerializedFileReader::new(
            std::fs::File::open(root.join("data/chunk-000/file-000.parquet")).unwrap(),
        )
        .unwrap(),
    )
    .num_row_groups();
    assert!(groups > 10, "written a few rows at a time: {groups} row groups");
    // Image statistics accumulated while streaming equal the ones of the whole episode.
    let s = &d.episodes[0].stats["observation.images.zed_cam_left"];
    assert_eq!(s.count, 150 * 2 * 2, "every 4th pixel of an 8×6 image: 2×2 samples a frame");
    let _ = std::fs::remove_dir_all(&root);
}
