//! Weights interchange with the original implementation through the CLI: a `pretrained_model`
//! folder imported, predicted from, evaluated in the simulation, and exported back unchanged.
//! (That fovea predicts what the original's own code predicts is fovea-policy's golden test,
//! `human_vision::tests::imported_policies_predict_what_the_original_predicts`.)

use fovea_policy::config::{Numerics, PolicyConfig, PolicyVariant};
use fovea_policy::model::{NormStats, Policy};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use tch::{Device, Kind, Tensor};

fn fovea(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fovea"))
        .args(args)
        .env("OMP_NUM_THREADS", "1")
        .output()
        .expect("run fovea")
}

fn ok(o: &Output) -> String {
    let text = format!("{}{}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(o.status.success(), "{text}");
    text
}

fn tempdir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fovea-interchange-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn an_original_policy_imports_predicts_evaluates_and_exports_back_unchanged() {
    let dir = tempdir("cli");
    // A policy in the original's layout: the paper's ResNet18s, small images and transformer.
    tch::manual_seed(0);
    let config = PolicyConfig {
        image_size: (48, 64),
        train_crop: (44, 60),
        gaze_input: (12, 16),
        fovea: (12, 16),
        feature_dim: 32,
        dit_width: 32,
        dit_layers: 2,
        dit_heads: 2,
        dit_mlp: 64,
        time_embedding: 8,
        numerics: Numerics::HumanVision,
        ..PolicyConfig::paper(PolicyVariant::parse("crop+2obs").unwrap())
    };
    let policy = Policy::new(config.clone(), &NormStats::symmetric(&config, 1.0), Device::Cpu).unwrap();
    let original = dir.join("checkpoints/000500/pretrained_model");
    fovea_policy::human_vision::export(&policy, 6, &original).unwrap();

    let file = dir.join("imported.safetensors");
    let out = ok(&fovea(&["policy", "import", s(&original), "--out", s(&file), "--task", "thread-needle"]));
    assert!(out.contains("crop+2obs") && out.contains("--execute 6"), "{out}");

    // One call on inputs named as LeRobot names them.
    let inputs = dir.join("inputs.safetensors");
    let tensors = BTreeMap::from([
        (
            "observation.images.zed_cam_left".to_string(),
            Tensor::rand([1, 2, 3, 48, 64], (Kind::Float, Device::Cpu)),
        ),
        ("observation.state".to_string(), Tensor::rand([1, 2, 21], (Kind::Float, Device::Cpu))),
        ("noise".to_string(), Tensor::randn([1, 16, 21], (Kind::Float, Device::Cpu))),
    ]);
    fovea_policy::tensor_file::write(&inputs, &tensors).unwrap();
    let predicted = dir.join("out.safetensors");
    let args = ["policy", "predict", "--checkpoint", s(&file), "--inputs", s(&inputs), "--out"];
    let out = ok(&fovea(&[&args[..], &[s(&predicted)]].concat()));
    assert!(out.contains("action [1, 16, 21]") && out.contains("gaze [1, 2, 1, 2]"), "{out}");

    // Back to the original's layout: the same tensors, and the same predictions after
    // another import.
    let back = dir.join("back/pretrained_model");
    ok(&fovea(&["policy", "export", s(&file), "--format", "human-vision", "--out", s(&back)]));
    let read = |p: &Path| fovea_policy::tensor_file::read(&p.join("model.safetensors")).unwrap();
    let (a, b) = (read(&original), read(&back));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    assert!(a.iter().all(|(k, t)| t.equal(&b[k])), "export after import changed a tensor");
    let again = dir.join("again.safetensors");
    ok(&fovea(&["policy", "import", s(&back), "--out", s(&again)]));
    let predicted_again = dir.join("out-again.safetensors");
    ok(&fovea(&[&args[..3], &[s(&again), "--inputs", s(&inputs), "--out", s(&predicted_again)]].concat()));
    let (p, q) = (
        fovea_policy::tensor_file::read(&predicted).unwrap(),
        fovea_policy::tensor_file::read(&predicted_again).unwrap(),
    );
    assert!(p["action"].equal(&q["action"]) && p["gaze"].equal(&q["gaze"]));

    // The imported policy runs in the simulation.
    let eval = dir.join("eval");
    let out = ok(&fovea(&[
        "eval",
        "--checkpoint",
        s(&file),
        "--task-variants",
        "in-distribution",
        "--episodes",
        "1",
        "--envs",
        "1",
        "--max-steps",
        "6",
        "--media",
        "0",
        "--execute",
        "6",
        "--device",
        "cpu",
        "--out",
        s(&eval),
    ]));
    assert!(out.contains("in-distribution"), "{out}");
    assert!(eval.join("episodes.jsonl").is_file());

    // A folder that is not the original's is refused with the reason.
    std::fs::write(back.join("config.json"), r#"{"type": "diffusion"}"#).unwrap();
    let refused = fovea(&["policy", "import", s(&back), "--out", s(&again)]);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("flare"));
    let _ = std::fs::remove_dir_all(&dir);
}
