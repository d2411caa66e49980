//! Inverse kinematics on MuJoCo's Jacobians: damped least squares with joint limits.
//!
//! - Gripper arms: the `<arm>_gripper` site (between the fingertips) to a world position and,
//!   optionally, an orientation.
//! - Camera arm: *look-at* — the stereo pair's optical axis (x of the `middle_zed_camera_center`
//!   site) through a world point with the image horizon level, the remaining redundancy pulled
//!   toward the start pose (damping 0.1 and a null-space pull, as in the reference, SPEC §3).
//!
//! The solver runs on its own copy of the model and data, so it never disturbs the simulation.

use crate::geometry::{Mat3, Vec3};
use crate::linalg::damped_least_squares;
use crate::robot::{self, Arm};
use crate::SimError;
use mujoco_rs::prelude::*;

/// Settings of the solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkConfig {
    /// Iteration budget. Default: 100.
    pub max_iterations: usize,
    /// Position tolerance, metres. Default: 0.5 mm.
    pub position_tolerance_m: f64,
    /// Orientation tolerance, radians. Default: 0.005.
    pub rotation_tolerance_rad: f64,
    /// Damping λ of the least squares. Default: 0.05 (gripper arms); the camera arm uses 0.1.
    pub damping: f64,
    /// Weight of the orientation error against the position error, metres per radian.
    /// Default: 0.1 (1 rad of orientation error counts like 10 cm of position error).
    pub rotation_weight_m_per_rad: f64,
    /// Largest joint change per iteration, radians. Default: 0.2.
    pub max_step_rad: f64,
}

impl Default for IkConfig {
    fn default() -> Self {
        IkConfig {
            max_iterations: 100,
            position_tolerance_m: 5e-4,
            rotation_tolerance_rad: 5e-3,
            damping: 0.05,
            rotation_weight_m_per_rad: 0.1,
            max_step_rad: 0.2,
        }
    }
}

/// The outcome of a solve.
#[derive(Clone, Debug, PartialEq)]
pub struct IkSolution {
    /// Joint positions of the arm, radians, within the joint limits.
    pub joints: Vec<f64>,
    /// Remaining position error, metres (0 for look-at).
    pub position_error_m: f64,
    /// Remaining orientation error, radians (0 when no orientation was asked for).
    pub rotation_error_rad: f64,
    /// Iterations used.
    pub iterations: usize,
    /// Both errors within tolerance.
    pub converged: bool,
}

struct ArmChain {
    qpos: Vec<usize>,
    dofs: Vec<usize>,
    ranges: Vec<(f64, f64)>,
    /// Position gain of the actuator driving each joint, N·m/rad.
    kp: Vec<f64>,
    /// Viscous damping and dry friction of each joint (N·m·s/rad, N·m).
    damping: Vec<f64>,
    frictionloss: Vec<f64>,
    site: usize,
}

/// Joint speed below which dry friction is feed-forward only in part (smooth sign).
const FRICTION_SMOOTHING_RAD_S: f64 = 0.02;

/// An inverse-kinematics solver for the three arms.
pub struct IkSolver {
    data: MjData<Box<MjModel>>,
    chains: [ArmChain; 3],
    config: IkConfig,
}

fn arm_index(arm: Arm) -> usize {
    match arm {
        Arm::Left => 0,
        Arm::Right => 1,
        Arm::Camera => 2,
    }
}

