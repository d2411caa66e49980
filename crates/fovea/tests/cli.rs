//! End-to-end tests of the `fovea` binary: determinism across processes and the error messages
//! a user sees.

use std::path::Path;
use std::process::{Command, Output};

fn fovea(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fovea")).args(args).output().expect("run fovea")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn render(dir: &Path, seed: &str) -> Output {
    fovea(&[
        "sim",
        "render",
        "--task",
        "thread-needle",
        "--task-variant",
        "distractors",
        "--seed",
        seed,
        "--cameras",
        "zed_cam_left,overhead_cam",
        "--width",
        "160",
        "--height",
        "120",
        "--out",
        dir.to_str().unwrap(),
    ])
}

#[test]
fn render_is_byte_identical_across_processes() {
    let tmp = tempdir("render");
    let (a, b, c) = (tmp.join("a"), tmp.join("b"), tmp.join("c"));
    for (dir, seed) in [(&a, "7"), (&b, "7"), (&c, "8")] {
        let out = render(dir, seed);
        assert!(out.status.success(), "{}", stderr(&out));
    }
    for file in ["zed_cam_left.png", "overhead_cam.png", "layout.json"] {
        let (fa, fb, fc) = (read(&a.join(file)), read(&b.join(file)), read(&c.join(file)));
        assert_eq!(fa, fb, "{file} differs between two runs with seed 7");
        assert_ne!(fa, fc, "{file} is the same for seeds 7 and 8");
    }
    let layout: serde_json::Value = serde_json::from_slice(&read(&a.join("layout.json"))).unwrap();
    assert_eq!(layout["variant"], "distractors");
    assert_eq!(layout["objects"].as_array().unwrap().len(), 5, "needle, block, 3 distractors");
}

#[test]
fn bad_names_fail_with_the_valid_choices() {
    let tmp = tempdir("bad");
    let out_dir = tmp.to_str().unwrap();
    // Names clap parses itself are usage errors (status 2, as clap's are); the camera list fails
    // in the command (status 1). Both name the valid choices.
    for (flag, value, code, expected) in [
        (
            "--task-variant",
            "distractor",
            2,
            "invalid value 'distractor' for '--task-variant': unknown task variant 'distractor'; known task variants: in-distribution",
        ),
        ("--task", "peg", 2, "unknown task 'peg'; known tasks: thread-needle"),
        ("--cameras", "zed_cam_left,nose_cam", 1, "unknown camera 'nose_cam'"),
        (
            "--visual",
            "ultra",
            2,
            "invalid value 'ultra' for '--visual': invalid configuration: unknown visual profile 'ultra'; use 'cpu'",
        ),
    ] {
        let out = fovea(&["sim", "render", flag, value, "--out", out_dir]);
        assert_eq!(out.status.code(), Some(code), "{flag} {value}");
        assert!(stderr(&out).contains(expected), "{flag} {value}: {}", stderr(&out));
    }
}

