//! The scripted expert through the real env: success on a handful of seeds per variant, and
//! deterministic, in-range synthetic gaze that looks ahead of the hands.

use fovea_sim::expert::{run_scripted_episode, EpisodeSummary};
use fovea_sim::gaze::GazeConfig;
use fovea_sim::{Env, EnvConfig, TaskVariant};

fn run(env: &mut Env, seed: u64, variant: TaskVariant) -> (EpisodeSummary, Vec<[f32; 4]>) {
    let mut gaze = Vec::new();
    let summary = run_scripted_episode(env, seed, variant, GazeConfig::default(), (320, 240), |f| {
        let [lx, ly] = f.gaze.left_eye;
        let [rx, ry] = f.gaze.right_eye;
        gaze.push([lx, ly, rx, ry]);
        Ok(())
    })
    .unwrap();
    (summary, gaze)
}

#[test]
fn scripted_expert_succeeds_on_a_handful_of_seeds_in_every_variant() {
    let mut env = Env::new(EnvConfig::recording().with_cameras(vec![])).unwrap();
    for variant in [TaskVariant::InDistribution, TaskVariant::Distractors, TaskVariant::Adverse] {
        for seed in [0, 17] {
            let (s, gaze) = run(&mut env, seed, variant);
            assert!(s.success, "{variant} seed {seed}: {s:?}");
            assert_eq!(s.max_reward, 5);
            assert_eq!(gaze.len(), s.frames);
            assert!(s.frames < 275, "success ends the episode early: {} frames", s.frames);
        }
    }
}

#[test]
fn synthetic_gaze_is_deterministic_in_range_and_moves() {
    let mut env = Env::new(EnvConfig::recording().with_cameras(vec![])).unwrap();
    let (_, a) = run(&mut env, 4, TaskVariant::Distractors);
    let (_, b) = run(&mut env, 4, TaskVariant::Distractors);
    assert_eq!(a, b, "same seed, same gaze");
    assert!(a.iter().flatten().all(|v| (-1.0..=1.0).contains(v)));
    // The eyes visit several places: the spread of the left-eye x is well above jitter.
    let xs: Vec<f32> = a.iter().map(|g| g[0]).collect();
    let (lo, hi) = xs.iter().fold((f32::MAX, f32::MIN), |(l, h), x| (l.min(*x), h.max(*x)));
    assert!(hi - lo > 0.2, "left-eye x only spans {lo}..{hi}");
    // Stereo: the right eye's x is left of the left eye's for points in front of the camera.
    let mean_disparity: f32 = a.iter().map(|g| g[0] - g[2]).sum::<f32>() / a.len() as f32;
    assert!(mean_disparity > 0.0, "{mean_disparity}");
}

#[test]
fn every_task_has_an_expert_that_succeeds_at_the_recording_rate() {
    for task in fovea_sim::Task::all() {
        let mut env = Env::new(EnvConfig { task, ..EnvConfig::recording() }.with_cameras(vec![])).unwrap();
        for variant in [TaskVariant::InDistribution, TaskVariant::Distractors] {
            let (s, _) = run(&mut env, 3, variant);
            assert!(s.success && s.max_reward == task.max_reward(), "{task} {variant}: {s:?}");
        }
    }
}

#[test]
fn noise_injected_demonstrations_record_clean_targets_and_still_succeed() {
    use fovea_sim::expert::{run_scripted_episode_with_noise, ActionNoise};
    let mut env = Env::new(EnvConfig::recording().with_cameras(vec![])).unwrap();
    let mut record = |noise| {
        let mut frames = Vec::new();
        let s = run_scripted_episode_with_noise(
            &mut env,
            5,
            TaskVariant::InDistribution,
            GazeConfig::default(),
            (320, 240),
            noise,
            |f| {
                frames.push((f.observation.state, f.action));
                Ok(())
            },
        )
        .unwrap();
        (s, frames)
    };
    let (clean, clean_frames) = record(None);
    let noise = ActionNoise { std_rad: 0.01, time_constant_s: 0.3 };
    let (noisy, noisy_frames) = record(Some(noise));
    assert!(clean.success && noisy.success, "{clean:?} {noisy:?}");
    // The noise moves the arms off the clean path …
    let drift = clean_frames
        .iter()
        .zip(&noisy_frames)
        .map(|(a, b)| (0..6).map(|j| (a.0[j] - b.0[j]).abs()).fold(0.0f32, f32::max))
        .fold(0.0f32, f32::max);
    assert!(drift > 0.005, "the executed noise shows in the states: {drift} rad");
    // … and the recorded labels are the expert's reaction to the perturbed states (its clean
    // targets, which steer back), not a copy of the clean episode's.
    assert_ne!(
        noisy_frames.iter().map(|f| f.1).collect::<Vec<_>>(),
        clean_frames.iter().map(|f| f.1).collect::<Vec<_>>()
    );
    // Deterministic for the seed.
    assert_eq!(record(Some(noise)).1, noisy_frames);
}
