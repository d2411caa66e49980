//! Integration tests of the environment: reward stages reached by setting the scene state
//! directly, reset placement, determinism of layouts and images, and the error cases.

use fovea_sim::geometry::{mat_to_quat, Mat3, Quat, Vec3};
use fovea_sim::robot::{self, Arm};
use fovea_sim::{Camera, Env, EnvConfig, SimError, TaskVariant};

fn env_without_images() -> Env {
    Env::new(EnvConfig::policy().with_cameras(vec![])).expect("assets present (run scripts/setup.sh)")
}

/// The needle pose that puts its centre between the fingertips of `arm`'s gripper, its long
/// axis along the gripper's z axis and its 2 cm width across the fingers.
fn needle_in_gripper(env: &Env, arm: Arm) -> (Vec3, Quat) {
    let (p, m) = env.site_pose(arm.tool_site()).unwrap();
    let col = |j: usize| [m[j], m[3 + j], m[6 + j]];
    let (gx, gy, gz) = (col(0), col(1), col(2));
    // Columns of the needle's rotation: x = gripper z, y = gripper y, z = -gripper x.
    let r: Mat3 = [gz[0], gy[0], -gx[0], gz[1], gy[1], -gx[1], gz[2], gy[2], -gx[2]];
    // The fingertip spheres lie 1.25 cm beyond the site; the body origin is 1 cm below the
    // needle's centre along its z (= the gripper's −x).
    let centre = fovea_sim::geometry::add_scaled(p, FINGERTIP_BEYOND_SITE_M, gx);
    (fovea_sim::geometry::add_scaled(centre, NEEDLE_CENTRE_Z_M, gx), mat_to_quat(&r))
}

const FINGERTIP_BEYOND_SITE_M: f64 = 0.0125;

/// Opening at which the fingertip spheres just touch the needle's 2 cm width: a sphere row
/// lies at ±(finger − 7.7 mm), so finger = 1 cm + 0.6 mm + 7.7 mm = 18.3 mm, i.e. (18.3 − 2) / 35.
const GRASP_OPENING: f64 = 0.45;

fn grasp_needle(env: &mut Env, arm: Arm) {
    let (pos, quat) = needle_in_gripper(env, arm);
    env.set_object_pose("needle", pos, quat).unwrap();
    env.set_gripper_opening(arm, GRASP_OPENING).unwrap();
    let mut action = robot::start_action();
    action[arm.gripper_index().unwrap()] = 0.0;
    env.hold(&action, 15).unwrap();
}

#[test]
fn reward_stages_from_scene_state() {
    let mut env = env_without_images();
    env.reset(0, TaskVariant::InDistribution).unwrap();
    assert_eq!(env.reward_now().unwrap(), 0, "the needle rests on the table at reset");

    // Stage 2: held by the right gripper, off the table, after 0.6 s of simulated time.
    grasp_needle(&mut env, Arm::Right);
    assert_eq!(env.reward_now().unwrap(), 2);
    let (needle_pos, _) = env.body_pose("needle").unwrap();
    assert!(needle_pos[2] > 0.12, "the needle stays up in the gripper: z = {}", needle_pos[2]);

    // Stage 3: the held needle touches the wall (a side panel's top just under its lower end).
    let (lower_end, _) = env.body_pose("needle").unwrap();
    let (tcp, _) = env.site_pose(Arm::Right.tool_site()).unwrap();
    let lower_z = tcp[2] - NEEDLE_HALF_LENGTH_M;
    env.set_object_pose(
        "wall",
        [lower_end[0], lower_end[1] - WALL_SIDE_PANEL_Y_M, lower_z - WALL_TOP_Z_M + 0.001],
        [1.0, 0.0, 0.0, 0.0],
    )
    .unwrap();
    assert_eq!(env.reward_now().unwrap(), 3);
}

/// Geometry of assets/tasks/thread_needle.xml: the side panels' centre (wall y) and top.
const WALL_SIDE_PANEL_Y_M: f64 = 0.0575;
const WALL_TOP_Z_M: f64 = 0.085;
const NEEDLE_HALF_LENGTH_M: f64 = 0.05;
const NEEDLE_CENTRE_Z_M: f64 = 0.01;

