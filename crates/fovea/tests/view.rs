//! `fovea view` in headless Chromium: a dataset's frame and each eye's gaze dot drawn where the
//! data says, the replayed reward stages; an evaluation folder's tables and media. Needs the
//! system Chromium and the npm package playwright-core, both installed by scripts/setup.sh.

mod common;

use common::{drive_page, spawn_listening};
use fovea_data::reader::Dataset;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdout, Command, Output};

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-cli-view-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn fovea(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fovea")).args(args).env("OMP_NUM_THREADS", "1").output().unwrap()
}

fn ok(o: Output) {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

/// The viewer, killed when the test ends; its stdout stays open (a closed pipe would end it at
/// its next line).
struct Viewer(Child, String, #[allow(dead_code)] std::io::Lines<std::io::BufReader<ChildStdout>>);

impl Drop for Viewer {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn view(path: &Path) -> Viewer {
    let (child, addr, lines) =
        spawn_listening(&["view".as_ref(), "--port".as_ref(), "0".as_ref(), path.as_os_str()]);
    Viewer(child, format!("http://{addr}/"), lines)
}

/// What web/tests/view.mjs saw.
fn browse(url: &str, args: &[&str]) -> serde_json::Value {
    let args: Vec<String> = std::iter::once(url).chain(args.iter().copied()).map(String::from).collect();
    let seen = drive_page("view.mjs", &args);
    assert!(seen["errors"].as_array().unwrap().is_empty(), "page errors: {seen}");
    seen
}

#[test]
fn a_dataset_episode_is_drawn_with_each_eyes_gaze_where_the_data_says() {
    let dir = tempdir("dataset");
    let data = dir.join("data");
    ok(fovea(&[
        "collect",
        "scripted",
        "--episodes",
        "1",
        "--out",
        data.to_str().unwrap(),
        "--cameras",
        "zed_cam_left,zed_cam_right",
        "--width",
        "64",
        "--height",
        "48",
    ]));
    let dataset = Dataset::open(&data).unwrap();
    let frames = dataset.read_frames(0).unwrap();
    let f = 40;
    let viewer = view(&data);
    let seen = browse(&viewer.1, &["dataset", "0", &f.to_string()]);
    assert_eq!((seen["episode"].as_u64(), seen["frame"].as_u64()), (Some(0), Some(f as u64)));
    assert_eq!(seen["length"].as_u64(), Some(frames.len() as u64));
    for (eye, camera, rgb) in
        [("left_eye", "zed_cam_left", [0, 255, 0]), ("right_eye", "zed_cam_right", [255, 0, 255])]
    {
        let g = &frames[f].vectors[eye];
        let dot = &seen["dots"][eye];
        assert_eq!(dot["camera"], camera);
        let (px, py) = (dot["px"].as_f64().unwrap(), dot["py"].as_f64().unwrap());
        // x right, y down, −1 the left (top) edge: pixel = (g + 1) / 2 · size.
        assert!((px - (g[0] as f64 + 1.0) / 2.0 * 64.0).abs() < 1e-3, "{eye} x: {px} for {g:?}");
        assert!((py - (g[1] as f64 + 1.0) / 2.0 * 48.0).abs() < 1e-3, "{eye} y: {py} for {g:?}");
        assert_eq!(seen["atDots"][eye], serde_json::json!(rgb), "{eye}'s dot is drawn at its point");
    }
    // The frame itself, pixel for pixel, at the corners (where no dot is).
    for camera in ["zed_cam_left", "zed_cam_right"] {
        let image = &frames[f].images[&camera.parse().unwrap()];
        for corner in seen["corners"][camera].as_array().unwrap() {
            let (x, y) = (corner["x"].as_u64().unwrap() as usize, corner["y"].as_u64().unwrap() as usize);
            let i = (y * image.width as usize + x) * 3;
            let near_dot = ["left_eye", "right_eye"].iter().any(|e| {
                let d = &seen["dots"][e];
                d["camera"] == camera
                    && (d["px"].as_f64().unwrap() - x as f64).abs() < 5.0
                    && (d["py"].as_f64().unwrap() - y as f64).abs() < 5.0
            });
            if !near_dot {
                assert_eq!(corner["rgb"], serde_json::json!(image.rgb[i..i + 3]), "{camera} at ({x}, {y})");
            }
        }
    }
    // Reward stages replayed for every frame: the kept demonstration is seen threaded (its
    // success comes with the step after the last recorded frame; fovea-view's unit test).
    let stages: Vec<u64> = seen["stages"].as_array().unwrap().iter().map(|s| s.as_u64().unwrap()).collect();
    assert_eq!(stages.len(), frames.len());
    assert_eq!(stages[0], 0);
    assert!(stages.iter().max() >= Some(&4), "{stages:?}");
    assert!(seen["plots"].as_u64().unwrap() >= 4, "state, action and both eyes' curves");
    drop(viewer);

    // An evaluation folder: the table and an episode's media.
    let eval = dir.join("eval");
    ok(fovea(&[
        "eval",
        "--expert",
        "--out",
        eval.to_str().unwrap(),
        "--task-variants",
        "in-distribution,distractors",
        "--episodes",
        "1",
        "--envs",
        "1",
        "--max-steps",
        "8",
        "--media",
        "1",
    ]));
    let viewer = view(&eval);
    let seen = browse(&viewer.1, &["evaluation"]);
    assert_eq!(seen["rows"], 2, "{seen}");
    let aggregates = seen["aggregates"].as_array().unwrap();
    assert_eq!(aggregates.len(), 2);
    assert_eq!(aggregates[0][0], "in-distribution");
    assert_eq!(aggregates[0][1], "0/1", "8 steps do not thread the needle: {seen}");
    assert!(!seen["media_shown"].as_array().unwrap().is_empty(), "a click shows the episode's media: {seen}");
    assert_eq!(seen["media_status"], 200);
    assert_eq!(seen["media_type"], "image/png");

    // Not a dataset or evaluation: refused with what to name.
    let out = fovea(&["view", "--port", "0", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("fovea collect"));
    let _ = std::fs::remove_dir_all(&dir);
}
