//! The scripted experts: a closed-loop sequence of Cartesian stages of a task's
//! [`ExpertPlan`], turned into joint targets by inverse kinematics at every env step, paired
//! with the synthetic gaze ([`GazingExpert`]). Each task owns its plan
//! ([`crate::task::TaskDef::expert_plan`]); this module is the machinery every plan shares.
//!
//! The arms have no gravity compensation (as in the original), so a position target alone sags
//! and lags: each commanded joint target is the IK solution plus what its actuator needs to hold
//! the arm there against gravity and to move it against damping and friction
//! ([`IkSolver::actuator_targets`]). A stage's end targets are computed from the simulation when
//! the stage starts, so small slips do not accumulate.

use crate::env::Observation;
use crate::gaze::{GazeConfig, GazeSample, SyntheticGaze};
use crate::geometry::{self, Vec3};
use crate::ik::{IkConfig, IkSolver};
use crate::robot::{self, Arm, ACTION_DIM};
use crate::{Camera, Env, SimError, TaskVariant};

use crate::task::plan::{ArmTarget, ExpertPlan, Targets};

/// The scripted expert. Create one per episode, after `Env::reset`.
pub struct ScriptedExpert {
    ik: IkSolver,
    plan: ExpertPlan,
    stage: usize,
    stage_start_s: f64,
    from: Targets,
    to: Targets,
    joints: [Vec<f64>; 3],
    /// Time of the targets in `joints` (their velocity is taken between calls).
    joints_time_s: f64,
    camera_target: Vec3,
}

impl ScriptedExpert {
    /// Plans from the current scene (call right after reset).
    pub fn new(env: &Env) -> Result<Self, SimError> {
        let mut ik = env.ik_solver(IkConfig::default())?;
        let start: Vec<f64> = robot::GRIPPER_ARM_START.to_vec();
        let pose = |ik: &mut IkSolver, arm| {
            let (p, m) = ik.forward(arm, &start);
            ArmTarget { pos: p, quat: geometry::mat_to_quat(&m), gripper: 1.0 }
        };
        let targets = Targets {
            left: pose(&mut ik, Arm::Left),
            right: pose(&mut ik, Arm::Right),
            held_offsets: [[0.0; 3]; 2],
        };
        let plan = env.config().task.def().expert_plan(env)?;
        let primary = env.body_pose(plan.primary_body)?.0;
        let mut expert = ScriptedExpert {
            ik,
            plan,
            stage: 0,
            stage_start_s: 0.0,
            from: targets,
            to: targets,
            joints: [start.clone(), start, robot::CAMERA_ARM_START.to_vec()],
            joints_time_s: env.time_s(),
            camera_target: primary,
        };
        expert.begin_stage(env, 0, 0.0)?;
        Ok(expert)
    }

    fn begin_stage(&mut self, env: &Env, index: usize, now_s: f64) -> Result<(), SimError> {
        self.from = self.to;
        for (after, arm, held) in &self.plan.measure_holds {
            if index == after + 1 {
                // The object sits wherever the fingers put it: remember where, from the tool site.
                let (tool, _) = env.site_pose(arm.tool_site())?;
                let k = if *arm == Arm::Left { 0 } else { 1 };
                self.from.held_offsets[k] = geometry::sub(tool, held(env)?);
            }
        }
        self.stage = index;
        self.stage_start_s = now_s;
        if let Some(stage) = self.plan.stages.get(index) {
            let (left, right) = (stage.plan)(env, &self.from)?;
            self.to = Targets { left, right, held_offsets: self.from.held_offsets };
        }
        Ok(())
    }

