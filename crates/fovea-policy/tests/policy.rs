//! The policy end to end on synthetic data: sizes, learning, checkpoints, resumption, errors.

use fovea_data::windows::{Batch, FrameCache};
use fovea_policy::config::{DenoiserHead, PolicyConfig, PolicyVariant, TrainConfig};
use fovea_policy::model::{gaze_from_crop_frame, gaze_to_crop_frame, BatchTensors, NormStats, Policy};
use fovea_policy::train::{self, DatasetInfo, TrainError, TrainOptions, Weights};
use fovea_sim::Camera;
use tch::{Device, Kind, Tensor};

/// torch's generator is global to the process: tests that draw from it run one at a time so
/// that each sees only its own seeds.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

fn stats() -> NormStats {
    NormStats {
        state_min: vec![-1.0; 21],
        state_max: vec![1.0; 21],
        action_min: vec![-1.0; 21],
        action_max: vec![1.0; 21],
        ..Default::default()
    }
}

/// Episodes whose image shows a bright square at the gaze point, moving smoothly; the state
/// follows a smooth path and the action is the next state.
fn synthetic_cache(episodes: usize, len: usize, (h, w): (usize, usize)) -> FrameCache {
    let mut c = FrameCache {
        camera: Camera::ZedLeft,
        image_size: (w as u32, h as u32),
        images: vec![],
        states: vec![],
        actions: vec![],
        gaze: Some(vec![]),
        env_state_dim: 0,
        env_states: vec![],
        episodes: vec![],
    };
    for e in 0..episodes {
        c.episodes.push((c.len(), len));
        for f in 0..len {
            let phase = e as f32 * 1.3 + f as f32 * 0.05;
            let (gx, gy) = (0.6 * phase.sin(), 0.5 * (1.7 * phase).cos());
            let (px, py) = (((gx + 1.0) / 2.0 * w as f32) as i64, ((gy + 1.0) / 2.0 * h as f32) as i64);
            for y in 0..h as i64 {
                for x in 0..w as i64 {
                    let inside = (x - px).abs() <= 3 && (y - py).abs() <= 3;
                    let v = if inside { 250 } else { ((x * 3 + y * 2) % 40) as u8 + 20 };
                    c.images.extend([v, v / 2, 255 - v]);
                }
            }
            let state = |k: f32| (0..21).map(move |j| 0.8 * (k * 0.07 + j as f32 * 0.3 + e as f32).sin());
            c.states.extend(state(f as f32));
            c.actions.extend(state(f as f32 + 1.0));
            c.gaze.as_mut().expect("built with gaze").extend([gx, gy]);
        }
    }
    c
}

fn info(cache: &FrameCache, has_gaze: bool) -> DatasetInfo {
    DatasetInfo {
        path: "synthetic".into(),
        episodes: cache.episodes.len(),
        frames: cache.len(),
        has_gaze,
        scene_version: None,
        task: fovea_sim::Task::THREAD_NEEDLE,
        image_size: cache.image_size,
    }
}

fn data(cache: &FrameCache, has_gaze: bool) -> train::TrainData<'_> {
    train::TrainData { cache, dataset: info(cache, has_gaze), stats: stats() }
}

fn tiny(variant: &str) -> PolicyConfig {
    PolicyConfig::tiny(PolicyVariant::parse(variant).unwrap())
}

fn one_batch(cache: &FrameCache, config: &PolicyConfig, picks: &[(usize, usize)]) -> BatchTensors {
    let mut b = Batch::default();
    cache.fill_batch(&train::window_spec(config), picks, &mut b);
    BatchTensors::from_batch(&b, config.variant.history as i64, config.chunk, config.image_size, Device::Cpu)
}