#[test]
fn missing_meshes_tell_the_user_to_run_the_setup() {
    let tmp = tempdir("missing");
    let out = Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(["sim", "render", "--out", tmp.to_str().unwrap()])
        .env("FOVEA_ALOHA_ASSETS", tmp.join("nowhere"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("ViperX-300S meshes") && err.contains("run scripts/setup.sh"), "{err}");
}

#[test]
fn an_unknown_cpu_kernel_level_is_refused_before_anything_runs() {
    let out = Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(["sim", "--help"])
        .env("FOVEA_CPU_KERNELS", "sse")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("FOVEA_CPU_KERNELS=sse: expected avx2, avx512 or native"), "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(["sim", "--help"])
        .env("FOVEA_CPU_KERNELS", "avx2")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
}

#[test]
fn exported_mjcf_is_self_contained() {
    let tmp = tempdir("export");
    let file = tmp.join("scene.xml");
    let out = fovea(&["sim", "export-mjcf", "--task-variant", "adverse", "--out", file.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let xml = std::fs::read_to_string(&file).unwrap();
    assert!(xml.contains("<mujoco model=\"fovea_av_aloha\">"));
    // Every variant shares the model, with the original's names.
    for name in ["<body name=\"adverse\"", "<geom name=\"pin-wall\"", "joint=\"middle_wrist_3_joint\""] {
        assert!(xml.contains(name), "{name} missing");
    }
    assert!(!xml.contains("{{"));
}

#[test]
fn sim_bench_compares_the_profiles_over_alternating_rounds() {
    let small = ["--frames", "2", "--env-steps", "2", "--width", "80", "--height", "60", "--json"];
    let out = fovea(&[&["sim", "bench", "--visual", "cpu,decimated", "--rounds", "2"], &small[..]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let reports: Vec<serde_json::Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(reports.len(), 2);
    let (cpu, decimated) = (&reports[0], &reports[1]);
    assert_eq!((cpu["visual"].as_str(), decimated["visual"].as_str()), (Some("cpu"), Some("decimated")));
    assert!(cpu["render_fps_ratio"].is_null() && cpu["mean_abs_pixel_diff"].is_null());
    assert_eq!(decimated["rounds"], 2);
    let ratios = decimated["render_fps_ratio"].as_array().unwrap();
    assert_eq!(ratios.len(), 6, "one ratio per camera");
    assert!(ratios.iter().all(|r| r[1].as_f64().unwrap() > 0.0));
    assert!(decimated["env_steps_ratio"].as_f64().unwrap() > 0.0);
    let diff = decimated["mean_abs_pixel_diff"].as_f64().unwrap();
    assert!(diff > 0.0 && diff < 3.0, "mean |difference| {diff}");

    let out = fovea(&[&["sim", "bench", "--rounds", "0"], &small[..]].concat());
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--rounds"), "{}", stderr(&out));
}

#[test]
fn endpoints_are_tested_as_a_family_from_their_file() {
    let tmp = tempdir("endpoints");
    // Two evaluation folders on the same 12 distractor seeds: A succeeds on 10, B on 2, and
    // every seed B succeeds on A does too (8 discordant pairs, all A's).
    for (name, variant, wins) in [("a", "crop+8obs", 10), ("b", "8obs", 2)] {
        let dir = tmp.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        let info = serde_json::json!({"task": "thread-needle", "agent": name, "step": 30000,
            "policy_variant": variant, "preset": "cpu", "weights": "ema", "execute": 8, "batching": "per-rollout"});
        std::fs::write(dir.join("eval.json"), info.to_string()).unwrap();
        let episodes: String = (0..12)
            .map(|seed| {
                let success = seed < wins;
                serde_json::json!({"variant": "distractors", "seed": seed, "success": success,
                    "max_reward": if success { 5 } else { 1 }, "sum_reward": 0, "steps": 100, "gaze_error": null})
                .to_string()
                    + "\n"
            })
            .collect();
        std::fs::write(dir.join("episodes.jsonl"), episodes).unwrap();
    }
    let file = tmp.join("endpoints.toml");
    std::fs::write(
        &file,
        "[[endpoint]]\nname = \"A\"\na = \"a\"\nb = \"b\"\ntask_variants = [\"distractors\"]\npairs = 12\n\n\
         [[endpoint]]\nname = \"A2\"\na = \"b\"\nb = \"a\"\ntask_variants = [\"distractors\", \"adverse\"]\n",
    )
    .unwrap();
    let json = tmp.join("out.json");
    let out = fovea(&["endpoints", file.to_str().unwrap(), "--json", json.to_str().unwrap()]);
    assert!(out.status.success(), "{}", stderr(&out));
    let table = String::from_utf8_lossy(&out.stdout);
    // p = 2 · (1/2)^8 = 0.0078125 for both; Holm: 2p for the first of the sorted pair, then the
    // running maximum.
    assert!(table.contains("| A | crop+8obs @ 30000 | 8obs @ 30000 | distractors | 12 | 10 / 2 | 8 / 0 | 7.81e-3 | 1.56e-2 | A ahead, significant |"), "{table}");
    assert!(
        table.contains(
            "| A2 | 8obs @ 30000 | crop+8obs @ 30000 | distractors + adverse | 12 | 2 / 10 | 0 / 8 |"
        ),
        "{table}"
    );
    let written: serde_json::Value = serde_json::from_slice(&read(&json)).unwrap();
    assert_eq!(written["outcomes"][1]["significant"], true);
    assert_eq!(written["outcomes"][0]["comparison"]["discordant"], serde_json::json!([8, 0]));
    // A registered pair count the folders do not have fails, naming the endpoint.
    std::fs::write(&file, std::fs::read_to_string(&file).unwrap().replace("pairs = 12", "pairs = 200"))
        .unwrap();
    let out = fovea(&["endpoints", file.to_str().unwrap()]);
    assert!(
        !out.status.success() && stderr(&out).contains("endpoint A: registered with 200 paired seeds"),
        "{}",
        stderr(&out)
    );
    // The protocol's own file parses: it is tested, or waits only for evaluations to exist.
    let protocol = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/results/cpu-protocol/endpoints.toml");
    let out = fovea(&["endpoints", protocol]);
    assert!(out.status.success() || stderr(&out).contains("is not an evaluation folder"), "{}", stderr(&out));
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("fovea-cli-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
