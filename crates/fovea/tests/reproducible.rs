//! A rollout depends only on its weights, task variant and seed (docs/eval.md §
//! Reproducibility): with a small trained policy, the same seeds evaluated with 1, 3 and 10
//! environments side by side, as two merged shards, on one or two physics threads, on one or
//! two prediction threads, and killed half-way then resumed give every (task variant, seed)
//! the same episodes.jsonl line, byte for byte.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn fovea_cmd(args: &[&str], cache: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_fovea"));
    c.args(args).env("OMP_NUM_THREADS", "1").env("FOVEA_CACHE", cache);
    c
}

fn ok(o: Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    text
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-repro-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// episodes.jsonl as (task variant, seed) → its line, exactly as written.
fn records(dir: &Path) -> BTreeMap<(String, u64), String> {
    let text = std::fs::read_to_string(dir.join("episodes.jsonl")).unwrap();
    text.lines()
        .map(|line| {
            let v: serde_json::Value = serde_json::from_str(line).unwrap();
            ((v["variant"].as_str().unwrap().to_string(), v["seed"].as_u64().unwrap()), line.to_string())
        })
        .collect()
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path).map_or(0, |t| t.lines().filter(|l| l.ends_with('}')).count())
}

#[test]
fn a_rollout_is_the_same_whatever_runs_beside_it() {
    let dir = tempdir("envs");
    let cache = dir.join("cache");
    let (data, run) = (dir.join("data"), dir.join("run"));
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    ok(fovea_cmd(
        &[
            "collect",
            "scripted",
            "--episodes",
            "2",
            "--out",
            d,
            "--cameras",
            "zed_cam_left",
            "--width",
            "64",
            "--height",
            "48",
        ],
        &cache,
    )
    .output()
    .unwrap());
    ok(fovea_cmd(
        &[
            "train",
            "--dataset",
            d,
            "--policy-variant",
            "crop+8obs",
            "--preset",
            "tiny",
            "--out",
            r,
            "--device",
            "cpu",
            "--threads",
            "1",
            "--steps",
            "20",
            "--checkpoint-every",
            "20",
            "--quiet",
        ],
        &cache,
    )
    .output()
    .unwrap());
    // 12 rollouts of 24 policy steps: with 3 or 10 environments the slots end at different
    // steps, so a rollout shares its calls with ever other neighbours (and with none at 1).
    let eval = |out: &Path, extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--checkpoint",
            r,
            "--episodes",
            "6",
            "--task-variants",
            "in-distribution,distractors",
            "--max-steps",
            "24",
            "--media",
            "0",
            "--device",
            "cpu",
            "--out",
            out.to_str().unwrap(),
        ];
        if !extra.contains(&"--threads") {
            args.extend_from_slice(&["--threads", "1"]);
        }
        args.extend_from_slice(extra);
        fovea_cmd(&args, &cache)
    };
    let reference_dir = dir.join("envs10");
    ok(eval(&reference_dir, &["--envs", "10"]).output().unwrap());
    let reference = records(&reference_dir);
    assert_eq!(reference.len(), 12);
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reference_dir.join("eval.json")).unwrap()).unwrap();
    assert_eq!(info["batching"], "per-rollout", "{info}");
    let producer = &info["produced_by"][0];
    assert_eq!((producer["device"].as_str(), producer["torch_threads"].as_i64()), (Some("cpu"), Some(1)));
    assert!(!producer["commit"].as_str().unwrap().is_empty(), "{info}");

    for (name, extra) in [
        ("envs1", vec!["--envs", "1"]),
        ("envs3", vec!["--envs", "3", "--sim-threads", "1"]),
        ("envs3-sim2", vec!["--envs", "3", "--sim-threads", "2"]),
        // Two calls of the network side by side, each on one intra-op thread.
        ("envs3-threads2", vec!["--envs", "3", "--threads", "2"]),
    ] {
        let out = dir.join(name);
        ok(eval(&out, &extra).output().unwrap());
        assert_eq!(records(&out), reference, "{name}: a rollout changed with what ran beside it");
    }

    // Two shards, each on its own number of environments, merged.
    let parts: Vec<PathBuf> = (1..=2).map(|k| dir.join(format!("shard{k}"))).collect();
    for (k, part) in parts.iter().enumerate() {
        let shard = format!("{}/2", k + 1);
        ok(eval(part, &["--shard", &shard, "--envs", ["2", "10"][k]]).output().unwrap());
    }
    let merged = dir.join("merged");
    let (m, p1, p2) = (merged.to_str().unwrap(), parts[0].to_str().unwrap(), parts[1].to_str().unwrap());
    ok(fovea_cmd(&["eval", "merge", m, p1, p2], &cache).output().unwrap());
    assert_eq!(records(&merged), reference, "two merged shards");

    // Killed (SIGKILL) once some episodes are written, then resumed by the same command.
    let cut = dir.join("killed");
    let mut child = eval(&cut, &["--envs", "3"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while lines(&cut.join("episodes.jsonl")) < 3 {
        assert!(start.elapsed() < Duration::from_secs(300), "no episode written in 5 minutes");
        assert!(child.try_wait().unwrap().is_none(), "the evaluation ended before it could be killed");
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = lines(&cut.join("episodes.jsonl"));
    assert!(before < 12, "killed before the end ({before} of 12 written)");
    let resumed = ok(eval(&cut, &["--envs", "3"]).output().unwrap());
    assert_eq!(records(&cut), reference, "killed after {before} episodes and resumed:\n{resumed}");

    // With the kernels capped (FOVEA_CPU_KERNELS), the evaluation records the capped level as
    // its instruction set (the kernels an AVX2 host runs; docs/eval.md#reproducibility), and
    // an AVX2 host, capped at its own level, rolls out what its own kernels do (amendment 6c:
    // MKL's reproducibility mode would not).
    let capped = dir.join("avx2");
    ok(eval(&capped, &["--envs", "10"]).env("FOVEA_CPU_KERNELS", "avx2").output().unwrap());
    let text = std::fs::read_to_string(capped.join("eval.json")).unwrap();
    let native_isa = producer["isa"].as_str().unwrap();
    if native_isa != "default" {
        assert!(text.contains("\"isa\": \"avx2\""), "{native_isa} host capped at avx2:\n{text}");
    }
    if native_isa == "avx2" {
        assert_eq!(records(&capped), reference, "an AVX2 host capped at avx2 rolls out its own episodes");
    }

    // The mode of evaluations written before it existed is recorded as such and still runs.
    let batched = dir.join("across");
    ok(eval(&batched, &["--envs", "10", "--batching", "across-envs"]).output().unwrap());
    let text = std::fs::read_to_string(batched.join("eval.json")).unwrap();
    assert!(text.contains("\"batching\": \"across-envs\""), "{text}");
    assert_eq!(records(&batched).len(), 12);
    // ... and `fovea compare` says that the two followed other numerics; `--pool` pairs the
    // seeds of both task variants in one row.
    let (ra, rb) = (reference_dir.to_str().unwrap(), batched.to_str().unwrap());
    let compared = ok(fovea_cmd(&["compare", ra, rb, "--pool", "in-distribution,distractors"], &cache)
        .output()
        .unwrap());
    assert!(compared.contains("batched per-rollout and B's across-envs"), "{compared}");
    assert!(compared.contains("| pooled (in-distribution + distractors) | 12 |"), "{compared}");
    let refused = fovea_cmd(&["compare", ra, rb, "--pool", "adverse"], &cache).output().unwrap();
    assert!(!refused.status.success() && String::from_utf8_lossy(&refused.stderr).contains("share no pair"));
    let _ = std::fs::remove_dir_all(&dir);
}
