//! `fovea teleop serve` driven by clients no one here wrote: headless Chromium opens the
//! desktop page, receives frames, the mouse rests on a known point of the left image, the
//! operator engages and saves; and aiortc plays the headset app on the WebRTC link. The
//! dataset's gaze must be that point. Needs the system Chromium, the npm package
//! playwright-core and aiortc, all installed by scripts/setup.sh.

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
    let eyes = (&["left_eye", "right_eye"][..], 0.01);
    let frames =
        the_saved_episode_looked_at(&mut server, &out, &seen, (fx, fy), eyes, ["fovea-web/desktop", "mouse"]);
    assert!(frames.len() >= 25, "{} frames", frames.len());
    // The right hand was nudged forward (+y in the world): its TCP moved.
    let y = |f: &fovea_data::format::Frame| f.vectors["right_arm_pose"][7];
    let moved = y(frames.last().unwrap()) - y(&frames[0]);
    assert!(moved > 0.005, "right TCP moved {moved} m along y");
}

/// An address of this host that is not loopback (WebRTC stacks offer no loopback candidates):
/// the one its routing picks (a connected UDP socket; nothing is sent).
fn non_loopback_address() -> std::net::IpAddr {
    let ip = fovea_teleop::webrtc::signal::local_ip_towards(([198, 51, 100, 1], 9).into())
        .expect("a route to a non-local address (this test needs a network interface)");
    assert!(!ip.is_loopback() && !ip.is_unspecified(), "no non-loopback address for the WebRTC test: {ip}");
    ip
}

/// `fovea teleop serve --transport webrtc` on the host's non-loopback address (token `t`),
/// stopping after one saved episode (failures kept): the server, its address, its dataset
/// folder and the rest of its stdout (kept open).
fn webrtc_server(name: &str) -> (Server, String, PathBuf, impl Sized) {
    let out = tempdir(name);
    let host = non_loopback_address().to_string();
    let args = ["teleop", "serve", "--transport", "webrtc", "--host", &host, "--token", "t", "--port", "0"];
    let args = [&args[..], &["--keep-failed", "--episodes", "1", "--out"]].concat();
    let args: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_ref()).chain([out.as_os_str()]).collect();
    let (child, addr, stdout) = spawn_listening(&args);
    (Server(child), addr, out, stdout)
}

/// The server stops after the client's saved episode (`seen["saved"]`), and the dataset holds
/// it: valid, its frames' gaze at `point` of the image (within `tolerance`, in the datasets'
/// −1..1 convention) for each of `eyes`, its teleop record naming the client and gaze source.
fn the_saved_episode_looked_at(
    server: &mut Server,
    out: &std::path::Path,
    seen: &serde_json::Value,
    point: (f64, f64),
    (eyes, tolerance): (&[&str], f32),
    record: [&str; 2],
) -> Vec<fovea_data::format::Frame> {
    let status = server.0.wait().unwrap();
    assert!(status.success(), "the server should stop after one saved episode");
    let dataset = Dataset::open(out).unwrap();
    assert!(dataset.validate().is_empty(), "{:?}", dataset.validate());
    assert_eq!(dataset.episodes.len(), 1);
    let frames = dataset.read_frames(0).unwrap();
    assert_eq!(seen["saved"]["frames"].as_u64().unwrap() as usize, frames.len());
    // The point (fx, fy) of the image is (2 fx − 1, 2 fy − 1) in the datasets' convention.
    let expected = [2.0 * point.0 as f32 - 1.0, 2.0 * point.1 as f32 - 1.0];
    for (i, f) in frames.iter().enumerate() {
        for eye in eyes {
            let g = &f.vectors[*eye];
            assert!(
                (g[0] - expected[0]).abs() < tolerance && (g[1] - expected[1]).abs() < tolerance,
                "frame {i} {eye} {g:?}, expected {expected:?}"
            );
        }
    }
    let teleop = std::fs::read_to_string(out.join("meta/teleop_episodes.jsonl")).unwrap();
    let [client, gaze_source] = record;
    assert!(
        teleop.contains(&format!("\"client\":\"{client}\""))
            && teleop.contains(&format!("\"gaze_source\":\"{gaze_source}\"")),
        "{teleop}"
    );
    frames
}