impl IkSolver {
    /// A solver for `model` (a copy is made).
    pub fn new(model: &MjModel, config: IkConfig) -> Result<Self, SimError> {
        let model = model.clone();
        let chain = |arm: Arm, site: &str| -> Result<ArmChain, SimError> {
            let missing = |what: String| SimError::ModelLoad {
                scene: "ik".into(),
                message: format!("the MJCF has no {what} (assets/ out of date?)"),
            };
            let mut c = ArmChain {
                qpos: vec![],
                dofs: vec![],
                ranges: vec![],
                kp: vec![],
                damping: vec![],
                frictionloss: vec![],
                site: 0,
            };
            for j in arm.joint_names() {
                let name = arm.joint(j);
                let id = model
                    .name_to_id(MjtObjBase::mjOBJ_JOINT, &name)
                    .ok_or_else(|| missing(format!("joint {name}")))?;
                c.qpos.push(model.jnt_qposadr()[id] as usize);
                c.dofs.push(model.jnt_dofadr()[id] as usize);
                let r = model.jnt_range()[id];
                c.ranges.push((r[0], r[1]));
                let actuator = model
                    .actuator_trnid()
                    .iter()
                    .position(|t| t[0] as usize == id)
                    .ok_or_else(|| missing(format!("actuator on joint {name}")))?;
                c.kp.push(model.actuator_gainprm()[actuator][0]);
                let dof = model.jnt_dofadr()[id] as usize;
                c.damping.push(model.dof_damping()[dof]);
                c.frictionloss.push(model.dof_frictionloss()[dof]);
            }
            c.site = model
                .name_to_id(MjtObjBase::mjOBJ_SITE, site)
                .ok_or_else(|| missing(format!("site {site}")))?;
            Ok(c)
        };
        let chains = [
            chain(Arm::Left, Arm::Left.tool_site())?,
            chain(Arm::Right, Arm::Right.tool_site())?,
            chain(Arm::Camera, Arm::Camera.tool_site())?,
        ];
        Ok(IkSolver { data: MjData::new(Box::new(model)), chains, config })
    }

    /// Forward kinematics: the pose (position, rotation matrix) of the arm's end site for the
    /// given joints.
    pub fn forward(&mut self, arm: Arm, joints: &[f64]) -> (Vec3, Mat3) {
        self.set_joints(arm, joints);
        let site = self.chains[arm_index(arm)].site;
        (self.data.site_xpos()[site], self.data.site_xmat()[site])
    }

    fn set_joints(&mut self, arm: Arm, joints: &[f64]) {
        let chain = &self.chains[arm_index(arm)];
        let qpos = self.data.qpos_mut();
        for (adr, q) in chain.qpos.iter().zip(joints) {
            qpos[*adr] = *q;
        }
        self.data.kinematics();
        self.data.com_pos();
    }

    /// The position-actuator targets that make `arm` follow `joints` moving at `velocities`
    /// (rad/s): each joint's target leads by what its spring must supply against gravity, the
    /// joint's damping and its dry friction, divided by the gain. A position actuator given
    /// the bare joint angle settles short of it (the original has no gravity compensation) and
    /// lags 0.08–0.17 s behind a moving target, each joint by its own damping/gain.
    pub fn actuator_targets(&mut self, arm: Arm, joints: &[f64], velocities: &[f64]) -> Vec<f64> {
        self.set_joints(arm, joints);
        self.data.com_vel();
        let bias = self.data.rne(false);
        let c = &self.chains[arm_index(arm)];
        (0..c.dofs.len())
            .map(|k| {
                let (q, v) = (joints[k], velocities[k]);
                let torque = bias[c.dofs[k]]
                    + c.damping[k] * v
                    + c.frictionloss[k] * (v / FRICTION_SMOOTHING_RAD_S).tanh();
                q + torque / c.kp[k]
            })
            .collect()
    }

    /// The Jacobian rows (position, rotation) of the arm's end site restricted to the arm's
    /// joints: two row-major 3×n matrices.
    fn jacobians(&self, arm: Arm) -> (Vec<f64>, Vec<f64>) {
        let chain = &self.chains[arm_index(arm)];
        let nv = self.data.model().ffi().nv as usize;
        let (jp, jr) = self.data.jac_site(true, true, chain.site);
        let n = chain.dofs.len();
        let pick = |full: &[f64]| -> Vec<f64> {
            let mut out = vec![0.0; 3 * n];
            for r in 0..3 {
                for (k, d) in chain.dofs.iter().enumerate() {
                    out[r * n + k] = full[r * nv + d];
                }
            }
            out
        };
        (pick(&jp), pick(&jr))
    }

