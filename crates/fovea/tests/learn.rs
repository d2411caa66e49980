//! Train → evaluate → report through the CLI on a tiny dataset and model, with the errors a
//! user meets on the way.

use std::path::PathBuf;
use std::process::{Command, Output};

fn fovea(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .expect("run fovea")
}

fn text(o: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr))
}

fn ok(o: &Output) -> String {
    assert!(o.status.success(), "{}", text(o));
    text(o)
}

fn fails(o: &Output) -> String {
    assert!(!o.status.success(), "expected a failure:\n{}", text(o));
    text(o)
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-learn-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

#[test]
fn train_evaluate_and_report_from_the_command_line() {
    let dir = tempdir("loop");
    let data = dir.join("data");
    let run = dir.join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    // FOVEA_CACHE keeps the frame cache of this throw-away dataset out of the user's cache.
    std::env::set_var("FOVEA_CACHE", dir.join("cache"));
    let collected = ok(&fovea(&[
        "collect",
        "scripted",
        "--episodes",
        "2",
        "--out",
        d,
        "--cameras",
        "zed_cam_left,zed_cam_right",
        "--width",
        "64",
        "--height",
        "48",
    ]));
    // Without a terminal, long commands print progress lines with rate and time left.
    assert!(
        collected.contains("collect 1/2 episodes") && collected.contains("collect 2/2 episodes"),
        "{collected}"
    );
    assert!(collected.contains("/min  eta"), "{collected}");
    let train = |extra: &[&str]| {
        let mut args = vec![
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
            "--quiet",
        ];
        args.extend_from_slice(extra);
        fovea(&args)
    };
    let out = ok(&train(&[
        "--steps",
        "20",
        "--checkpoint-every",
        "10",
        "--eval-every",
        "20",
        "--eval-episodes",
        "1",
        "--eval-task-variants",
        "in-distribution",
    ]));
    assert!(out.contains("trained 20 steps"), "{out}");
    assert!(run.join("checkpoints/000010/ema.safetensors").is_file());
    assert!(run.join("eval/000020/summary.json").is_file(), "periodic evaluation: {out}");
    assert!(fails(&train(&["--steps", "30"])).contains("--resume"));
    let other = fovea(&[
        "train",
        "--dataset",
        d,
        "--policy-variant",
        "1obs",
        "--preset",
        "tiny",
        "--out",
        r,
        "--device",
        "cpu",
        "--resume",
    ]);
    let refused = fails(&other);
    assert!(refused.contains("same model") && refused.contains("variant"), "{refused}");
    let out = ok(&train(&["--steps", "30", "--resume"]));
    assert!(out.contains("resuming") && out.contains("trained 30 steps"), "{out}");

    // A run of fovea's first head, written before run.json recorded the head, resumes with
    // that head without being told.
    let legacy = dir.join("legacy");
    let l = legacy.to_str().unwrap();
    let base = ["train", "--dataset", d, "--policy-variant", "crop+1obs", "--preset", "tiny", "--out", l];
    let quiet = ["--device", "cpu", "--threads", "1", "--quiet"];
    let first =
        [&base[..], &quiet, &["--steps", "4", "--head", "final-adaln", "--time-scale", "1000"]].concat();
    ok(&fovea(&first));
    let run_json = legacy.join("run.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&run_json).unwrap()).unwrap();
    assert_eq!(info["policy"]["head"], "final-adaln");
    for key in ["head", "time_scale"] {
        info["policy"].as_object_mut().unwrap().remove(key);
    }
    std::fs::write(&run_json, serde_json::to_string(&info).unwrap()).unwrap();
    let out = ok(&fovea(&[&base[..], &quiet, &["--steps", "6", "--resume"]].concat()));
    assert!(out.contains("trained 6 steps"), "{out}");
    let refused =
        fails(&fovea(&[&base[..], &quiet, &["--steps", "8", "--resume", "--head", "linear"]].concat()));
    assert!(refused.contains("head"), "{refused}");

    // Evaluation of the run's latest checkpoint, and of every checkpoint.
    let out = ok(&fovea(&[
        "eval",
        "--checkpoint",
        r,
        "--task-variants",
        "distractors",
        "--episodes",
        "1",
        "--envs",
        "1",
        "--max-steps",
        "6",
        "--device",
        "cpu",
    ]));
    assert!(out.contains("distractors") && (out.contains("0/1") || out.contains("1/1")), "{out}");
    assert!(out.contains("1/1 rollouts") && out.contains("successes this run"), "progress line: {out}");
    assert!(run.join("eval/000030/episodes.jsonl").is_file());
    let out = ok(&fovea(&[
        "eval",
        "--checkpoint",
        r,
        "--all-checkpoints",
        "--task-variants",
        "adverse",
        "--episodes",
        "1",
        "--max-steps",
        "3",
        "--media",
        "0",
        "--out",
        dir.join("all").to_str().unwrap(),
        "--device",
        "cpu",
    ]));
    assert_eq!(out.matches("    adverse ").count(), 3, "three checkpoints: {out}");

    // The run's last EMA weights as one file, evaluated from the file alone: the same rollout
    // as from the checkpoint at float32, and a file holding EMA weights refuses --weights live.
    let file = dir.join("published/crop8.safetensors");
    let f = file.to_str().unwrap();
    let out = ok(&fovea(&["policy", "export", r, "--out", f, "--dtype", "f32"]));
    assert!(out.contains("step 30") && out.contains("fovea eval --checkpoint"), "{out}");
    let one = |checkpoint: &str, out: &str, extra: &[&str]| {
        let args = ["eval", "--checkpoint", checkpoint, "--task-variants", "distractors", "--episodes", "1"];
        let rest = ["--envs", "1", "--max-steps", "6", "--media", "0", "--device", "cpu", "--out", out];
        fovea(&[&args[..], &rest, extra].concat())
    };
    let from_file = dir.join("eval-file");
    ok(&one(f, from_file.to_str().unwrap(), &[]));
    let episodes = |d: &std::path::Path| std::fs::read_to_string(d.join("episodes.jsonl")).unwrap();
    assert_eq!(episodes(&from_file), episodes(&run.join("eval/000030")), "the file is the checkpoint");
    let live = one(f, dir.join("eval-live").to_str().unwrap(), &["--weights", "live"]);
    assert!(fails(&live).contains("holds ema weights only"));
    assert!(fails(&fovea(&["policy", "export", r, "--out", dir.join("x.bin").to_str().unwrap()]))
        .contains("NAME.safetensors"));

    // The report.
    let report = dir.join("report");
    ok(&fovea(&["report", r, "--out", report.to_str().unwrap(), "--dataset", d]));
    let md = std::fs::read_to_string(report.join("report.md")).unwrap();
    for needle in [
        "Table 1",
        "figure8.png",
        "learning curves in numbers",
        "training_loss.png",
        "heatmaps-run.png",
        "demonstration_with_gaze.png",
    ] {
        assert!(md.contains(needle), "report.md lacks {needle}:\n{md}");
    }
    for f in ["figure8.png", "training_loss.png", "crops-run.png", "demonstration_with_gaze.png"] {
        assert!(report.join(f).is_file(), "{f}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_requests_say_what_to_do() {
    let dir = tempdir("bad");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = empty.to_str().unwrap();
    assert!(fails(&fovea(&["train", "--dataset", e, "--out", e, "--policy-variant", "zoom+1obs"]))
        .contains("crop+8obs"));
    assert!(fails(&fovea(&["train", "--dataset", e, "--out", e, "--preset", "huge"]))
        .contains("paper, cpu, tiny"));
    assert!(fails(&fovea(&["train", "--dataset", e, "--out", e, "--device", "tpu"]))
        .contains("auto, cpu or cuda"));
    assert!(fails(&fovea(&["train", "--dataset", e, "--out", e])).contains("training dataset"));
    assert!(fails(&fovea(&["eval", "--checkpoint", e])).contains("neither a checkpoint"));
    assert!(
        fails(&fovea(&["eval", "--checkpoint", e, "--task-variants", "moon"])).contains("in-distribution")
    );
    assert!(fails(&fovea(&["report", e])).contains("not a run folder"));
    let info = ok(&fovea(&["policy", "info", "--preset", "tiny"]));
    // Header, gaze UNet, encoder, state MLP, condition, time, action input, blocks, head, total.
    assert_eq!(info.lines().count(), 10, "{info}");
    assert!(info.contains("gaze UNet") && info.lines().last().unwrap().starts_with("total"), "{info}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_dataset_in_the_published_av_aloha_schema_trains_and_evaluates_directly() {
    let dir = tempdir("avaloha");
    let data = dir.join("data");
    let run = dir.join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    std::env::set_var("FOVEA_CACHE", dir.join("cache"));
    let out = ok(&fovea(&["collect", "scripted", "--profile", "av-aloha", "--episodes", "1", "--out", d]));
    assert!(out.contains("expert success 1/1"), "{out}");
    // The schema of the published eye-tracked datasets (docs/av-aloha.md §8.1).
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("meta/info.json")).unwrap()).unwrap();
    assert_eq!(info["fps"], 25);
    let features = info["features"].as_object().unwrap();
    for cam in [
        "zed_cam_left",
        "zed_cam_right",
        "wrist_cam_left",
        "wrist_cam_right",
        "overhead_cam",
        "worms_eye_cam",
    ] {
        let f = &features[&format!("observation.images.{cam}")];
        assert_eq!(f["dtype"], "video", "{cam}");
        assert_eq!(f["shape"], serde_json::json!([480, 640, 3]), "{cam}");
    }
    for (key, dim) in [
        ("observation.state", 21),
        ("observation.environment_state", 14),
        ("action", 21),
        ("left_eye", 2),
        ("right_eye", 2),
        ("left_arm_pose", 16),
        ("right_arm_pose", 16),
        ("middle_arm_pose", 16),
    ] {
        assert_eq!(features[key]["shape"], serde_json::json!([dim]), "{key}");
    }
    let shown = ok(&fovea(&["dataset", "info", d]));
    assert!(shown.contains("thread needle through wall") && shown.contains("av-aloha-1"), "{shown}");
    // Training decodes the 480×640 video and resizes it to the policy's size, with no side
    // conversion; evaluation renders at the dataset's size and resizes the same way.
    let out = ok(&fovea(&[
        "train",
        "--dataset",
        d,
        "--policy-variant",
        "crop+1obs",
        "--preset",
        "tiny",
        "--out",
        r,
        "--steps",
        "3",
        "--device",
        "cpu",
        "--threads",
        "1",
        "--quiet",
    ]));
    assert!(out.contains("trained 3 steps") && !out.contains("warning"), "{out}");
    let out = ok(&fovea(&[
        "eval",
        "--checkpoint",
        r,
        "--task-variants",
        "in-distribution",
        "--episodes",
        "1",
        "--envs",
        "1",
        "--max-steps",
        "3",
        "--media",
        "0",
        "--device",
        "cpu",
    ]));
    assert!(out.contains("0/1") && !out.contains("warning"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A second task through the same commands: its dataset records the task and its own
/// environment-state layout, training works on it, and evaluation runs in that task (and
/// refuses another). Thread-needle goes through the same path in the test above.
#[test]
fn another_task_collects_trains_and_evaluates_in_its_own_task() {
    let dir = tempdir("cube");
    let data = dir.join("data");
    let run = dir.join("run");
    let (d, r) = (data.to_str().unwrap(), run.to_str().unwrap());
    std::env::set_var("FOVEA_CACHE", dir.join("cache"));
    let out = ok(&fovea(&[
        "collect",
        "scripted",
        "--task",
        "cube-transfer",
        "--episodes",
        "1",
        "--out",
        d,
        "--cameras",
        "zed_cam_left",
        "--width",
        "64",
        "--height",
        "48",
    ]));
    assert!(out.contains("expert success 1/1"), "{out}");
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(data.join("meta/info.json")).unwrap()).unwrap();
    let env_state = &info["features"]["observation.environment_state"];
    assert_eq!(env_state["shape"], serde_json::json!([7]), "the cube's pose only");
    assert_eq!(env_state["names"][0], "cube_x");
    assert!(ok(&fovea(&["dataset", "info", d])).contains("pick red cube"));
    ok(&fovea(&[
        "train",
        "--dataset",
        d,
        "--policy-variant",
        "crop+1obs",
        "--preset",
        "tiny",
        "--out",
        r,
        "--steps",
        "3",
        "--device",
        "cpu",
        "--threads",
        "1",
        "--quiet",
    ]));
    let eval = |extra: &[&str]| {
        let mut args = vec![
            "eval",
            "--checkpoint",
            r,
            "--task-variants",
            "distractors",
            "--episodes",
            "1",
            "--envs",
            "1",
            "--max-steps",
            "3",
            "--media",
            "0",
            "--device",
            "cpu",
        ];
        args.extend_from_slice(extra);
        fovea(&args)
    };
    let out = ok(&eval(&[]));
    assert!(out.contains("distractors") && out.contains("0/1"), "{out}");
    let summary = std::fs::read_to_string(run.join("eval/000003/eval.json")).unwrap();
    assert!(summary.contains("\"task\": \"cube-transfer\""), "{summary}");
    let refused = fails(&eval(&["--task", "thread-needle", "--out", dir.join("wrong").to_str().unwrap()]));
    assert!(refused.contains("was trained on cube-transfer data"), "{refused}");
    let known: Vec<&str> = fovea_sim::Task::all().map(fovea_sim::Task::name).collect();
    let refused = fails(&eval(&["--task", "cubes"]));
    assert!(refused.contains(&format!("known tasks: {}", known.join(", "))), "{refused}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_ablation_file_collects_trains_evaluates_reports_and_resumes() {
    let dir = tempdir("ablate");
    let config = dir.join("ablation.toml");
    let out = dir.join("grid");
    std::fs::write(
        &config,
        format!(
            "dataset = '{}'\ncollect_episodes = 1\nout = '{}'\npreset = 'tiny'\npolicy_variants = ['crop+1obs']\n\
             steps = 4\ncheckpoint_every = 2\nevaluate_every_checkpoint = 2\ntask_variants = ['in-distribution']\n\
             eval_episodes = 1\nenvs = 1\ndevice = 'cpu'\n",
            dir.join("data").display(),
            out.display()
        ),
    )
    .unwrap();
    let ablate = || {
        Command::new(env!("CARGO_BIN_EXE_fovea"))
            .args(["ablate", "--config", config.to_str().unwrap()])
            .env("OMP_NUM_THREADS", "1")
            .env("FOVEA_CACHE", dir.join("cache"))
            .output()
            .expect("run fovea")
    };
    let first = ok(&ablate());
    assert!(first.contains("collecting 1 scripted demonstrations"), "{first}");
    assert!(
        first.contains("== crop+1obs: training") && first.contains("training crop+1obs (tiny"),
        "{first}"
    );
    let run = out.join("crop+1obs");
    assert!(run.join("checkpoints/000004").is_dir(), "{first}");
    // Every 2nd checkpoint and the last: 000004 only.
    assert!(run.join("eval/000004/summary.json").is_file() && !run.join("eval/000002").exists(), "{first}");
    assert!(
        out.join("report/report.md").is_file() && out.join("report/demonstration_with_gaze.png").is_file()
    );
    let summary = std::fs::read_to_string(run.join("eval/000004/summary.json")).unwrap();
    // A rerun finds everything done: no collection, no new steps, the same evaluation.
    let again = ok(&ablate());
    assert!(!again.contains("collecting") && !again.contains("training crop+1obs"), "{again}");
    assert_eq!(std::fs::read_to_string(run.join("eval/000004/summary.json")).unwrap(), summary);
    // A file that cannot work says what would, and names the file.
    std::fs::write(&config, "dataset = 'd'\nout = 'o'\npolicy_variants = ['zoom+1obs']\n").unwrap();
    let bad = fails(&ablate());
    assert!(bad.contains("crop+8obs") && !bad.contains("panicked"), "{bad}");
}
