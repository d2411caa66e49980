//! Inverse kinematics: convergence over many reachable targets, limits respected, look-at.

use fovea_sim::ik::{look_at_rotation, IkConfig};
use fovea_sim::robot::{self, Arm};
use fovea_sim::{Env, EnvConfig, Variant};
use rand::{Rng, SeedableRng};

fn solver() -> fovea_sim::ik::IkSolver {
    let mut env = Env::new(EnvConfig::policy().with_cameras(vec![])).unwrap();
    env.reset(0, Variant::InDistribution).unwrap();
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