#[test]
fn paper_preset_has_the_papers_size() {
    let _serial = serial();
    tch::set_num_threads(1);
    let mut counts = vec![];
    for name in ["crop+8obs", "crop+1obs", "8obs", "1obs", "downscaled+1obs"] {
        let p = Policy::new(PolicyConfig::paper(PolicyVariant::parse(name).unwrap()), &stats(), Device::Cpu)
            .unwrap();
        counts.push((name, p.parameter_count()));
    }
    eprintln!("paper parameter counts: {counts:?}");
    let crop8 = counts[0].1;
    // SPEC §5: "about 55 M parameters".
    assert!((50_000_000..60_000_000).contains(&crop8), "crop+8obs has {crop8} parameters");
    // Full-image variants have no UNet (≈ 14 M fewer).
    assert!(counts[3].1 < crop8 - 10_000_000);
    // The paper's head is one Linear 512→21; DiT's final layer adds its modulation
    // (Linear 512 → 2·512, 525 312 parameters).
    let with_head = |head| {
        let cfg = PolicyConfig { head, ..PolicyConfig::paper(PolicyVariant::parse("crop+8obs").unwrap()) };
        Policy::new(cfg, &stats(), Device::Cpu).unwrap()
    };
    let (linear, adaln) = (with_head(DenoiserHead::Linear), with_head(DenoiserHead::FinalAdaln));
    assert_eq!(linear.parameter_count(), crop8, "the paper preset has the paper's head");
    assert_eq!(adaln.parameter_count() - crop8, 2 * 512 * 512 + 2 * 512);
    let breakdown = linear.parameter_breakdown();
    assert_eq!(breakdown.iter().map(|(_, n)| n).sum::<i64>(), crop8, "{breakdown:?}");
    assert_eq!(breakdown.iter().find(|(m, _)| *m == "head").unwrap().1, 512 * 21 + 21);
    assert_eq!(breakdown.iter().find(|(m, _)| *m == "state MLP").unwrap().1, 21 * 21 + 21);
    assert_eq!(breakdown.iter().find(|(m, _)| *m == "action input").unwrap().1, 21 * 512 + 512);
}

#[test]
fn gaze_frames_by_hand() {
    // A 240×320 image, a 228×304 crop at (top 6, left 8): the image centre (0, 0) is pixel
    // (160, 120), which is crop pixel (152, 114): the crop's centre → (0, 0).
    let g = Tensor::from_slice(&[0.0f32, 0.0, -1.0, -1.0]).view([2, 2]);
    let c = gaze_to_crop_frame(&g, (240, 320), (228, 304), (6, 8));
    let v: Vec<f32> = c.view([-1]).try_into().unwrap();
    assert!(v[0].abs() < 1e-6 && v[1].abs() < 1e-6);
    // The image's top-left corner is 8 px left of the crop's: x = −1 − 2·8/304.
    assert!((v[2] - (-1.0 - 16.0 / 304.0)).abs() < 1e-6, "{v:?}");
    assert!((v[3] - (-1.0 - 12.0 / 228.0)).abs() < 1e-6);
    // Off-centre crops shift it; the inverse returns.
    let c = gaze_to_crop_frame(&g, (240, 320), (228, 304), (0, 16));
    let back = gaze_from_crop_frame(&c, (240, 320), (228, 304), (0, 16));
    assert!((back - g).abs().max().double_value(&[]) < 1e-6);
}

#[test]
fn a_fresh_policy_predicts_zero_velocity_and_every_variant_runs() {
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(2, 30, (48, 64));
    for name in PolicyVariant::PAPER {
        // The paper's head: a random Linear, so any finite velocity.
        tch::manual_seed(0);
        let cfg = tiny(name);
        let p = Policy::new(cfg.clone(), &stats(), Device::Cpu).unwrap();
        let batch = one_batch(&cache, &cfg, &[(0, 5), (1, 20)]);
        assert!(p.loss(&batch, Some((1, 2)), false).total.double_value(&[]).is_finite(), "{name}");
        let out = p.act(&batch.window_images(), &batch.states, None);
        assert_eq!(out.actions.size(), vec![2, 16, 21]);
        assert!(out.actions.isfinite().all().int64_value(&[]) == 1, "{name}");
        // DiT's final layer, zero-initialised: zero velocity.
        tch::manual_seed(0);
        let cfg = PolicyConfig { head: DenoiserHead::FinalAdaln, ..tiny(name) };
        let p = Policy::new(cfg.clone(), &stats(), Device::Cpu).unwrap();
        // The zero-initialised output layer: the loss is E|x₁ − ε|², whatever the input.
        let losses = p.loss(&batch, Some((1, 2)), false);
        assert!(losses.flow.double_value(&[]) > 0.5, "{name}");
        assert_eq!(losses.gaze.double_value(&[]) > 0.0, cfg.variant.uses_gaze(), "{name}");
        let out = p.act(&batch.window_images(), &batch.states, None);
        assert_eq!(out.actions.size(), vec![2, 16, 21]);
        // Zero velocity: the chunk is the (clamped, unnormalised) initial noise — within range.
        assert!(out.actions.abs().max().double_value(&[]) <= 1.0 + 1e-6);
        assert_eq!(out.gaze.is_some(), cfg.variant.uses_gaze());
        if let Some(h) = out.heatmap {
            assert_eq!(h.size(), vec![2, cfg.variant.history as i64, 12, 16]);
            let sums = h.sum_dim_intlist([2i64, 3].as_slice(), false, Kind::Float);
            assert!((sums - 1.0).abs().max().double_value(&[]) < 1e-5);
        }
    }
}