    /// What the current stage concerns (the last stage's after the plan ends).
    pub fn attention(&self) -> &'static str {
        let last = self.plan.stages.len().saturating_sub(1);
        self.plan.stages.get(self.stage.min(last)).map_or("", |s| s.attention)
    }

    /// The attention after the current stage (where the eyes go a few hundred ms early).
    pub fn next_attention(&self) -> &'static str {
        self.plan.stages.get(self.stage + 1).map_or(self.attention(), |s| s.attention)
    }

    /// Seconds until the current stage ends (infinite after the last one).
    pub fn time_to_next_stage_s(&self, now_s: f64) -> f64 {
        self.plan.stages.get(self.stage).map_or(f64::INFINITY, |s| self.stage_start_s + s.duration_s - now_s)
    }

    /// The world point that `attention` refers to in the current scene.
    pub fn attention_point(&self, env: &Env, attention: &str) -> Result<Vec3, SimError> {
        (self.plan.attention_point)(env, attention)
    }

    /// The joint targets for the env step that ends at `target_time_s` (the env's time plus
    /// one step), in the action layout. `look_at` is where the camera arm should point.
    pub fn act(
        &mut self,
        env: &Env,
        target_time_s: f64,
        look_at: Vec3,
    ) -> Result<[f32; ACTION_DIM], SimError> {
        while let Some(stage) = self.plan.stages.get(self.stage) {
            if target_time_s < self.stage_start_s + stage.duration_s {
                break;
            }
            let next_start = self.stage_start_s + stage.duration_s;
            self.begin_stage(env, self.stage + 1, next_start)?;
        }
        let alpha = self
            .plan
            .stages
            .get(self.stage)
            .map_or(1.0, |s| geometry::min_jerk((target_time_s - self.stage_start_s) / s.duration_s));
        let mut action = [0.0f32; ACTION_DIM];
        let dt = (target_time_s - self.joints_time_s).max(1e-6);
        self.joints_time_s = target_time_s;
        let velocity =
            |new: &[f64], old: &[f64]| new.iter().zip(old).map(|(a, b)| (a - b) / dt).collect::<Vec<_>>();
        for (arm, from, to) in
            [(Arm::Left, self.from.left, self.to.left), (Arm::Right, self.from.right, self.to.right)]
        {
            let pos = geometry::lerp3(from.pos, to.pos, alpha);
            let rot = geometry::quat_to_mat(geometry::slerp(from.quat, to.quat, alpha));
            let k = if arm == Arm::Left { 0 } else { 1 };
            let sol = if self.plan.retry_other_wrist {
                self.ik.solve_tcp_either_wrist(arm, pos, &rot, &self.joints[k])
            } else {
                self.ik.solve_tcp(arm, pos, Some(&rot), &self.joints[k])
            };
            let v = velocity(&sol.joints, &self.joints[k]);
            self.joints[k] = sol.joints;
            let o = arm.action_offset();
            for (i, q) in self.ik.actuator_targets(arm, &self.joints[k], &v).iter().enumerate() {
                action[o + i] = *q as f32;
            }
            let g = from.gripper + (to.gripper - from.gripper) * alpha;
            action[arm.gripper_index().unwrap_or(o + 6)] = g as f32;
        }
        self.camera_target = look_at;
        let sol = self.ik.solve_look_at(self.camera_target, &self.joints[2]);
        let v = velocity(&sol.joints, &self.joints[2]);
        self.joints[2] = sol.joints;
        for (i, q) in self.ik.actuator_targets(Arm::Camera, &self.joints[2], &v).iter().enumerate() {
            action[Arm::Camera.action_offset() + i] = *q as f32;
        }
        Ok(action)
    }

    /// The task's main object (see [`ExpertPlan::primary_body`]).
    pub fn primary_body(&self) -> &'static str {
        self.plan.primary_body
    }

    /// True once every stage has run.
    pub fn finished(&self) -> bool {
        self.stage >= self.plan.stages.len()
    }
}

/// One recorded frame: the observation, the gaze while it was shown, and the action taken.
#[derive(Clone, Debug)]
pub struct DemoFrame {
    /// What the robot saw.
    pub observation: Observation,
    /// Where the (synthetic) operator looked at that moment.
    pub gaze: GazeSample,
    /// The joint targets commanded from this frame.
    pub action: [f32; ACTION_DIM],
    /// End-effector poses at the frame, world frame, 4×4 row-major homogeneous transforms of
    /// the left, right and camera arm's [`Arm::pose_site`] (the datasets' `*_arm_pose`).
    pub ee_poses: [[f32; 16]; 3],
    /// Reward stage reached by that action.
    pub reward: u8,
}

/// The outcome of a scripted episode.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EpisodeSummary {
    /// Frames recorded.
    pub frames: usize,
    /// Highest reward stage reached.
    pub max_reward: u8,
    /// Reward 5 was reached.
    pub success: bool,
}