    fn clamp_step(&self, arm: Arm, q: &mut [f64], dq: &[f64]) {
        let chain = &self.chains[arm_index(arm)];
        let largest = dq.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let scale = if largest > self.config.max_step_rad { self.config.max_step_rad / largest } else { 1.0 };
        for ((qi, d), (lo, hi)) in q.iter_mut().zip(dq).zip(&chain.ranges) {
            *qi = (*qi + scale * d).clamp(*lo, *hi);
        }
    }

    /// Joints that bring a gripper arm's TCP to `target_pos` (world, metres) and, if given,
    /// to the orientation `target_rot` (row-major, gripper frame to world), starting from
    /// `initial` (radians).
    pub fn solve_tcp(
        &mut self,
        arm: Arm,
        target_pos: Vec3,
        target_rot: Option<&Mat3>,
        initial: &[f64],
    ) -> IkSolution {
        debug_assert!(arm != Arm::Camera, "the camera arm uses solve_look_at");
        let cfg = self.config;
        let mut q = initial.to_vec();
        let n = q.len();
        let w = cfg.rotation_weight_m_per_rad;
        let mut iterations = 0;
        for it in 0..cfg.max_iterations {
            iterations = it;
            let (p, m) = self.forward(arm, &q);
            let e_p = crate::geometry::sub(target_pos, p);
            let e_r = target_rot.map_or([0.0; 3], |t| rotation_error(&m, t));
            let (pe, re) = (norm(e_p), norm(e_r));
            if pe < cfg.position_tolerance_m && re < cfg.rotation_tolerance_rad {
                return IkSolution {
                    joints: q,
                    position_error_m: pe,
                    rotation_error_rad: re,
                    iterations: it,
                    converged: true,
                };
            }
            let (jp, jr) = self.jacobians(arm);
            let (j, e): (Vec<f64>, Vec<f64>) = if target_rot.is_some() {
                let mut j = jp.clone();
                j.extend(jr.iter().map(|v| v * w));
                (j, e_p.iter().copied().chain(e_r.iter().map(|v| v * w)).collect())
            } else {
                (jp, e_p.to_vec())
            };
            let rows = e.len();
            let Some(dq) = damped_least_squares(&j, rows, n, &e, cfg.damping) else { break };
            self.clamp_step(arm, &mut q, &dq);
            iterations = it + 1;
        }
        // The errors of the joints returned, not of the last iterate before the update.
        let (p, m) = self.forward(arm, &q);
        let pe = norm(crate::geometry::sub(target_pos, p));
        let re = target_rot.map_or(0.0, |t| norm(rotation_error(&m, t)));
        let converged = pe < cfg.position_tolerance_m && re < cfg.rotation_tolerance_rad;
        IkSolution { joints: q, position_error_m: pe, rotation_error_rad: re, iterations, converged }
    }

    /// [`IkSolver::solve_tcp`] from `initial` and, when that does not converge, from its other
    /// wrist branch ([`flipped_wrist`]) too; the closer of the two is kept. A target path that
    /// passes the wrist singularity (wrist angle 0) can continue only on the other branch:
    /// the thread-needle expert's own targets flip there (seed 3: forearm roll −2.35 rad,
    /// wrist rotate +2.97 rad in one step), and from the old branch the solve stalls 5–9 cm
    /// short for 20 ticks (the teleop server lost the grasp so); color-cubes' long reaches
    /// stall the same way. A solve that converges is returned as it is.
    pub fn solve_tcp_either_wrist(&mut self, arm: Arm, pos: Vec3, rot: &Mat3, initial: &[f64]) -> IkSolution {
        let sol = self.solve_tcp(arm, pos, Some(rot), initial);
        if sol.converged {
            return sol;
        }
        let other = self.solve_tcp(arm, pos, Some(rot), &flipped_wrist(initial));
        let error = |s: &IkSolution| s.position_error_m + 0.1 * s.rotation_error_rad;
        if error(&other) < error(&sol) {
            other
        } else {
            sol
        }
    }