#[test]
fn a_tiny_policy_overfits_one_batch() {
    let _serial = serial();
    tch::set_num_threads(1);
    tch::manual_seed(0);
    let cache = synthetic_cache(2, 40, (48, 64));
    let cfg = PolicyConfig { feature_dropout: 0.0, state_dropout: 0.0, ..tiny("crop+1obs") };
    let policy = Policy::new(cfg.clone(), &stats(), Device::Cpu).unwrap();
    let batch = one_batch(&cache, &cfg, &[(0, 3), (0, 17), (1, 8), (1, 30)]);
    let before = train::probe_loss(&policy, &batch, 16, 100);
    let mut opt = fovea_policy::optim::AdamW::new(
        &policy.vs,
        fovea_policy::optim::AdamWConfig { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 },
    );
    for step in 0..400 {
        tch::manual_seed(step);
        let mut grads = opt.gradients(&policy.loss(&batch, None, false).total);
        fovea_policy::optim::clip_grad_norm(&mut grads, 1.0);
        opt.step(&grads, 2e-3);
    }
    let after = train::probe_loss(&policy, &batch, 16, 100);
    eprintln!("probe loss {before:.4} → {after:.4}");
    assert!(after * 10.0 < before, "loss fell only from {before} to {after}");
}

#[test]
fn flow_matching_learns_a_2d_distribution() {
    // A small MLP velocity field trained with the policy's flow functions on a 2-D Gaussian
    // N((2, −1), diag(0.5², 0.2²)); 6 Euler steps must reproduce its moments.
    use fovea_policy::ops::{euler_sample, flow_point, flow_target, sinusoidal_embedding};
    use tch::nn::{self, Module};
    let _serial = serial();
    tch::set_num_threads(1);
    tch::manual_seed(3);
    let vs = nn::VarStore::new(Device::Cpu);
    let r = vs.root();
    let net = nn::seq()
        .add(nn::linear(&r / "l1", 2 + 16, 128, Default::default()))
        .add_fn(|x| x.gelu("none"))
        .add(nn::linear(&r / "l2", 128, 128, Default::default()))
        .add_fn(|x| x.gelu("none"))
        .add(nn::linear(&r / "l3", 128, 2, Default::default()));
    let velocity = |x: &Tensor, t: &Tensor| {
        let (b, k, a) = x.size3().unwrap();
        let inp = Tensor::cat(&[x.reshape([b, k * a]), sinusoidal_embedding(t, 16)], 1);
        net.forward(&inp).reshape([b, k, a])
    };
    let mean = Tensor::from_slice(&[2.0f32, -1.0]).view([1, 1, 2]);
    let std = Tensor::from_slice(&[0.5f32, 0.2]).view([1, 1, 2]);
    let mut opt = fovea_policy::optim::AdamW::new(
        &vs,
        fovea_policy::optim::AdamWConfig { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 },
    );
    for _ in 0..1500 {
        let x1 = Tensor::randn([256, 1, 2], (Kind::Float, Device::Cpu)) * &std + &mean;
        let noise = x1.randn_like();
        let t = Tensor::rand([256], (Kind::Float, Device::Cpu));
        let loss = (velocity(&flow_point(&x1, &noise, &t), &t) - flow_target(&x1, &noise))
            .square()
            .mean(Kind::Float);
        let grads = opt.gradients(&loss);
        opt.step(&grads, 3e-3);
    }
    let moments = |steps: usize| {
        tch::manual_seed(9);
        let x = tch::no_grad(|| {
            euler_sample(&Tensor::randn([4000, 1, 2], (Kind::Float, Device::Cpu)), steps, velocity)
                .view([-1, 2])
        });
        let m: Vec<f32> = x.mean_dim([0i64].as_slice(), false, Kind::Float).try_into().unwrap();
        let s: Vec<f32> = x.std_dim([0i64].as_slice(), true, false).try_into().unwrap();
        (m, s)
    };
    // Euler's own error, by hand: the exact velocity of N(0, 1) → N(μ, σ²) on straight paths
    // is linear, v = a(t)·(x − t·μ) + μ with a(t) = (tσ² − (1 − t))/(t²σ² + (1 − t)²); each
    // step multiplies the spread by 1 + a(t)/n. With 6 steps σ = 0.5 comes out as 0.389.
    let euler_std = |sigma: f64, n: usize| {
        (0..n).fold(1.0, |s, k| {
            let t = k as f64 / n as f64;
            let a = (t * sigma * sigma - (1.0 - t)) / (t * t * sigma * sigma + (1.0 - t).powi(2));
            s * (1.0 + a / n as f64)
        })
    };
    assert!((euler_std(0.5, 6) - 0.389).abs() < 1e-3);
    let (m6, s6) = moments(6);
    let (m60, s60) = moments(60);
    eprintln!("6 steps: mean {m6:?} std {s6:?}; 60 steps: mean {m60:?} std {s60:?}");
    for (m, s, n) in [(&m6, &s6, 6), (&m60, &s60, 60)] {
        assert!((m[0] - 2.0).abs() < 0.1 && (m[1] + 1.0).abs() < 0.1, "{n} steps: mean {m:?}");
        for (j, sigma) in [0.5, 0.2].into_iter().enumerate() {
            let expected = euler_std(sigma, n);
            assert!(
                (s[j] as f64 - expected).abs() < 0.05,
                "{n} steps: std {s:?}, Euler predicts {expected:.3}"
            );
        }
    }
    // With enough steps the samples match the distribution itself.
    assert!((s60[0] - 0.5).abs() < 0.06 && (s60[1] - 0.2).abs() < 0.05, "std {s60:?}");
}

