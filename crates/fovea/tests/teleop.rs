//! `fovea teleop serve` driven by a real browser: headless Chromium opens the desktop page,
//! receives frames, the mouse rests on a known point of the left image, the operator engages
//! and saves; the dataset's gaze must be that point. Needs the system Chromium and the npm
//! package playwright-core, both installed by scripts/setup.sh.

mod common;

use common::{drive_page, spawn_listening};
use fovea_data::reader::Dataset;
use std::path::PathBuf;
use std::process::Child;

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-cli-teleop-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Kills the server if the test fails before it exits by itself.
struct Server(Child);

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn the_desktop_page_in_headless_chromium_records_the_mouse_as_gaze() {
    let out = tempdir("desktop");
    let args = ["teleop", "serve", "--port", "0", "--keep-failed", "--episodes", "1", "--out"];
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_ref()).chain([out.as_os_str()]).collect();
    let (child, addr, _stdout) = spawn_listening(&args);
    let mut server = Server(child);
    let (fx, fy) = (0.25, 0.75);
    let seen = drive_page("desktop.mjs", &[format!("http://{addr}/"), fx.to_string(), fy.to_string()]);
    assert_eq!(seen["xr_offered"], false, "headless Chromium has no immersive-vr");
    assert!(seen["errors"].as_array().unwrap().is_empty(), "{seen}");
    let status = server.0.wait().unwrap();
    assert!(status.success(), "the server should stop after one saved episode");

    let dataset = Dataset::open(&out).unwrap();
    assert!(dataset.validate().is_empty(), "{:?}", dataset.validate());
    assert_eq!(dataset.episodes.len(), 1);
    let frames = dataset.read_frames(0).unwrap();
    assert!(frames.len() >= 25, "{} frames", frames.len());
    assert_eq!(seen["saved"]["frames"].as_u64().unwrap() as usize, frames.len());
    // The pointer at (0.25, 0.75) of the image is (-0.5, 0.5) in the datasets' convention.
    let expected = [2.0 * fx as f32 - 1.0, 2.0 * fy as f32 - 1.0];
    for (i, f) in frames.iter().enumerate() {
        for eye in ["left_eye", "right_eye"] {
            let g = &f.vectors[eye];
            assert!(
                (g[0] - expected[0]).abs() < 0.01 && (g[1] - expected[1]).abs() < 0.01,
                "frame {i} {eye} {g:?}, expected {expected:?}"
            );
        }
    }
    // The right hand was nudged forward (+y in the world): its TCP moved.
    let y = |f: &fovea_data::lerobot::Frame| f.vectors["right_arm_pose"][7];
    let moved = y(frames.last().unwrap()) - y(&frames[0]);
    assert!(moved > 0.005, "right TCP moved {moved} m along y");
    let teleop = std::fs::read_to_string(out.join("meta/teleop_episodes.jsonl")).unwrap();
    assert!(teleop.contains("\"gaze_source\":\"mouse\""), "{teleop}");
}