    /// Camera-arm joints that point the stereo pair's optical axis at `target` (world) with a
    /// level horizon, starting from `initial`; the redundant degrees of freedom are pulled
    /// toward the start pose.
    pub fn solve_look_at(&mut self, target: Vec3, initial: &[f64]) -> IkSolution {
        let cfg = self.config;
        let mut q = initial.to_vec();
        let n = q.len();
        let mut iterations = 0;
        for it in 0..cfg.max_iterations {
            iterations = it;
            let (p, m) = self.forward(Arm::Camera, &q);
            let desired = look_at_rotation(p, target);
            let e_r = rotation_error(&m, &desired);
            let err = norm(e_r);
            if err < cfg.rotation_tolerance_rad {
                return IkSolution {
                    joints: q,
                    position_error_m: 0.0,
                    rotation_error_rad: err,
                    iterations: it,
                    converged: true,
                };
            }
            // The desired frame turns as the camera moves (the target is close), so the
            // effective Jacobian of the alignment is Jr + [d̂]× Jp / |d|, d = target − eye.
            let (jp, mut jr) = self.jacobians(Arm::Camera);
            let d = crate::geometry::sub(target, p);
            let dist = norm(d);
            let dh = scale(d, 1.0 / dist);
            for k in 0..n {
                let c = cross(dh, [jp[k], jp[n + k], jp[2 * n + k]]);
                for r in 0..3 {
                    jr[r * n + k] += c[r] / dist;
                }
            }
            let lambda = 0.1;
            let Some(mut dq) = damped_least_squares(&jr, 3, n, &e_r, lambda) else { break };
            // Null-space pull toward the start pose: (I - J⁺J)(k (q_start - q)).
            let pull: Vec<f64> =
                robot::CAMERA_ARM_START.iter().zip(&q).map(|(s, qi)| 0.1 * (s - qi)).collect();
            let j_pull: Vec<f64> = (0..3).map(|r| (0..n).map(|k| jr[r * n + k] * pull[k]).sum()).collect();
            if let Some(back) = damped_least_squares(&jr, 3, n, &j_pull, lambda) {
                for k in 0..n {
                    dq[k] += pull[k] - back[k];
                }
            }
            self.clamp_step(Arm::Camera, &mut q, &dq);
            iterations = it + 1;
        }
        let (p, m) = self.forward(Arm::Camera, &q);
        let err = norm(rotation_error(&m, &look_at_rotation(p, target)));
        let converged = err < cfg.rotation_tolerance_rad;
        IkSolution { joints: q, position_error_m: 0.0, rotation_error_rad: err, iterations, converged }
    }
}

fn norm(v: Vec3) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

fn column(m: &Mat3, j: usize) -> Vec3 {
    [m[j], m[3 + j], m[6 + j]]
}

/// The rotation (axis × angle, world frame) that takes `current` toward `target`, from the
/// columns: ½ Σ cᵢ × tᵢ. Exact in direction, and equal to the angle for small errors.
pub fn rotation_error(current: &Mat3, target: &Mat3) -> Vec3 {
    let mut e = [0.0; 3];
    for j in 0..3 {
        let c = cross(column(current, j), column(target, j));
        for k in 0..3 {
            e[k] += 0.5 * c[k];
        }
    }
    e
}

/// The orientation of the stereo pair (x = optical axis, y = image left, z = image up) that
/// looks from `eye` at `target` with a level horizon.
pub fn look_at_rotation(eye: Vec3, target: Vec3) -> Mat3 {
    let d = crate::geometry::sub(target, eye);
    let x = scale(d, 1.0 / norm(d));
    let mut y = cross([0.0, 0.0, 1.0], x);
    let ny = norm(y);
    y = if ny < 1e-9 { [0.0, 1.0, 0.0] } else { scale(y, 1.0 / ny) };
    let z = cross(x, y);
    [x[0], y[0], z[0], x[1], y[1], z[1], x[2], y[2], z[2]]
}

