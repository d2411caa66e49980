//! Inverse kinematics: convergence over many reachable targets, limits respected, look-at.

use fovea_sim::ik::{look_at_rotation, IkConfig};
use fovea_sim::robot::{self, Arm};
use fovea_sim::{Env, EnvConfig, TaskVariant};
use rand::{Rng, SeedableRng};

fn solver() -> fovea_sim::ik::IkSolver {
    let mut env = Env::new(EnvConfig::policy().with_cameras(vec![])).unwrap();
    env.reset(0, TaskVariant::InDistribution).unwrap();
    env.ik_solver(IkConfig::default()).unwrap()
}

/// Targets are forward kinematics of random joint vectors around the workspace, so each one is
/// reachable; the solver starts from the start pose, as the expert does.
#[test]
fn gripper_arm_ik_converges_on_reachable_poses() {
    let mut ik = solver();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    for arm in [Arm::Left, Arm::Right] {
        let (mut converged, total) = (0, 200);
        for _ in 0..total {
            let q: Vec<f64> = robot::GRIPPER_ARM_START.iter().map(|s| s + rng.gen_range(-0.5..0.5)).collect();
            let (p, m) = ik.forward(arm, &q);
            let sol = ik.solve_tcp(arm, p, Some(&m), &robot::GRIPPER_ARM_START);
            if sol.converged {
                converged += 1;
                let (p2, _) = ik.forward(arm, &sol.joints);
                let err = ((p2[0] - p[0]).powi(2) + (p2[1] - p[1]).powi(2) + (p2[2] - p[2]).powi(2)).sqrt();
                assert!(err < 1e-3, "{arm:?}: reported converged with error {err}");
            }
        }
        assert!(converged as f64 >= 0.97 * total as f64, "{arm:?}: {converged}/{total} converged");
    }
}

#[test]
fn ik_respects_joint_limits_for_unreachable_targets() {
    let mut ik = solver();
    let sol = ik.solve_tcp(Arm::Right, [3.0, 0.0, 0.2], None, &robot::GRIPPER_ARM_START);
    assert!(!sol.converged);
    let ranges = [
        (-3.14158, 3.14158),
        (-1.5, 1.25664),
        (-1.76278, 1.6057),
        (-1.57, 1.57),
        (-1.8675, 2.23402),
        (-3.14158, 3.14158),
    ];
    for (q, (lo, hi)) in sol.joints.iter().zip(ranges) {
        assert!(*q >= lo - 1e-12 && *q <= hi + 1e-12, "{q} outside {lo}..{hi}");
    }
}

#[test]
fn camera_arm_looks_at_task_points() {
    let mut ik = solver();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    for _ in 0..50 {
        let target = [rng.gen_range(-0.3..0.3), rng.gen_range(-0.1..0.2), rng.gen_range(0.0..0.15)];
        let sol = ik.solve_look_at(target, &robot::CAMERA_ARM_START);
        assert!(sol.converged, "look-at {target:?}: error {}", sol.rotation_error_rad);
        let (eye, m) = ik.forward(Arm::Camera, &sol.joints);
        let want = look_at_rotation(eye, target);
        let axis_dot: f64 = (0..3).map(|r| m[r * 3] * want[r * 3]).sum();
        assert!(axis_dot > 0.9999, "optical axis off target by {} rad", axis_dot.acos());
    }
}

/// Without gravity compensation a position target sags; the actuator targets of
/// `IkSolver::actuator_targets` hold the arm where it was put.
#[test]
fn actuator_targets_hold_an_arm_against_gravity() {
    let mut env = Env::new(EnvConfig::policy().with_cameras(vec![])).unwrap();
    let mut drift = |compensated: bool| -> f64 {
        env.reset(0, TaskVariant::InDistribution).unwrap();
        let mut ik = env.ik_solver(IkConfig::default()).unwrap();
        // The right arm near its start pose, turned and rolled, its gripper in free space.
        let q = [0.2, -0.2, 1.2, 0.3, -0.8, 0.5];
        env.set_arm_joints(Arm::Right, &q).unwrap();
        let targets = if compensated { ik.actuator_targets(Arm::Right, &q, &[0.0; 6]) } else { q.to_vec() };
        let mut action = robot::start_action();
        let o = Arm::Right.action_offset();
        for (i, t) in targets.iter().enumerate() {
            action[o + i] = *t as f32;
        }
        // Hold the left and camera arms where reset put them (their sag does not matter here).
        env.hold(&action, 25).unwrap();
        let state = env.observe().unwrap().state;
        (0..6).map(|i| (state[o + i] as f64 - q[i]).abs()).fold(0.0, f64::max)
    };
    let (plain, held) = (drift(false), drift(true));
    assert!(plain > 0.01, "a bare position target sags: {plain} rad");
    assert!(held < 0.002, "the compensated target holds: {held} rad (bare: {plain})");
}
