//! Scripted collection end to end through the CLI: a dataset that validates, crash safety
//! under `kill -9`, and compatibility with Python LeRobot 0.6.1 in both directions.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn fovea(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fovea")).args(args).output().expect("run fovea")
}

fn ok(o: &Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    text
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-collect-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn collect_args<'a>(out: &'a str, episodes: &'a str) -> Vec<&'a str> {
    vec![
        "collect",
        "scripted",
        "--episodes",
        episodes,
        "--out",
        out,
        "--cameras",
        "zed_cam_left",
        "--width",
        "64",
        "--height",
        "48",
    ]
}

/// The set-up's venv (scripts/setup.sh installs lerobot[dataset]==0.6.1 there).
fn python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.deps/venv/bin/python")
}

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python").join(name)
}

#[test]
fn scripted_collection_writes_a_valid_dataset_that_lerobot_loads() {
    let dir = tempdir("lerobot");
    let root = dir.join("ds");
    let text = ok(&fovea(&collect_args(root.to_str().unwrap(), "2")));
    assert!(text.contains("expert success 2/2"), "{text}");
    assert!(ok(&fovea(&["dataset", "validate", root.to_str().unwrap()])).contains("valid (2 episodes"));
    let info = ok(&fovea(&["dataset", "info", root.to_str().unwrap()]));
    assert!(info.contains("LeRobot v3.0") && info.contains("left_eye"), "{info}");
    // Appending continues with the next seeds.
    ok(&fovea(&collect_args(root.to_str().unwrap(), "1")));
    let seeds: Vec<Option<u64>> =
        fovea_data::reader::Dataset::open(&root).unwrap().episodes.iter().map(|e| e.seed).collect();
    assert_eq!(seeds, vec![Some(0), Some(1), Some(2)]);
    let strip = dir.join("ep0.png");
    ok(&fovea(&[
        "dataset",
        "show",
        root.to_str().unwrap(),
        "--episode",
        "2",
        "--out",
        strip.to_str().unwrap(),
    ]));
    assert!(std::fs::metadata(&strip).unwrap().len() > 1000);

    let out = Command::new(python())
        .arg(script("lerobot_reads_fovea.py"))
        .arg(&root)
        .arg("3")
        .output()
        .expect("the set-up's Python venv (run scripts/setup.sh)");
    ok(&out);
}

#[test]
fn a_task_with_several_prompts_records_each_episodes_prompt() {
    let dir = tempdir("color-cubes");
    let root = dir.join("ds");
    let mut args = collect_args(root.to_str().unwrap(), "4");
    args.extend(["--task", "color-cubes"]);
    assert!(ok(&fovea(&args)).contains("expert success"));
    assert!(ok(&fovea(&["dataset", "validate", root.to_str().unwrap()])).contains("valid (4 episodes"));
    let ds = fovea_data::reader::Dataset::open(&root).unwrap();
    let prompts: Vec<String> = ds
        .episodes
        .iter()
        .map(|e| {
            assert_eq!(e.tasks.len(), 1);
            assert_eq!(
                e.tasks[0],
                fovea_sim::Task::COLOR_CUBES.prompt(e.seed.unwrap()),
                "episode {}",
                e.episode_index
            );
            e.tasks[0].clone()
        })
        .collect();
    assert!(prompts.iter().any(|p| *p != prompts[0]), "seeds 0.. draw more than one prompt: {prompts:?}");
    // Python LeRobot reads the 21-D environment state and each episode's own task.
    ok(&Command::new(python())
        .arg(script("lerobot_reads_fovea.py"))
        .arg(&root)
        .args(["4", "21", &prompts.join("|")])
        .output()
        .expect("python"));
}

#[test]
fn v2_1_datasets_pass_lerobots_own_converter() {
    let dir = tempdir("v21");
    let root = dir.join("ds");
    let out = root.to_str().unwrap();
    let mut args = collect_args(out, "2");
    args.extend(["--format", "v2.1"]);
    ok(&fovea(&args));
    assert!(ok(&fovea(&["dataset", "validate", out])).contains("valid (2 episodes"));
    ok(&Command::new(python())
        .arg(script("lerobot_converts_v21.py"))
        .arg(&root)
        .arg("2")
        .output()
        .expect("python"));
    // The converted dataset (LeRobot packs episodes into one file) reads back in fovea too.
    assert!(ok(&fovea(&["dataset", "validate", out])).contains("valid (2 episodes"));
}