#[test]
fn the_headsets_webrtc_link_carries_an_episode_to_aiortc_and_back() {
    // aiortc (PyPI, installed by scripts/setup.sh) plays the headset app: it answers fovea's
    // offer, reads each frame's id from its trailer, decodes the VP8 without it, and sends the
    // app's JSON at 20 Hz with the gaze on a fixed point of each image — after five bad messages.
    let python = common::repo().join(".deps/venv-aiortc/bin/python");
    assert!(python.exists(), "{} is missing: run scripts/setup.sh", python.display());
    let (mut server, addr, out, _stdout) = webrtc_server("webrtc");
    let (fx, fy) = (0.25, 0.75);
    let peer = std::process::Command::new(&python)
        .arg(common::repo().join("crates/fovea/tests/python/webrtc_headset.py"))
        .args([format!("http://{addr}"), "--token".into(), "t".into(), "--record-s".into(), "3".into()])
        .args(["--gaze".to_string(), fx.to_string(), fy.to_string(), "--save".into(), "--malformed".into()])
        .output()
        .expect("run the aiortc peer");
    let report = String::from_utf8_lossy(&peer.stdout);
    assert!(
        peer.status.success(),
        "aiortc peer failed:\n{report}\n{}",
        String::from_utf8_lossy(&peer.stderr)
    );
    let seen: serde_json::Value = serde_json::from_str(report.trim().lines().last().unwrap()).unwrap();
    assert!(seen["errors"].as_array().unwrap().is_empty(), "{seen}");
    // Five bad messages before the episode (not UTF-8, not JSON, a key missing, a trigger out of
    // range, too large): each answered with an error, none applied, the link stays up.
    let rejections: Vec<&str> =
        seen["rejections"].as_array().unwrap().iter().map(|c| c.as_str().unwrap()).collect();
    assert_eq!(rejections, ["malformed", "malformed", "malformed", "malformed", "too_large"], "{seen}");
    assert_eq!(seen["label"], "control");
    // The original's ten feedback keys (fovea's own message rides under "fovea").
    let keys: Vec<&str> =
        seen["original_keys"].as_array().unwrap().iter().map(|k| k.as_str().unwrap()).collect();
    assert_eq!(keys.len(), 10, "{keys:?}");
    assert!(keys.contains(&"headOutOfSync") && keys.contains(&"middleArmRotation"), "{keys:?}");
    for eye in seen["eyes"].as_array().unwrap() {
        assert!(eye["frames"].as_u64().unwrap() >= 25, "{seen}");
        assert_eq!(eye["increasing"], true, "frame ids rise on each eye: {seen}");
        assert!(eye["decoded"].as_u64().unwrap() >= 20, "the frames decode without their trailer: {seen}");
    }
    assert_eq!(seen["first_ids"][0][0], 1, "ids start at 1 (0 is the app's none): {seen}");
    let both = seen["ids_in_both_eyes"].as_u64().unwrap();
    assert!(both + 2 >= seen["eyes"][0]["frames"].as_u64().unwrap(), "each id on both eyes: {seen}");
    assert!(seen["saved"].is_object(), "X saved the episode: {seen}");
    let eyes = (&["left_eye", "right_eye"][..], 0.01);
    the_saved_episode_looked_at(&mut server, &out, &seen, (fx, fy), eyes, ["aiortc-headset", "scripted"]);
}

#[test]
fn the_webrtc_page_in_headless_chromium_reads_the_trailer_and_records_the_mouse_as_gaze() {
    // Chromium's own WebRTC stack: an RTCRtpScriptTransform cuts each frame's id, the video
    // elements decode what is left, the page sends the app's JSON at 20 Hz; its answer carries
    // no candidates, as the app's.
    let (mut server, addr, out, _stdout) = webrtc_server("webrtc-page");
    let (fx, fy) = (0.25, 0.75);
    let url = format!("http://{addr}/webrtc.html?token=t");
    let seen = drive_page("webrtc.mjs", &[url, fx.to_string(), fy.to_string()]);
    assert!(seen["errors"].as_array().unwrap().is_empty(), "{seen}");
    assert_eq!(seen["original_keys"].as_array().unwrap().len(), 10, "{seen}");
    for eye in seen["eyes"].as_array().unwrap() {
        assert_eq!(eye["increasing"], true, "frame ids rise on each eye: {seen}");
        assert!(eye["decoded"].as_u64().unwrap() >= 10, "the video decodes without the trailer: {seen}");
        assert_eq!(eye["first"][0], 1, "{seen}");
    }
    assert!(seen["same_ids"].as_u64().unwrap() + 2 >= seen["eyes"][0]["frames"].as_u64().unwrap(), "{seen}");
    assert!(seen["saved"].is_object(), "{seen}");
    // The page samples the mouse at 20 Hz over a 25 Hz stream: every frame still gets the point
    // (labelled, or interpolated between labelled ones).
    let eyes = (&["left_eye"][..], 0.02);
    the_saved_episode_looked_at(&mut server, &out, &seen, (fx, fy), eyes, ["fovea-web/webrtc", "mouse"]);
}