fn scale(v: Vec3, s: f64) -> Vec3 {
    [v[0] * s, v[1] * s, v[2] * s]
}

/// The other wrist branch of a gripper arm's joints: forearm roll and wrist rotate turned by
/// half a turn and the wrist angle mirrored, which keeps the TCP's pose (the three wrist axes
/// meet, nearly) while the arm reaches it the other way round.
pub fn flipped_wrist(joints: &[f64]) -> Vec<f64> {
    let half_turn = |q: f64| if q > 0.0 { q - std::f64::consts::PI } else { q + std::f64::consts::PI };
    let mut q = joints.to_vec();
    q[3] = half_turn(q[3]);
    q[4] = -q[4];
    q[5] = half_turn(q[5]);
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_error_of_a_small_yaw_is_the_yaw() {
        let a = crate::geometry::quat_to_mat(crate::geometry::yaw_quat(0.0));
        let b = crate::geometry::quat_to_mat(crate::geometry::yaw_quat(0.01));
        let e = rotation_error(&a, &b);
        assert!((e[2] - 0.01).abs() < 1e-6 && e[0].abs() < 1e-12 && e[1].abs() < 1e-12, "{e:?}");
    }

    #[test]
    fn look_at_points_x_at_the_target_with_a_level_y() {
        let m = look_at_rotation([0.0, -0.5, 0.4], [0.0, 0.0, 0.0]);
        let x = column(&m, 0);
        let n = (0.25f64 + 0.16).sqrt();
        assert!((x[1] - 0.5 / n).abs() < 1e-12 && (x[2] + 0.4 / n).abs() < 1e-12);
        assert!(column(&m, 1)[2].abs() < 1e-12, "y stays horizontal");
        assert!(column(&m, 2)[2] > 0.0, "z points up-ish");
    }

    #[test]
    fn the_other_wrist_branch_by_hand() {
        let pi = std::f64::consts::PI;
        let q = flipped_wrist(&[0.1, -0.4, 0.9, 0.7, 0.5, -0.8]);
        let expected = [0.1, -0.4, 0.9, 0.7 - pi, -0.5, -0.8 + pi];
        assert!(q.iter().zip(expected).all(|(a, b)| (a - b).abs() < 1e-12), "{q:?}");
        // Twice is the identity.
        let back = flipped_wrist(&q);
        assert!(back.iter().zip([0.1, -0.4, 0.9, 0.7, 0.5, -0.8]).all(|(a, b)| (a - b).abs() < 1e-12));
    }

    #[test]
    fn a_solve_that_stalls_on_one_wrist_branch_reaches_the_pose_on_the_other() {
        let config = crate::EnvConfig::recording().with_cameras(Vec::new());
        let mut env = crate::Env::new(config).unwrap();
        env.reset(3, crate::TaskVariant::InDistribution).unwrap();
        let mut ik = env.ik_solver(IkConfig::default()).unwrap();
        // The scripted expert's right arm just after its wrist passed the singularity on seed
        // 3 (rounded), and the joints the teleop server held on the old branch.
        let new_branch = [0.26, -0.44, 0.87, -0.50, 0.83, 0.73];
        let old_branch = [0.13, -0.46, 0.87, 1.50, -0.88, -0.94];
        let (pos, rot) = ik.forward(Arm::Right, &new_branch);
        let stalled = ik.solve_tcp(Arm::Right, pos, Some(&rot), &old_branch);
        assert!(!stalled.converged, "the old branch must stall for this test to mean something: {stalled:?}");
        let either = ik.solve_tcp_either_wrist(Arm::Right, pos, &rot, &old_branch);
        assert!(either.converged, "{either:?}");
        assert!(
            either.position_error_m <= stalled.position_error_m,
            "{either:?} vs the old branch's {stalled:?}"
        );
    }
}