#[test]
fn threading_latches_and_the_left_hand_over_succeeds() {
    let mut env = env_without_images();
    env.reset(3, TaskVariant::InDistribution).unwrap();
    assert_eq!(env.latches(), 0);
    // Stage 4: the needle floats centred in the hole, touching nothing; its centre slice
    // overlaps the hole's sensor.
    let (wall, _) = env.body_pose("wall").unwrap();
    env.set_object_pose("needle", [wall[0], wall[1], wall[2] + 0.04], [1.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(env.reward_now().unwrap(), 4);
    assert_eq!(env.latches(), 1, "the threaded latch");

    // Stage 4 is latched: the needle back on the table keeps it.
    env.set_object_pose("needle", [0.17, 0.05, 0.0], [1.0, 0.0, 0.0, 0.0]).unwrap();
    assert_eq!(env.reward_now().unwrap(), 4);

    // Stage 5: the left gripper alone holds it, off the table, clear of the hole's sensor.
    grasp_needle(&mut env, Arm::Left);
    assert_eq!(env.reward_now().unwrap(), 5);
    let mut action = robot::start_action();
    action[6] = 0.0;
    let step = env.step(&action).unwrap();
    assert_eq!(step.reward, 5);
    assert!(step.success && step.done);
}

#[test]
fn episode_ends_after_the_step_budget() {
    let mut env = Env::new(EnvConfig::policy().with_cameras(vec![]).with_max_steps(3)).unwrap();
    let obs = env.reset(1, TaskVariant::InDistribution).unwrap();
    let dones: Vec<bool> = (0..3).map(|_| env.step(&obs.state).unwrap().done).collect();
    assert_eq!(dones, [false, false, true]);
    assert_eq!(EnvConfig::policy().episode_steps(), 91);
    assert_eq!(EnvConfig::recording().episode_steps(), 275);
}

#[test]
fn holding_the_start_pose_settles_where_the_actuators_balance_gravity() {
    let mut env = env_without_images();
    let obs = env.reset(2, TaskVariant::InDistribution).unwrap();
    let mut states = Vec::new();
    for _ in 0..10 {
        states.push(env.step(&obs.state).unwrap().observation);
    }
    let (settled, last) = (&states[4], &states[9]);
    for (i, ((a, b), c)) in obs.state.iter().zip(&settled.state).zip(&last.state).enumerate() {
        // No gravity compensation (as in the original): the arms sag by up to ~0.03 rad ...
        assert!((a - b).abs() < 0.04, "{}: {a} -> {b}", robot::ACTUATOR_NAMES[i]);
        // ... and then stay still.
        assert!((b - c).abs() < 1e-3, "{}: {b} -> {c}", robot::ACTUATOR_NAMES[i]);
    }
    assert!((last.time_s - 10.0 * 0.12).abs() < 1e-9, "10 policy steps of 0.12 s: {}", last.time_s);
    // The needle and wall stay where reset put them (they drop 0.9 mm onto the table).
    for (a, b) in obs.environment_state.iter().zip(&last.environment_state) {
        assert!((a - b).abs() < 2e-3);
    }
}

#[test]
fn no_interpenetration_at_reset_in_any_variant() {
    let mut env = env_without_images();
    for variant in TaskVariant::ALL {
        for seed in 0..25 {
            env.reset(seed, variant).unwrap();
            let deep = env.penetrations(1e-3).unwrap();
            assert!(deep.is_empty(), "{variant} seed {seed}: {deep:?}");
            let layout = env.layout().unwrap().clone();
            for o in &layout.objects {
                let (pos, _) = env.body_pose(&o.name).unwrap();
                assert!((pos[0] - o.pos[0]).abs() < 1e-12 && (pos[1] - o.pos[1]).abs() < 1e-12);
            }
        }
    }
}

#[test]
fn equal_seeds_give_byte_identical_images_and_different_seeds_do_not() {
    let config = EnvConfig::policy().with_cameras(vec![Camera::ZedLeft, Camera::Overhead]);
    let mut a = Env::new(config.clone()).unwrap();
    let mut b = Env::new(config).unwrap();
    for variant in [TaskVariant::Distractors, TaskVariant::Lighting] {
        let oa = a.reset(7, variant).unwrap();
        let ob = b.reset(7, variant).unwrap();
        assert_eq!(oa, ob, "{variant}");
        let action = oa.state;
        let sa = a.step(&action).unwrap();
        let sb = b.step(&action).unwrap();
        assert_eq!(sa.observation.images, sb.observation.images, "{variant} after a step");
        let other = b.reset(8, variant).unwrap();
        for cam in [Camera::ZedLeft, Camera::Overhead] {
            assert_ne!(oa.images[&cam], other.images[&cam], "{variant} {cam}: seeds 7 and 8 look alike");
        }
    }
    // The lighting variant changes the look of the same layout.
    let plain = a.reset(7, TaskVariant::InDistribution).unwrap();
    let lit = a.reset(7, TaskVariant::Lighting).unwrap();
    assert_eq!(plain.environment_state, lit.environment_state);
    assert_ne!(plain.images[&Camera::ZedLeft], lit.images[&Camera::ZedLeft]);
    // Switching back restores the scene's own lights.
    assert_eq!(a.reset(7, TaskVariant::InDistribution).unwrap().images, plain.images);
}

#[test]
fn environments_of_one_scene_share_its_compilation_but_not_their_state() {
    // The second environment's model is a copy of the first's compilation: a reset of one
    // (the lighting variant moves and recolours the light in its model) leaves the other's alone.
    let config = EnvConfig::policy().with_cameras(vec![Camera::ZedLeft]);
    let mut lit = Env::new(config.clone()).unwrap();
    let lit_image = lit.reset(3, TaskVariant::Lighting).unwrap().images[&Camera::ZedLeft].clone();
    let mut plain = Env::new(config).unwrap();
    let plain_image = plain.reset(3, TaskVariant::InDistribution).unwrap().images[&Camera::ZedLeft].clone();
    assert_ne!(lit_image, plain_image);
    assert_eq!(lit.render(Camera::ZedLeft, lit_image.width, lit_image.height).unwrap(), lit_image);
    assert_eq!(plain.reset(3, TaskVariant::Lighting).unwrap().images[&Camera::ZedLeft], lit_image);
}

#[test]
fn the_decimated_profile_changes_the_pictures_only() {
    use fovea_sim::VisualProfile;
    let config = |visual| EnvConfig { visual, ..EnvConfig::policy() }.with_cameras(vec![Camera::ZedLeft]);
    let mut full = Env::new(config(VisualProfile::Cpu)).unwrap();
    let mut decimated = Env::new(config(VisualProfile::Decimated)).unwrap();
    let (a, b) = (
        full.reset(3, TaskVariant::InDistribution).unwrap(),
        decimated.reset(3, TaskVariant::InDistribution).unwrap(),
    );
    let mut action = a.state;
    action[1] -= 0.3;
    action[8] -= 0.3;
    for _ in 0..4 {
        full.step(&action).unwrap();
        decimated.step(&action).unwrap();
    }
    // Collision meshes are the full ones in both: the physics is the same, bit for bit.
    assert_eq!(full.qpos().unwrap(), decimated.qpos().unwrap());
    let diff = fovea_sim::Image::mean_abs_diff(
        &[a.images[&Camera::ZedLeft].clone()],
        &[b.images[&Camera::ZedLeft].clone()],
    );
    assert!(diff > 0.0 && diff < 3.0, "mean |difference| {diff} of 255");
}

#[test]
fn stepping_many_at_once_equals_stepping_one_by_one() {
    // Env::step_many runs the physics of several environments on worker threads: each has its
    // own MuJoCo data, so every step must equal Env::step's, bit for bit, images included.
    let config = || EnvConfig::policy().with_cameras(vec![Camera::ZedLeft]).with_image_size(64, 48);
    let seeds = [1u64, 2, 3];
    let mut one_by_one: Vec<Env> = seeds.iter().map(|_| Env::new(config()).unwrap()).collect();
    let mut at_once: Vec<Env> = seeds.iter().map(|_| Env::new(config()).unwrap()).collect();
    let mut actions = Vec::new();
    for ((a, b), &seed) in one_by_one.iter_mut().zip(&mut at_once).zip(&seeds) {
        let variant = if seed == 2 { TaskVariant::Distractors } else { TaskVariant::InDistribution };
        let first = a.reset(seed, variant).unwrap();
        b.reset(seed, variant).unwrap();
        let mut action = first.state;
        action[1] -= 0.05 * seed as f32;
        action[9] -= 0.3;
        actions.push(action);
    }
    for step in 0..4 {
        let threads = 1 + step % 3; // 1, 2 and 3 threads
        let mut envs: Vec<&mut Env> = at_once.iter_mut().collect();
        let refs: Vec<&[f32]> = actions.iter().map(|a| &a[..]).collect();
        let many = Env::step_many(&mut envs, &refs, threads).unwrap();
        for ((env, action), got) in one_by_one.iter_mut().zip(&actions).zip(&many) {
            let want = env.step(action).unwrap();
            assert_eq!(want.observation.state, got.observation.state, "step {step}, {threads} threads");
            assert_eq!(want.observation.images, got.observation.images, "step {step}");
            assert_eq!((want.reward, want.done), (got.reward, got.done), "step {step}");
        }
    }
    for (a, b) in one_by_one.iter().zip(&at_once) {
        assert_eq!(a.qpos().unwrap(), b.qpos().unwrap());
    }
    // Before a reset it is the same error as Env::step's.
    let mut fresh = Env::new(config()).unwrap();
    let err = Env::step_many(&mut [&mut fresh], &[&robot::start_action()[..]], 2).unwrap_err();
    assert!(matches!(err, SimError::NotReset), "{err:?}");
}

#[test]
fn images_have_the_requested_size_and_cameras() {
    let config =
        EnvConfig::policy().with_cameras(vec![Camera::WristRight, Camera::WormsEye]).with_image_size(64, 48);
    let mut env = Env::new(config).unwrap();
    let obs = env.reset(0, TaskVariant::Adverse).unwrap();
    assert_eq!(obs.images.keys().copied().collect::<Vec<_>>(), vec![Camera::WristRight, Camera::WormsEye]);
    for img in obs.images.values() {
        assert_eq!((img.width, img.height, img.rgb.len()), (64, 48, 64 * 48 * 3));
    }
}

#[test]
fn bad_actions_are_errors_not_clamps() {
    let mut env = env_without_images();
    let before_reset = env.step(&robot::start_action()).unwrap_err();
    assert!(matches!(before_reset, SimError::NotReset), "{before_reset}");
    let obs = env.reset(0, TaskVariant::InDistribution).unwrap();
    let err = env.step(&obs.state[..20]).unwrap_err();
    assert!(err.to_string().contains("action has 20 values but the robot has 21"), "{err}");
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut action = obs.state;
        action[13] = bad;
        let err = env.step(&action).unwrap_err();
        assert!(matches!(err, SimError::NonFiniteAction { index: 13, .. }), "{err}");
        assert!(err.to_string().contains("right_gripper"), "{err}");
    }
    // The failed steps did not advance the episode.
    assert_eq!(env.step(&obs.state).unwrap().observation.step_index, 1);
}

#[test]
fn bad_names_and_sizes_are_clear_errors() {
    let err = "threadneedle".parse::<fovea_sim::Task>().unwrap_err().to_string();
    let known: Vec<&str> = fovea_sim::Task::all().map(fovea_sim::Task::name).collect();
    assert_eq!(known.len(), fovea_sim::task::REGISTRY.len());
    assert_eq!(err, format!("unknown task 'threadneedle'; known tasks: {}", known.join(", ")));
    // A variant the task lacks: refused at reset, naming the task's variants.
    let mut env = Env::new(
        EnvConfig { task: fovea_sim::Task::COLOR_CUBES, ..EnvConfig::policy() }.with_cameras(vec![]),
    )
    .unwrap();
    let err = env.reset(0, TaskVariant::Adverse).unwrap_err().to_string();
    assert!(
        err.contains("color-cubes has no 'adverse' variant")
            && err.contains("in-distribution, distractors, lighting"),
        "{err}"
    );
    let err = "distractor".parse::<TaskVariant>().unwrap_err().to_string();
    assert!(err.contains("known task variants: in-distribution, distractors, adverse, lighting"), "{err}");
    let err = Camera::parse_list("zed_cam_middle").unwrap_err().to_string();
    assert!(err.contains("unknown camera 'zed_cam_middle'"), "{err}");
    let err = Env::new(EnvConfig::policy().with_image_size(4000, 240)).err().unwrap().to_string();
    assert!(err.contains("image size 4000x240"), "{err}");
}

#[test]
fn projected_needle_centre_lands_on_green_pixels_in_both_stereo_images() {
    let (w, h) = (320, 240);
    let mut env =
        Env::new(EnvConfig::policy().with_cameras(vec![Camera::ZedLeft, Camera::ZedRight])).unwrap();
    for seed in 0..5 {
        let obs = env.reset(seed, TaskVariant::InDistribution).unwrap();
        let (origin, _) = env.body_pose("needle").unwrap();
        let needle = [origin[0], origin[1], origin[2] + NEEDLE_CENTRE_Z_M];
        let mut xs = Vec::new();
        for cam in [Camera::ZedLeft, Camera::ZedRight] {
            let [x, y] = env.project(cam, needle, w, h).unwrap().expect("needle in front of the camera");
            assert!(x > 0.0 && x < w as f64 && y > 0.0 && y < h as f64, "{cam} seed {seed}: ({x}, {y})");
            let [r, g, b] = obs.images[&cam].pixel(x as u32, y as u32);
            // The needle's green (0.4, 0.8, 0.4), lit.
            assert!(
                g > 100 && 2 * g as u32 > 3 * r as u32 && 2 * g as u32 > 3 * b as u32,
                "{cam} seed {seed}: rgb {r} {g} {b} at ({x:.1}, {y:.1})"
            );
            xs.push(x);
        }
        // The right camera sits 6 cm to the right: the needle appears further left in it.
        assert!(xs[1] < xs[0], "stereo disparity has the wrong sign: {xs:?}");
    }
}

#[test]
fn a_diverging_simulation_ends_the_episode_failed() {
    // A needle placed absurdly far away is a "bad" position to MuJoCo (beyond 1e10): it warns
    // and resets the state. The step must say so and end the episode.
    let mut env = env_without_images();
    env.reset(3, TaskVariant::InDistribution).unwrap();
    let calm = env.step(&robot::start_action()).unwrap();
    assert!(!calm.physics_reset && !calm.done);
    env.set_object_pose("needle", [1e12, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]).unwrap();
    let step = env.step(&robot::start_action()).unwrap();
    assert!(step.physics_reset && step.done && !step.success, "{:?}", (step.physics_reset, step.done));
    // A new episode starts clean.
    env.reset(3, TaskVariant::InDistribution).unwrap();
    assert!(!env.step(&robot::start_action()).unwrap().physics_reset);
}

#[test]
fn a_reported_state_is_mirrored_exactly() {
    // What the teleop bot does with the server's feedback: put its own scene where the
    // server's robot and objects are.
    let mut server = env_without_images();
    server.reset(4, TaskVariant::InDistribution).unwrap();
    let mut action = robot::start_action();
    action[0] += 0.2;
    action[Arm::Right.gripper_index().unwrap()] = 0.3;
    for _ in 0..5 {
        server.step(&action).unwrap();
    }
    server.set_object_pose("needle", [0.18, 0.05, 0.2], [0.9238795, 0.0, 0.3826834, 0.0]).unwrap();
    let mut client = env_without_images();
    client.reset(4, TaskVariant::InDistribution).unwrap();
    let (joints, objects) = (server.joint_state().unwrap(), server.environment_state().unwrap());
    client.set_state(&joints, &objects).unwrap();
    let (j, o) = (client.joint_state().unwrap(), client.environment_state().unwrap());
    assert!(joints.iter().zip(&j).all(|(a, b)| (a - b).abs() < 1e-5), "{joints:?} vs {j:?}");
    assert_eq!(objects, o);
    assert!(client.set_state(&joints[..20], &objects).is_err());
    assert!(client.set_state(&joints, &objects[..7]).unwrap_err().to_string().contains("environment state"));
}