#[test]
fn video_datasets_load_in_lerobot() {
    let dir = tempdir("video");
    let root = dir.join("ds");
    let out = root.to_str().unwrap();
    let args = [
        "collect",
        "scripted",
        "--episodes",
        "1",
        "--out",
        out,
        "--cameras",
        "zed_cam_left",
        "--width",
        "96",
        "--height",
        "64",
        "--video",
    ];
    ok(&fovea(&args));
    assert!(ok(&fovea(&["dataset", "validate", out])).contains("valid (1 episodes"));
    let out = Command::new(python())
        .arg(script("lerobot_reads_video.py"))
        .arg(&root)
        .args(["1", "64", "96"])
        .output()
        .expect("python");
    ok(&out);
    // A second part (seed 1) merged in: the videos are copied under the new episode's files.
    let second = dir.join("second");
    let mut part = args.to_vec();
    part[3] = "2";
    part[5] = second.to_str().unwrap();
    part.extend(["--shard", "2/2"]);
    ok(&fovea(&part));
    let merged = dir.join("merged");
    ok(&fovea(&[
        "dataset",
        "merge",
        merged.to_str().unwrap(),
        root.to_str().unwrap(),
        second.to_str().unwrap(),
    ]));
    ok(&Command::new(python())
        .arg(script("lerobot_reads_video.py"))
        .arg(&merged)
        .args(["2", "64", "96"])
        .output()
        .expect("python"));
}

#[test]
fn fovea_reads_a_dataset_written_by_lerobot() {
    let dir = tempdir("written");
    let root = dir.join("lerobot_ds");
    ok(&Command::new(python()).arg(script("lerobot_writes.py")).arg(&root).output().expect("python"));
    let text = ok(&fovea(&["dataset", "validate", root.to_str().unwrap()]));
    assert!(text.contains("valid (2 episodes, 10 frames)"), "{text}");
    let info = ok(&fovea(&["dataset", "info", root.to_str().unwrap()]));
    assert!(info.contains("zed_cam_left at 64x48") && info.contains("thread the needle"), "{info}");
    let strip = dir.join("strip.png");
    ok(&fovea(&[
        "dataset",
        "show",
        root.to_str().unwrap(),
        "--episode",
        "1",
        "--frames",
        "4",
        "--out",
        strip.to_str().unwrap(),
    ]));
    // The training cache reads LeRobot's packed data file once for both episodes.
    let text = ok(&fovea(&[
        "dataset",
        "bench-loader",
        root.to_str().unwrap(),
        "--batch",
        "4",
        "--batches",
        "2",
        "--no-cache-file",
    ]));
    assert!(text.contains("cache: 10 frames of zed_cam_left decoded"), "{text}");
}