/// A site's world pose as a 4×4 row-major homogeneous transform.
pub fn site_transform(env: &Env, site: &str) -> Result<[f32; 16], SimError> {
    let (p, m) = env.site_pose(site)?;
    let mut t = [0.0f32; 16];
    for r in 0..3 {
        for c in 0..3 {
            t[4 * r + c] = m[3 * r + c] as f32;
        }
        t[4 * r + 3] = p[r] as f32;
    }
    t[15] = 1.0;
    Ok(t)
}

/// Where the stereo camera looks in its start pose: its optical axis meets the table.
fn initial_look_point(env: &Env) -> Result<Vec3, SimError> {
    let (eye, m) = env.site_pose(Arm::Camera.tool_site())?;
    let axis = [m[0], m[3], m[6]];
    let t = if axis[2] < -1e-6 { -eye[2] / axis[2] } else { 0.5 };
    Ok(geometry::add_scaled(eye, t, axis))
}

/// The scripted expert paired with its synthetic gaze, as collection and evaluation both run
/// it: each step picks what to attend to (looking ahead before a stage change), advances the
/// gaze model towards it, and points the camera arm at the head direction.
pub struct GazingExpert {
    /// The expert.
    pub expert: ScriptedExpert,
    /// Its gaze model.
    pub gaze: SyntheticGaze,
    /// Bodies other than the needle that glances may go to.
    elsewhere: Vec<String>,
}

/// Where the gazing expert looked at one step.
#[derive(Clone, Copy, Debug)]
pub struct Look {
    /// Gaze point, world frame.
    pub point: Vec3,
    /// Head (camera-arm) target, world frame.
    pub head: Vec3,
    /// True during a glance away.
    pub glancing: bool,
}

impl GazingExpert {
    /// Plans from the current scene (call right after reset).
    pub fn new(env: &Env, seed: u64, gaze_config: GazeConfig) -> Result<Self, SimError> {
        let expert = ScriptedExpert::new(env)?;
        let gaze = SyntheticGaze::new(seed, gaze_config, initial_look_point(env)?);
        let elsewhere = env
            .layout()
            .map(|l| {
                l.objects.iter().map(|o| o.name.clone()).filter(|n| n != expert.primary_body()).collect()
            })
            .unwrap_or_default();
        Ok(GazingExpert { expert, gaze, elsewhere })
    }

    /// Where to look and the action for the env step that starts now.
    pub fn step(&mut self, env: &Env) -> Result<(Look, [f32; ACTION_DIM]), SimError> {
        let now = env.time_s();
        let dt = env.config().rate.step_dt_s();
        let attention = if self.expert.time_to_next_stage_s(now) < self.gaze.config().lead_s {
            self.expert.next_attention()
        } else {
            self.expert.attention()
        };
        let target = self.expert.attention_point(env, attention)?;
        let mut elsewhere = Vec::with_capacity(self.elsewhere.len());
        for name in &self.elsewhere {
            elsewhere.push(env.body_pose(name)?.0);
        }
        let (point, head, glancing) = self.gaze.advance(now, dt, target, &elsewhere);
        let action = self.expert.act(env, now + dt, head)?;
        Ok((Look { point, head, glancing }, action))
    }
}

/// Noise injected into the executed joint targets of the two gripper arms while the recorded
/// action stays the expert's clean target (DART-style recovery demonstrations: the expert,
/// closed loop, steers back, and the labels show how). Per joint an Ornstein–Uhlenbeck process
/// with stationary standard deviation `std_rad` and time constant `time_constant_s`; grippers
/// and the camera arm are left alone.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActionNoise {
    /// Stationary standard deviation per arm joint, radians.
    pub std_rad: f64,
    /// Correlation time, seconds (0: independent per step).
    pub time_constant_s: f64,
}

impl ActionNoise {
    /// Noise of standard deviation `std_rad` (> 0) and correlation time `time_constant_s` (≥ 0).
    pub fn new(std_rad: f64, time_constant_s: f64) -> Result<Self, SimError> {
        if !(std_rad.is_finite() && std_rad > 0.0 && time_constant_s >= 0.0) {
            return Err(SimError::InvalidConfig(format!(
                "action noise needs a positive standard deviation in radians and a time constant ≥ 0 s (got {std_rad} rad, {time_constant_s} s): --action-noise, --action-noise-tau"
            )));
        }
        Ok(ActionNoise { std_rad, time_constant_s })
    }