fn train_cfg(steps: u64) -> TrainConfig {
    TrainConfig {
        steps,
        batch_size: 4,
        warmup_steps: 3,
        checkpoint_every: 5,
        log_every: 1,
        ..TrainConfig::preset("tiny").unwrap()
    }
}

fn metrics(run: &std::path::Path) -> Vec<train::StepMetrics> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn losses(run: &std::path::Path) -> Vec<(u64, f64)> {
    metrics(run).iter().map(|m| (m.step, m.loss)).collect()
}

#[test]
fn resume_continues_the_same_loss_curve_and_checkpoints_reload() {
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(3, 30, (48, 64));
    let tmp = std::env::temp_dir().join(format!("fovea-policy-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let cpu = TrainOptions { device: Some(Device::Cpu), ..Default::default() };
    let cfg = tiny("crop+8obs");

    // The uninterrupted run keeps only multiples of 4 and the newest: checkpoints at 5, 10, 12
    // leave 12 alone, and its losses are those of a run that keeps everything (below).
    let whole = tmp.join("whole");
    let keep_few = TrainOptions { keep_every: Some(4), ..cpu.clone() };
    let s = train::train(&whole, &data(&cache, true), cfg.clone(), train_cfg(12), &keep_few, |_| {}).unwrap();
    assert_eq!(s.steps, 12);
    assert_eq!(train::list_checkpoints(&whole), [whole.join("checkpoints/000012")]);
    assert_eq!(std::fs::read_dir(whole.join("checkpoints")).unwrap().count(), 2, "000012 and latest only");
    let part = tmp.join("part");
    let first = TrainOptions { stop_after: Some(7), ..cpu.clone() };
    train::train(&part, &data(&cache, true), cfg.clone(), train_cfg(12), &first, |_| {}).unwrap();
    // Without --resume an existing run is refused.
    let again = train::train(&part, &data(&cache, true), cfg.clone(), train_cfg(12), &cpu, |_| {});
    assert!(again.unwrap_err().to_string().contains("--resume"));
    // Simulate a crash after step 7's checkpoint: a half-written checkpoint and extra metrics.
    std::fs::create_dir_all(part.join("checkpoints/.tmp-000009")).unwrap();
    let resume = TrainOptions { resume: true, ..cpu.clone() };
    train::train(&part, &data(&cache, true), cfg.clone(), train_cfg(12), &resume, |_| {}).unwrap();
    assert!(!part.join("checkpoints/.tmp-000009").exists());
    let (a, b) = (losses(&whole), losses(&part));
    assert_eq!(a.len(), 12);
    assert_eq!(a, b, "a resumed run must repeat the uninterrupted loss curve exactly");
    assert_eq!(
        train::list_checkpoints(&part)
            .iter()
            .map(|p| p.file_name().unwrap().to_str().unwrap().to_string())
            .collect::<Vec<_>>(),
        ["000005", "000007", "000010", "000012"]
    );

    // Save → load → identical outputs, for both weight sets; EMA differs from live weights.
    let batch = one_batch(&cache, &cfg, &[(0, 10), (2, 29)]);
    let act = |p: &Policy| {
        tch::manual_seed(5);
        p.act(&batch.window_images(), &batch.states, None).actions
    };
    let (live_a, _) = train::load_policy(&whole, Weights::Live, Device::Cpu).unwrap();
    let (live_b, info_b) =
        train::load_policy(&part.join("checkpoints/000012"), Weights::Live, Device::Cpu).unwrap();
    assert_eq!(info_b.step, 12);
    assert!(act(&live_a).equal(&act(&live_b)));
    let (ema, _) = train::load_policy(&whole, Weights::Ema, Device::Cpu).unwrap();
    assert!(!act(&ema).equal(&act(&live_a)));
    assert_eq!(ema.norm_stats(), stats());

    // Resuming as another variant is refused and changes nothing.
    let other = train::train(&part, &data(&cache, true), tiny("crop+1obs"), train_cfg(20), &resume, |_| {});
    assert!(other.unwrap_err().to_string().contains("same model"));
    assert_eq!(losses(&part).len(), 12);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn bad_input_is_refused_with_a_reason() {
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(1, 20, (48, 64));
    let tmp = std::env::temp_dir().join(format!("fovea-policy-bad-{}", std::process::id()));
    let cpu = TrainOptions { device: Some(Device::Cpu), ..Default::default() };
    let run = |cfg: PolicyConfig, c: &FrameCache, gaze: bool, st: &NormStats, name: &str| {
        train::train(
            &tmp.join(name),
            &train::TrainData { cache: c, dataset: info(c, gaze), stats: st.clone() },
            cfg,
            train_cfg(3),
            &cpu,
            |_| {},
        )
    };
    let e = run(tiny("crop+8obs"), &cache, false, &stats(), "nogaze").unwrap_err();
    assert!(e.to_string().contains("no left_eye"), "{e}");
    assert!(run(tiny("8obs"), &cache, false, &stats(), "nogaze-ok").is_ok());
    let small = synthetic_cache(1, 20, (24, 32));
    let e = run(tiny("1obs"), &small, false, &stats(), "size").unwrap_err();
    assert!(e.to_string().contains("cached at"), "{e}");
    let short = NormStats { state_min: vec![0.0; 14], ..stats() };
    assert!(run(tiny("1obs"), &cache, false, &short, "stats").unwrap_err().to_string().contains("needs 21"));
    // A NaN in the data: a clear error, and the run keeps no checkpoint from it.
    let mut poisoned = cache.clone();
    poisoned.actions.iter_mut().for_each(|a| *a = f32::NAN);
    let e = run(tiny("1obs"), &poisoned, false, &stats(), "nan").unwrap_err();
    assert!(matches!(e, TrainError::NonFinite { step: 1, .. }), "{e}");
    assert!(train::list_checkpoints(&tmp.join("nan")).is_empty());
    assert!(train::load_policy(&tmp.join("nan"), Weights::Ema, Device::Cpu)
        .unwrap_err()
        .to_string()
        .contains("without checkpoints"));
    assert!(train::load_policy(&tmp.join("missing"), Weights::Ema, Device::Cpu)
        .unwrap_err()
        .to_string()
        .contains("neither"));
    let _ = std::fs::remove_dir_all(&tmp);
}

/// Loss and every parameter's gradient of `batch` at a fixed seed.
fn loss_and_gradients(p: &Policy, batch: &BatchTensors) -> (f64, Vec<(String, Tensor)>) {
    tch::manual_seed(11);
    for v in p.vs.trainable_variables() {
        let mut g = v.grad();
        if g.defined() {
            let _ = g.zero_();
        }
    }
    let l = p.loss(batch, Some((1, 2)), false);
    l.total.backward();
    let mut grads: Vec<(String, Tensor)> =
        p.vs.variables()
            .into_iter()
            .filter(|(_, v)| v.requires_grad())
            .map(|(n, v)| (n, v.grad().copy()))
            .collect();
    grads.sort_by(|a, b| a.0.cmp(&b.0));
    (l.total.double_value(&[]), grads)
}

#[test]
fn the_optimiser_gets_the_gradients_that_backward_accumulates() {
    // AdamW::gradients hands the engine's gradients over instead of adding them into zeroed
    // `.grad` buffers: the same numbers bit for bit (0 + g = g), so training is unchanged.
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(2, 40, (48, 64));
    for name in ["crop+8obs", "1obs"] {
        let cfg = tiny(name);
        tch::manual_seed(3);
        let p = Policy::new(cfg.clone(), &stats(), Device::Cpu).unwrap();
        let batch = one_batch(&cache, &cfg, &[(0, 3), (0, 17), (1, 8), (1, 30)]);
        let (_, accumulated) = loss_and_gradients(&p, &batch);
        let opt = fovea_policy::optim::AdamW::new(
            &p.vs,
            fovea_policy::optim::AdamWConfig { beta1: 0.9, beta2: 0.999, eps: 1e-8, weight_decay: 0.0 },
        );
        tch::manual_seed(11);
        let handed = opt.gradients(&p.loss(&batch, Some((1, 2)), false).total);
        assert_eq!(handed.len(), accumulated.len(), "{name}");
        for (((n, a), (m, _)), g) in accumulated.iter().zip(opt.params()).zip(&handed) {
            assert_eq!(n, m, "{name}: the same variable order");
            assert!(g.defined(), "{name}: {n} has a gradient");
            assert!(a.equal(g), "{name}: the gradient of {n} differs");
        }
    }
}

#[test]
fn shared_frames_give_the_per_window_loss_and_gradients() {
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(2, 40, (48, 64));
    for name in ["crop+8obs", "8obs", "downscaled+8obs"] {
        let tolerance = 1e-4;
        let cfg = tiny(name);
        tch::manual_seed(3);
        let p = Policy::new(cfg.clone(), &stats(), Device::Cpu).unwrap();
        // Two strips of 4 windows 3 frames apart: 2 · (4 + 7) = 22 distinct frames for 32 slots.
        let picks: Vec<(usize, usize)> = [cache.strip(0, 20, 4, 3), cache.strip(1, 30, 4, 3)].concat();
        let shared = one_batch(&cache, &cfg, &picks);
        assert_eq!(shared.frames.size()[0], 22, "{name}");
        let (b, t) = (picks.len() as i64, cfg.variant.history as i64);
        let (h, w) = cfg.image_size;
        let per_window = BatchTensors {
            frames: shared.window_images().view([b * t, h, w, 3]),
            frame_index: Tensor::arange(b * t, (Kind::Int64, Device::Cpu)).view([b, t]),
            states: shared.states.shallow_clone(),
            env_states: shared.env_states.shallow_clone(),
            gaze: shared.gaze.as_ref().map(Tensor::shallow_clone),
            actions: shared.actions.shallow_clone(),
            action_pad: shared.action_pad.shallow_clone(),
        };
        let (la, ga) = loss_and_gradients(&p, &shared);
        let (lb, gb) = loss_and_gradients(&p, &per_window);
        assert!((la - lb).abs() < tolerance / 10.0 * la.abs().max(1.0), "{name}: loss {la} vs {lb}");
        assert_eq!(ga.len(), gb.len());
        for ((n, x), (_, y)) in ga.iter().zip(&gb) {
            let scale = y.abs().max().double_value(&[]).max(1e-6);
            let diff = (x - y).abs().max().double_value(&[]);
            assert!(diff <= tolerance * scale, "{name}: gradient of {n} differs by {diff} (scale {scale})");
        }
    }
}

#[test]
fn strips_and_a_validation_split_train_and_log_the_held_out_loss() {
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(4, 30, (48, 64));
    let tmp = std::env::temp_dir().join(format!("fovea-policy-strips-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let cpu = TrainOptions { device: Some(Device::Cpu), ..Default::default() };
    let cfg = TrainConfig { strip_length: 2, validation_fraction: 0.25, validate_every: 3, ..train_cfg(6) };
    let policy = PolicyConfig { unet_batch_over_frames: true, ..tiny("crop+8obs") };
    train::train(&tmp, &data(&cache, true), policy, cfg.clone(), &cpu, |_| {}).unwrap();
    let metrics = metrics(&tmp);
    let validated: Vec<u64> = metrics.iter().filter(|m| m.val_loss.is_some()).map(|m| m.step).collect();
    assert_eq!(validated, vec![3, 6]);
    assert!(metrics.iter().all(|m| m.val_loss.is_none_or(|v| v.is_finite() && v > 0.0)));
    // A batch that is not a whole number of strips is refused with the fix.
    let odd = TrainConfig { strip_length: 3, ..cfg };
    let err = train::train(&tmp.join("odd"), &data(&cache, true), tiny("crop+8obs"), odd, &cpu, |_| {});
    assert!(err.unwrap_err().to_string().contains("--strip-length"));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn the_state_only_bound_trains_on_environment_states_and_acts_without_images() {
    let _serial = serial();
    tch::set_num_threads(1);
    let mut cache = synthetic_cache(2, 30, (48, 64));
    cache.env_state_dim = 3;
    cache.env_states = (0..cache.len() * 3).map(|i| (i as f32 * 0.01).sin()).collect();
    let with_env =
        |n: usize| NormStats { env_state_min: vec![-1.0; n], env_state_max: vec![1.0; n], ..stats() };
    let data = train::TrainData { cache: &cache, dataset: info(&cache, false), stats: with_env(3) };
    let tmp = std::env::temp_dir().join(format!("fovea-policy-state-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let cpu = TrainOptions { device: Some(Device::Cpu), ..Default::default() };
    let cfg = PolicyConfig { env_state_dim: 3, ..tiny("state+8obs") };
    train::train(&tmp, &data, cfg.clone(), train_cfg(4), &cpu, |_| {}).unwrap();
    let (p, _) = train::load_policy(&tmp, Weights::Ema, Device::Cpu).unwrap();
    assert_eq!(p.norm_stats().env_state_min, vec![-1.0; 3], "the range is saved with the weights");
    let batch = one_batch(&cache, &cfg, &[(0, 10), (1, 3)]);
    assert_eq!(batch.env_states.size(), vec![2, 8, 3]);
    let out = p.act(&batch.window_images(), &batch.states, Some(&batch.env_states));
    assert_eq!(out.actions.size(), vec![2, 16, 21]);
    assert!(out.gaze.is_none() && out.crops.is_none());
    // The environment state changes the actions: it is an input.
    let a = p.act_from_noise(
        &batch.window_images(),
        &batch.states,
        Some(&batch.env_states),
        &out.actions.zeros_like(),
    );
    let b = p.act_from_noise(
        &batch.window_images(),
        &batch.states,
        Some(&(&batch.env_states + 0.5)),
        &out.actions.zeros_like(),
    );
    assert!(!a.actions.equal(&b.actions));
    // A state variant whose length differs from the dataset's is refused.
    let wrong = PolicyConfig { env_state_dim: 5, ..tiny("state+8obs") };
    let data = train::TrainData {
        cache: &cache,
        dataset: info(&cache, false),
        stats: NormStats { env_state_min: vec![-1.0; 5], env_state_max: vec![1.0; 5], ..stats() },
    };
    let err = train::train(&tmp.join("wrong"), &data, wrong, train_cfg(2), &cpu, |_| {});
    assert!(err.unwrap_err().to_string().contains("environment-state"));
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_weights_file_runs_the_checkpoint_it_was_exported_from() {
    use fovea_policy::weights_file::{self, StorageDtype};
    let _serial = serial();
    tch::set_num_threads(1);
    let cache = synthetic_cache(2, 30, (48, 64));
    let tmp = std::env::temp_dir().join(format!("fovea-policy-export-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    let cpu = TrainOptions { device: Some(Device::Cpu), ..Default::default() };
    let cfg = tiny("crop+8obs");
    train::train(&tmp.join("run"), &data(&cache, true), cfg.clone(), train_cfg(5), &cpu, |_| {}).unwrap();
    let ckpt = tmp.join("run/checkpoints/000005");
    let batch = one_batch(&cache, &cfg, &[(0, 10), (1, 29)]);
    let act = |p: &Policy| {
        tch::manual_seed(5);
        p.act(&batch.window_images(), &batch.states, None).actions
    };
    let (ema, _) = train::load_policy(&ckpt, Weights::Ema, Device::Cpu).unwrap();

    let f32_file = tmp.join("f32.safetensors");
    weights_file::export(&ckpt, Weights::Ema, StorageDtype::F32, &f32_file).unwrap();
    let (exact, info) = train::load_policy(&f32_file, Weights::Ema, Device::Cpu).unwrap();
    assert_eq!(info.step, 5);
    assert!(act(&exact).equal(&act(&ema)), "float32 is a lossless copy");

    let f16_file = tmp.join("f16.safetensors");
    let written = weights_file::export(&ckpt, Weights::Ema, StorageDtype::F16, &f16_file).unwrap();
    assert_eq!((written.weights, written.dtype), (Weights::Ema, StorageDtype::F16));
    let read = weights_file::read_info(&f16_file).unwrap();
    assert_eq!(read.dataset, info_of_run(&tmp.join("run")), "the dataset record travels with the weights");
    let (half, _) = weights_file::load(&f16_file, Device::Cpu).unwrap();
    assert_eq!(half.norm_stats(), stats(), "buffers stay float32");
    let gap = (act(&half) - act(&ema)).abs().max().double_value(&[]);
    assert!(gap > 0.0 && gap < 0.05, "float16 weights move the actions a little, not much: {gap}");
    let (size16, size32) =
        (std::fs::metadata(&f16_file).unwrap().len(), std::fs::metadata(&f32_file).unwrap().len());
    assert!(size16 * 10 < size32 * 6, "float16 halves the file: {size16} vs {size32} bytes");
    // The same checkpoint gives the same bytes.
    let again = tmp.join("again.safetensors");
    weights_file::export(&ckpt, Weights::Ema, StorageDtype::F16, &again).unwrap();
    assert_eq!(std::fs::read(&again).unwrap(), std::fs::read(&f16_file).unwrap());

    // A safetensors file without fovea's metadata is refused with what to do.
    let bare = tmp.join("bare.safetensors");
    ema.vs.save(&bare).unwrap();
    let err = train::load_policy(&bare, Weights::Ema, Device::Cpu).unwrap_err().to_string();
    assert!(err.contains("fovea policy export"), "{err}");
    let _ = std::fs::remove_dir_all(&tmp);
}

fn info_of_run(run: &std::path::Path) -> DatasetInfo {
    train::read_run_info(run).unwrap().dataset
}