#[test]
fn a_killed_collection_leaves_whole_episodes_only() {
    let dir = tempdir("kill");
    let root = dir.join("ds");
    let mut child = Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(collect_args(root.to_str().unwrap(), "50"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Wait until at least one episode is committed, then kill mid-way through the next.
    let start = Instant::now();
    let committed = || {
        std::fs::read_to_string(root.join("meta/info.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["total_episodes"].as_u64())
            .unwrap_or(0)
    };
    while committed() < 1 {
        assert!(start.elapsed() < Duration::from_secs(120), "no episode committed in 120 s");
        std::thread::sleep(Duration::from_millis(100));
    }
    std::thread::sleep(Duration::from_millis(1500));
    // SIGKILL: no destructor, no flush.
    child.kill().unwrap();
    child.wait().unwrap();
    let text = ok(&fovea(&["dataset", "validate", root.to_str().unwrap()]));
    assert!(text.contains("valid ("), "{text}");
    // The dataset can be appended to after the crash.
    ok(&fovea(&collect_args(root.to_str().unwrap(), "1")));
    assert!(ok(&fovea(&["dataset", "validate", root.to_str().unwrap()])).contains("valid ("));
}

#[test]
fn sharded_collections_merge_into_the_unsharded_dataset() {
    let dir = tempdir("shards");
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    let (whole, one, two, merged) = (path("whole"), path("one"), path("two"), path("merged"));
    ok(&fovea(&collect_args(&whole, "3")));
    for (part, out) in [("1/2", &one), ("2/2", &two)] {
        let mut args = collect_args(out, "3");
        args.extend(["--shard", part]);
        ok(&fovea(&args));
    }
    let seeds = |root: &str| -> Vec<Option<u64>> {
        fovea_data::reader::Dataset::open(Path::new(root)).unwrap().episodes.iter().map(|e| e.seed).collect()
    };
    assert_eq!((seeds(&one), seeds(&two)), (vec![Some(0), Some(2)], vec![Some(1)]));
    let text = ok(&fovea(&["dataset", "merge", &merged, &two, &one]));
    assert!(text.contains("3 episodes"), "{text}");
    assert_eq!(seeds(&merged), seeds(&whole), "episodes ordered by seed");
    // The same frames and, aggregated exactly, the same statistics as one collection.
    let (m, w) = (
        fovea_data::reader::Dataset::open(Path::new(&merged)).unwrap(),
        fovea_data::reader::Dataset::open(Path::new(&whole)).unwrap(),
    );
    for e in 0..3 {
        let (fm, fw) = (m.read_frames(e).unwrap(), w.read_frames(e).unwrap());
        assert_eq!(fm.len(), fw.len());
        for (a, b) in fm.iter().zip(&fw) {
            assert_eq!(a.vectors, b.vectors, "episode {e}");
            assert_eq!(a.images, b.images, "episode {e}");
        }
    }
    let read = |root: &str, f: &str| std::fs::read_to_string(Path::new(root).join(f)).unwrap();
    assert_eq!(read(&merged, "meta/stats.json"), read(&whole, "meta/stats.json"));
    assert!(ok(&fovea(&["dataset", "validate", &merged])).contains("valid (3 episodes"));
    ok(&Command::new(python())
        .arg(script("lerobot_reads_fovea.py"))
        .arg(&merged)
        .arg("3")
        .output()
        .expect("python"));
    // Refused: an existing output, seeds recorded twice.
    let again = fovea(&["dataset", "merge", &merged, &one]);
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("new folder"));
    let twice = fovea(&["dataset", "merge", &path("twice"), &one, &whole]);
    assert!(!twice.status.success() && String::from_utf8_lossy(&twice.stderr).contains("disjoint seeds"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_full_disk_mid_collection_keeps_the_completed_episodes_and_no_temporary_files() {
    // A 2 MiB tmpfs holds two 64×48 episodes (~0.75 MiB each) and not a third.
    let dir = tempdir("full");
    let small = dir.join("small");
    std::fs::create_dir_all(&small).unwrap();
    let mounted = Command::new("mount").args(["-t", "tmpfs", "-o", "size=2m", "tmpfs"]).arg(&small).output();
    match &mounted {
        Ok(o) if o.status.success() => {}
        other => {
            eprintln!("skipped: mounting a small tmpfs is not allowed here ({other:?})");
            return;
        }
    }
    struct Unmount(PathBuf);
    impl Drop for Unmount {
        fn drop(&mut self) {
            let _ = Command::new("umount").arg(&self.0).status();
        }
    }
    let _unmount = Unmount(small.clone());
    let root = small.join("ds");
    let out = fovea(&collect_args(root.to_str().unwrap(), "10"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "a full disk must fail the command");
    assert!(stderr.contains("No space left") && stderr.contains("MiB free"), "{stderr}");
    let d = fovea_data::reader::Dataset::open(&root).unwrap();
    assert!((1..10).contains(&d.episodes.len()), "{} episodes kept", d.episodes.len());
    assert!(d.validate().is_empty(), "{:?}", d.validate());
    let mut stack = vec![root.clone()];
    while let Some(p) = stack.pop() {
        for e in std::fs::read_dir(&p).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            assert!(!name.contains(".tmp"), "temporary file left: {}", e.path().display());
            if e.path().is_dir() {
                stack.push(e.path());
            }
        }
    }
}