    /// One step of the process over `dt_s`: `x ← a·x + σ·√(1 − a²)·n`, `a = exp(−dt/τ)`, for
    /// standard normal draws `n`.
    pub fn advance(&self, state: &mut [f64; 12], dt_s: f64, normal: &[f64; 12]) {
        let a = if self.time_constant_s > 0.0 { (-dt_s / self.time_constant_s).exp() } else { 0.0 };
        let b = self.std_rad * (1.0 - a * a).sqrt();
        for (x, n) in state.iter_mut().zip(normal) {
            *x = a * *x + b * n;
        }
    }
}

/// Runs one scripted episode with synthetic gaze from `reset(seed, variant)` to success or the
/// step budget, calling `on_frame` for every frame. Gaze is projected at `gaze_image_size`
/// (width, height), the resolution the dataset stores.
pub fn run_scripted_episode(
    env: &mut Env,
    seed: u64,
    variant: TaskVariant,
    gaze_config: GazeConfig,
    gaze_image_size: (u32, u32),
    on_frame: impl FnMut(DemoFrame) -> Result<(), SimError>,
) -> Result<EpisodeSummary, SimError> {
    run_scripted_episode_with_noise(env, seed, variant, gaze_config, gaze_image_size, None, on_frame)
}

/// [`run_scripted_episode`], executing the expert's targets plus `noise` (seeded by `seed`)
/// while each frame records the clean target as its action.
pub fn run_scripted_episode_with_noise(
    env: &mut Env,
    seed: u64,
    variant: TaskVariant,
    gaze_config: GazeConfig,
    gaze_image_size: (u32, u32),
    noise: Option<ActionNoise>,
    mut on_frame: impl FnMut(DemoFrame) -> Result<(), SimError>,
) -> Result<EpisodeSummary, SimError> {
    use rand::SeedableRng;
    let mut observation = env.reset(seed, variant)?;
    let mut agent = GazingExpert::new(env, seed, gaze_config)?;
    let (mut frames, mut max_reward) = (0, 0);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x4E01_5E00_D1A7_0000);
    let mut offsets = [0.0f64; 12];
    let dt_s = env.config().rate.step_dt_s();
    loop {
        let (look, action) = agent.step(env)?;
        let mut executed = action;
        if let Some(n) = noise {
            let normal: [f64; 12] = std::array::from_fn(|_| standard_normal(&mut rng));
            n.advance(&mut offsets, dt_s, &normal);
            for (i, x) in robot::gripper_arm_joint_indices().into_iter().zip(&offsets) {
                executed[i] += *x as f32;
            }
        }
        let sample = agent.gaze.sample(env, look.point, look.head, look.glancing, gaze_image_size)?;
        let ee_poses = [
            site_transform(env, Arm::Left.pose_site())?,
            site_transform(env, Arm::Right.pose_site())?,
            site_transform(env, Arm::Camera.pose_site())?,
        ];
        let step = env.step(&executed)?;
        max_reward = max_reward.max(step.reward);
        frames += 1;
        on_frame(DemoFrame { observation, gaze: sample, action, ee_poses, reward: step.reward })?;
        observation = step.observation;
        if step.done {
            return Ok(EpisodeSummary { frames, max_reward, success: step.success });
        }
    }
}

/// A standard normal draw (Box–Muller).
fn standard_normal(rng: &mut impl rand::Rng) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>();
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The camera whose image the gaze refers to (the left stereo camera, SPEC §3).
pub const GAZE_CAMERA: Camera = Camera::ZedLeft;

#[cfg(test)]
mod noise_tests {
    use super::ActionNoise;

    #[test]
    fn ornstein_uhlenbeck_step_by_hand() {
        // τ = dt / ln 2 → a = ½, b = 0.1·√¾: 0.2 → 0.1 + 0.0866 with a unit draw.
        let n = ActionNoise { std_rad: 0.1, time_constant_s: 0.04 / std::f64::consts::LN_2 };
        let mut x = [0.2; 12];
        n.advance(&mut x, 0.04, &[1.0; 12]);
        assert!((x[0] - (0.1 + 0.1 * 0.75f64.sqrt())).abs() < 1e-12, "{}", x[0]);
        // τ = 0: independent draws scaled by σ.
        let white = ActionNoise { std_rad: 0.05, time_constant_s: 0.0 };
        white.advance(&mut x, 0.04, &[-2.0; 12]);
        assert!((x[11] + 0.1).abs() < 1e-12);
    }
}
