//! The evaluation path end to end: the scripted expert through it reaches its known success,
//! a policy's rollouts are reproducible whatever they are batched with, an interrupted
//! evaluation resumes, sharded evaluations merge into the unsharded one, media and summaries
//! (LeRobot's eval_info.json too) are written.

use fovea_data::windows::FrameCache;
use fovea_eval::evaluate::{
    evaluate_checkpoint, evaluate_expert, merge_evaluations, read_episodes, EvalOptions,
};
use fovea_eval::rollout::{run_rollouts, PolicyAgent, RolloutConfig};
use fovea_eval::seeds::Shard;
use fovea_policy::model::NormStats;
use fovea_policy::train::{self, DatasetInfo, TrainData, TrainOptions, Weights};
use fovea_policy::{PolicyConfig, PolicyVariant, TrainConfig};
use fovea_sim::{Camera, TaskVariant};
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let p = std::env::temp_dir().join(format!("fovea-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&p);
    p
}

#[test]
fn the_expert_through_the_rollout_path_succeeds_as_it_does_in_collection() {
    // The scripted expert succeeds on every seed (docs/sim.md: 100/100 per variant); the
    // rollout loop, at the policy's 8.3 Hz, must not lose that.
    let out = tmp("expert");
    let options = EvalOptions {
        task_variants: vec![TaskVariant::InDistribution, TaskVariant::Distractors],
        episodes: 2,
        rollout: RolloutConfig {
            envs: 2,
            image_size: (64, 48),
            media_episodes: 0,
            max_steps: None,
            ..Default::default()
        },
        ..Default::default()
    };
    let s = evaluate_expert(&out, &options, |_, _, _| {}).unwrap();
    for a in &s.aggregates {
        assert_eq!((a.successes, a.episodes), (2, 2), "{a:?}");
        assert_eq!(a.mean_max_reward, 5.0);
        assert!(a.ci_low > 0.3 && a.ci_high == 1.0);
    }
    assert_eq!(read_episodes(&out.join("episodes.jsonl")).len(), 4);
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_recorded_dataset_replays_to_success_at_the_recording_rate() {
    // The simulation is deterministic: the scripted expert's recorded actions, executed open
    // loop from the same seed at the recording rate, succeed as the expert did.
    use fovea_data::collect::ScriptedCollection;
    use fovea_data::recorder::RecordingConfig;
    let root = tmp("replay");
    let recording = RecordingConfig {
        task: fovea_sim::Task::PEG_INSERTION,
        cameras: vec![],
        image_size: (64, 48),
        format: fovea_data::format::DatasetFormat::V3_0,
        video: false,
        action_noise: None,
    };
    ScriptedCollection::new(recording, 1).run(&root, |_| {}).unwrap();
    let dataset = fovea_data::reader::Dataset::open(&root).unwrap();
    let rows = fovea_eval::replay::replay_dataset(&dataset, TaskVariant::InDistribution, 5, &[0]).unwrap();
    assert_eq!(rows.len(), 2, "the recording rate, then the policy rate at offset 0");
    assert_eq!((rows[0].episodes, rows[0].successes, rows[0].mean_max_reward), (1, 1, 4.0), "{:?}", rows[0]);
    assert_eq!((rows[1].rate, rows[1].offset), (fovea_sim::ControlRate::Policy, 0));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_decimated_profile_is_recorded_and_a_folder_keeps_its_profile() {
    let out = tmp("decimated");
    let options = |visual| EvalOptions {
        task_variants: vec![TaskVariant::InDistribution],
        episodes: 1,
        rollout: RolloutConfig {
            envs: 1,
            image_size: (64, 48),
            media_episodes: 0,
            max_steps: Some(3),
            visual,
            ..Default::default()
        },
        ..Default::default()
    };
    evaluate_expert(&out, &options(fovea_sim::VisualProfile::Decimated), |_, _, _| {}).unwrap();
    let info = std::fs::read_to_string(out.join("eval.json")).unwrap();
    assert!(info.contains("\"visual\": \"decimated\""), "{info}");
    // Resuming the folder with the default profile is refused: its episodes were drawn otherwise.
    assert!(evaluate_expert(&out, &options(fovea_sim::VisualProfile::Cpu), |_, _, _| {}).is_err());
    let _ = std::fs::remove_dir_all(&out);
}

fn tiny_checkpoint(dir: &Path) -> PathBuf {
    // A few steps on synthetic frames: not a good policy, but a real checkpoint.
    let (h, w) = (48usize, 64usize);
    let mut cache = FrameCache {
        camera: Camera::ZedLeft,
        image_size: (w as u32, h as u32),
        images: vec![],
        states: vec![],
        actions: vec![],
        gaze: Some(vec![]),
        env_state_dim: 0,
        env_states: vec![],
        episodes: vec![(0, 30)],
    };
    for f in 0..30 {
        cache.images.extend((0..h * w * 3).map(|i| ((i + f * 7) % 251) as u8));
        let state: Vec<f32> = fovea_sim::robot::GRIPPER_ARM_START
            .iter()
            .chain(&[1.0])
            .chain(fovea_sim::robot::GRIPPER_ARM_START.iter().chain(&[1.0]))
            .map(|&x| x as f32)
            .chain(std::iter::repeat_n(0.0, 7))
            .collect();
        cache.states.extend(&state[..21]);
        cache.actions.extend(&state[..21]);
        cache.gaze.as_mut().expect("built with gaze").extend([0.1, -0.2]);
    }
    let stats = NormStats {
        state_min: vec![-3.0; 21],
        state_max: vec![3.0; 21],
        action_min: vec![-3.0; 21],
        action_max: vec![3.0; 21],
        ..Default::default()
    };
    let data = TrainData {
        cache: &cache,
        dataset: DatasetInfo {
            path: "synthetic".into(),
            episodes: 1,
            frames: 30,
            has_gaze: true,
            scene_version: Some(fovea_sim::SCENE_VERSION.into()),
            task: fovea_sim::Task::THREAD_NEEDLE,
            image_size: (64, 48),
        },
        stats,
    };
    let cfg = PolicyConfig::tiny(PolicyVariant::parse("crop+8obs").unwrap());
    let tc =
        TrainConfig { steps: 3, batch_size: 2, checkpoint_every: 3, ..TrainConfig::preset("tiny").unwrap() };
    let options = TrainOptions { device: Some(tch::Device::Cpu), ..Default::default() };
    train::train(dir, &data, cfg, tc, &options, |_| {}).unwrap();
    train::latest_checkpoint(dir).unwrap()
}

#[test]
fn cached_frame_encodings_act_as_re_encoding_does() {
    // Each frame encoded once and reused by the next chunks must give the actions of
    // re-encoding the whole history at every chunk, within float tolerance: the two paths
    // encode batches of different sizes, for which libtorch picks different convolution
    // kernels (differences of ~1e-5 measured alone, 1.5e-4 in the gaze once with the other
    // tests of this binary running beside it; a misaligned history would differ by ~1e-2, so
    // the bound is 1e-3).
    tch::set_num_threads(1);
    let run = tmp("cache-run");
    let ckpt = tiny_checkpoint(&run);
    let config = RolloutConfig {
        envs: 2,
        image_size: (64, 48),
        media_episodes: 2,
        max_steps: Some(10),
        ..Default::default()
    };
    let mut outcomes = vec![];
    for reencode in [false, true] {
        let (policy, _) = train::load_policy(&ckpt, Weights::Ema, tch::Device::Cpu).unwrap();
        let mut agent = PolicyAgent::new(policy, 2, 1)
            .unwrap()
            .with_ensemble(Some(0.01))
            .unwrap()
            .with_reencoding(reencode);
        let mut episodes = vec![];
        run_rollouts(&mut agent, TaskVariant::Adverse, &[5, 6, 7], &[5], &config, |r, media| {
            let gaze: Vec<[f32; 2]> =
                media.map_or(vec![], |m| m.frames.iter().filter_map(|(_, a)| a.gaze).collect());
            episodes.push((r, gaze));
            Ok(())
        })
        .unwrap();
        episodes.sort_by_key(|(r, _)| r.seed);
        outcomes.push(episodes);
    }
    let (cached, reencoded) = (&outcomes[0], &outcomes[1]);
    assert_eq!(cached.len(), 3);
    for ((a, ga), (b, gb)) in cached.iter().zip(reencoded) {
        assert_eq!(
            (a.seed, a.max_reward, a.sum_reward, a.steps),
            (b.seed, b.max_reward, b.sum_reward, b.steps)
        );
        let (sa, sb) = (a.actions.as_ref().unwrap(), b.actions.as_ref().unwrap());
        assert_eq!((sa.chunks, sa.gripper_histogram), (sb.chunks, sb.gripper_histogram));
        assert!((sa.mean_chunk_jump_rad - sb.mean_chunk_jump_rad).abs() < 1e-3, "{sa:?} {sb:?}");
        assert!((sa.max_chunk_jump_rad - sb.max_chunk_jump_rad).abs() < 1e-3);
        assert_eq!(ga.len(), gb.len());
        for (x, y) in ga.iter().zip(gb) {
            assert!((x[0] - y[0]).abs() < 1e-3 && (x[1] - y[1]).abs() < 1e-3, "gaze {x:?} vs {y:?}");
        }
    }
    assert_eq!(cached[0].1.len(), 10, "the media seed's gaze at every step");
    let _ = std::fs::remove_dir_all(run);
}

#[test]
fn policy_rollouts_are_reproducible_resumable_and_illustrated() {
    tch::set_num_threads(1);
    let run = tmp("run");
    let ckpt = tiny_checkpoint(&run);
    let opts = |envs, episodes| EvalOptions {
        task_variants: vec![TaskVariant::Distractors],
        episodes,
        rollout: RolloutConfig {
            envs,
            image_size: (64, 48),
            media_episodes: 1,
            max_steps: Some(12),
            ..Default::default()
        },
        device: tch::Device::Cpu,
        ..Default::default()
    };
    // Two episodes batched together, and the same two one at a time after an interruption.
    let together = tmp("together");
    let a = evaluate_checkpoint(&ckpt, &together, &opts(2, 2), |_, _, _| {}).unwrap();
    let apart = tmp("apart");
    let mut seen = 0;
    evaluate_checkpoint(&ckpt, &apart, &opts(1, 1), |_, _, _| seen += 1).unwrap();
    // A torn line from a crash must not break resumption.
    use std::io::Write;
    std::fs::OpenOptions::new()
        .append(true)
        .open(apart.join("episodes.jsonl"))
        .unwrap()
        .write_all(b"{\"variant\":")
        .unwrap();
    let b = evaluate_checkpoint(&ckpt, &apart, &opts(1, 2), |_, _, _| seen += 1).unwrap();
    assert_eq!(seen, 2, "the resumed evaluation ran only the missing episode");
    let key = |p: &Path| {
        let mut v: Vec<_> = read_episodes(&p.join("episodes.jsonl"))
            .into_iter()
            .map(|r| (r.seed, r.max_reward, r.sum_reward, r.steps))
            .collect();
        v.sort();
        v
    };
    assert_eq!(key(&together), key(&apart), "batching must not change a rollout");
    // A rerun with nothing left to do adds no producer: the rollouts are the earlier binary's.
    let info_path = together.join("eval.json");
    let mut info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    info["produced_by"][0]["commit"] = "an-earlier-binary".into();
    std::fs::write(&info_path, serde_json::to_string(&info).unwrap()).unwrap();
    evaluate_checkpoint(&ckpt, &together, &opts(2, 2), |_, _, _| panic!("nothing to roll out")).unwrap();
    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&info_path).unwrap()).unwrap();
    let producers = info["produced_by"].as_array().unwrap();
    assert_eq!((producers.len(), producers[0]["commit"].as_str()), (1, Some("an-earlier-binary")));
    assert_eq!(a.aggregates[0].episodes, 2);
    assert_eq!(b.aggregates[0].episodes, 2);
    assert_eq!(key(&together)[0].3, 12);
    // Media: the frame strip and the crop history of the first seed.
    for kind in ["frames", "crops"] {
        let f = together.join(format!("media/distractors-2000000-{kind}.png"));
        assert!(f.is_file(), "{} missing", f.display());
    }
    // Another checkpoint into the same folder is refused.
    let other = evaluate_checkpoint(
        &ckpt,
        &together,
        &EvalOptions { weights: Weights::Live, ..opts(2, 2) },
        |_, _, _| {},
    );
    assert!(other.unwrap_err().to_string().contains("choose another --out"));
    // A tuning-seed range with temporal ensembling, a chunk predicted every step.
    let tuning = tmp("tuning");
    let ranged = EvalOptions {
        seed_range: Some((7, 8)),
        ensemble: Some(0.01),
        execute: 1,
        noise_scale: Some(0.0),
        ..opts(2, 99)
    };
    let s = evaluate_checkpoint(&ckpt, &tuning, &ranged, |_, _, _| {}).unwrap();
    assert_eq!(s.aggregates[0].episodes, 2, "the range, not --episodes");
    let mut seeds: Vec<u64> = read_episodes(&tuning.join("episodes.jsonl")).iter().map(|r| r.seed).collect();
    seeds.sort();
    assert_eq!(seeds, vec![7, 8]);
    assert_eq!(
        (s.info.seeds.as_deref(), s.info.ensemble, s.info.noise_scale),
        (Some("7..8"), Some(0.01), Some(0.0))
    );
    let stats = read_episodes(&tuning.join("episodes.jsonl"))[0]
        .actions
        .clone()
        .expect("policy episodes are instrumented");
    assert_eq!(stats.chunks, 12, "a chunk per step with --execute 1");
    assert_eq!(stats.gripper_histogram.iter().flatten().sum::<u32>(), 2 * 12);
    // Two shards merged are the unsharded evaluation, episode for episode.
    let whole = tmp("whole");
    let w =
        evaluate_checkpoint(&ckpt, &whole, &EvalOptions { videos: 2, ..opts(2, 3) }, |_, _, _| {}).unwrap();
    let shard = |k| EvalOptions { shard: Some(Shard { index: k, count: 2 }), videos: 2, ..opts(1, 3) };
    let parts = [tmp("shard1"), tmp("shard2")];
    for (k, dir) in [1, 2].into_iter().zip(&parts) {
        let s = evaluate_checkpoint(&ckpt, dir, &shard(k), |_, _, _| {}).unwrap();
        assert_eq!(s.aggregates[0].episodes, [2, 1][k - 1], "shard {k}/2 of 3 seeds");
        assert_eq!(s.info.shard.as_deref(), Some(if k == 1 { "1/2" } else { "2/2" }));
    }
    let merged = tmp("merged");
    let err = merge_evaluations(&merged, &parts[..1]).unwrap_err().to_string();
    assert!(err.contains("each once"), "{err}");
    let err = merge_evaluations(&merged, &[parts[0].clone(), whole.clone()]).unwrap_err().to_string();
    assert!(err.contains("is not a shard"), "{err}");
    let m = merge_evaluations(&merged, &parts).unwrap();
    let sorted = |p: &Path| {
        let mut v = read_episodes(&p.join("episodes.jsonl"));
        v.sort_by_key(|r| r.seed);
        v
    };
    assert_eq!(sorted(&merged), sorted(&whole));
    assert_eq!((m.info.clone(), m.aggregates.clone()), (w.info.clone(), w.aggregates.clone()));
    let read = |p: &Path, f: &str| std::fs::read_to_string(p.join(f)).unwrap();
    assert_eq!(read(&merged, "eval_info.json"), read(&whole, "eval_info.json"));
    assert_eq!(read(&merged, "eval.json"), read(&whole, "eval.json"));
    assert!(merged.join("media/distractors-2000000-frames.png").is_file(), "the shards' media");
    assert!(!merged.join("media/distractors-2000001-frames.png").exists(), "strips of the first seed only");
    for seed in [2000000, 2000001] {
        let video = merged.join(format!("media/distractors-{seed}.mp4"));
        assert!(std::fs::metadata(&video).map(|m| m.len() > 1000).unwrap_or(false), "{}", video.display());
    }
    assert!(!merged.join("media/distractors-2000002.mp4").exists(), "videos of the first two seeds only");
    // Refused: merging into a part, into a folder that holds something, and an unfinished shard.
    let err = merge_evaluations(&parts[0], &parts).unwrap_err().to_string();
    assert!(err.contains("one of the parts"), "{err}");
    assert!(merge_evaluations(&merged, &parts).unwrap_err().to_string().contains("exists"));
    let cut = tmp("cut");
    std::fs::create_dir_all(&cut).unwrap();
    for f in ["eval.json", "episodes.jsonl"] {
        std::fs::copy(parts[1].join(f), cut.join(f)).unwrap();
    }
    std::fs::write(cut.join("episodes.jsonl"), "").unwrap();
    let err =
        merge_evaluations(&tmp("cut-merged"), &[parts[0].clone(), cut.clone()]).unwrap_err().to_string();
    assert!(err.contains("holds 0 of its 1"), "{err}");
    let info: serde_json::Value = serde_json::from_str(&read(&merged, "eval_info.json")).unwrap();
    assert_eq!(info["per_episode"].as_array().unwrap().len(), 3);
    assert_eq!(info["per_task_variant"][0]["task_variant"], "distractors");
    assert_eq!(info["video_paths"][1], "media/distractors-2000001.mp4");
    for d in [run, together, apart, tuning, whole, merged, cut, parts[0].clone(), parts[1].clone()] {
        let _ = std::fs::remove_dir_all(d);
    }
}
