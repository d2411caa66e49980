//! The scripted thread-needle expert: a closed-loop sequence of Cartesian stages, turned into
//! joint targets by inverse kinematics at every env step.
//!
//! The right gripper grasps the needle top-down near its right end, lifts it to the height of
//! the wall's hole, and pushes it through along −x; the left gripper takes the protruding end
//! top-down on the far side, the right one lets go and withdraws, and the left pulls the needle
//! out of the hole along −x, then lifts it (reward 5).
//!
//! The arms have no gravity compensation (as in the original), so a position target alone sags
//! and lags: each commanded joint target is the IK solution plus what its actuator needs to hold
//! the arm there against gravity and to move it against damping and friction
//! ([`IkSolver::actuator_targets`]). Targets that depend on where things really are (the grasp offset, the needle
//! after insertion) are measured from the simulation when their stage starts, so small slips
//! do not accumulate. Each stage also names what the operator would look at
//! ([`Attention`]), which the synthetic gaze model uses.

use crate::env::Observation;
use crate::gaze::{GazeConfig, GazeSample, SyntheticGaze};
use crate::geometry::{self, Mat3, Quat, Vec3};
use crate::ik::{IkConfig, IkSolver};
use crate::robot::{self, Arm, ACTION_DIM};
use crate::task::thread_needle::{HOLE, NEEDLE_CENTRE_Z_M, NEEDLE_HALF_SIZE_M};
use crate::{Camera, Env, SimError, Variant};

/// What the expert's next action concerns: the place an operator's eyes would go.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Attention {
    /// Where the right gripper will grasp the needle.
    NeedleGrasp,
    /// The hole in the wall.
    Slot,
    /// The needle's end protruding on the far side, where the left gripper will take it.
    NeedleTip,
    /// The needle in the left gripper as it is pulled clear.
    NeedleHeld,
}

/// Height of the `<arm>_gripper` site above the needle's centre when grasping top-down: the
/// fingertip spheres then sit at the needle's mid-height and the finger tips ~5 mm above the
/// table.
const GRASP_TCP_ABOVE_CENTRE_M: f64 = 0.013;
/// Grasp point of each gripper along the needle, from its centre (right: +x end, left: −x).
const GRASP_FROM_CENTRE_M: f64 = 0.035;
/// Height of the hole's centre above the wall origin (assets/tasks/thread_needle.xml).
const SLOT_CENTRE_Z_M: f64 = (HOLE.z_range_m.0 + HOLE.z_range_m.1) / 2.0;
/// Needle centre x relative to the wall when the needle waits in front of the hole, and when
/// it is fully inserted (its left end then protrudes 5.5 cm beyond the far face).
const PRE_INSERT_X_M: f64 = 0.085;
const INSERTED_X_M: f64 = -0.015;
/// How far the left gripper pulls the needle along −x after the hand-over: its right end then
/// clears the wall's far face (and the hole's sensor) by 1.5 cm.
const PULL_OUT_X_M: f64 = 0.065;
/// Hover height above a grasp point before descending.
const HOVER_M: f64 = 0.08;
/// Height of the right gripper's site after lifting the needle.
const LIFT_Z_M: f64 = 0.10;
/// Where the left gripper's site waits during the insertion, in x from the wall: its
/// fingertips then stay ~10 cm short of the needle's protruding end. (Both grippers top-down
/// would put their wrist cameras into each other: the left takes the needle level, from −x.)
const LEFT_WAIT_X_M: f64 = -0.16;

#[derive(Clone, Copy, Debug)]
struct ArmTarget {
    pos: Vec3,
    quat: Quat,
    gripper: f64,
}

/// Computes a stage's end targets (left, right) from the simulation at stage start.
type PlanFn = fn(&Env, &Targets) -> Result<(ArmTarget, ArmTarget), SimError>;

/// One stage: a duration, where each gripper arm's TCP goes, and what to look at.
struct Stage {
    duration_s: f64,
    attention: Attention,
    plan: PlanFn,
}

/// The commanded targets at the end of the previous stage.
#[derive(Clone, Copy, Debug)]
struct Targets {
    left: ArmTarget,
    right: ArmTarget,
    /// TCP minus needle centre when the right gripper closed (world frame).
    grasp_offset: Vec3,
}

/// The gripper level, pointing along +x (left arm) or −x (right arm), fingers closing along
/// world y: the start orientation.
fn level(arm: Arm) -> Quat {
    match arm {
        Arm::Right => [0.0, 0.0, 0.0, 1.0],
        _ => [1.0, 0.0, 0.0, 0.0],
    }
}

fn top_down(arm: Arm) -> Quat {
    // Columns: gripper x straight down, gripper y along ∓world y, z completing the frame.
    let m: Mat3 = match arm {
        Arm::Right => [0.0, 0.0, -1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 0.0],
        _ => [0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0],
    };
    geometry::mat_to_quat(&m)
}

/// The needle's centre (its body origin is its bottom centre), world frame.
fn needle(env: &Env) -> Result<Vec3, SimError> {
    let (pos, quat) = env.body_pose("needle")?;
    let up = geometry::mat_mul_vec(&geometry::quat_to_mat(quat), [0.0, 0.0, NEEDLE_CENTRE_Z_M]);
    Ok(add(pos, up))
}

/// The wall's origin: on the table at its centre.
fn wall(env: &Env) -> Result<Vec3, SimError> {
    Ok(env.body_pose("wall")?.0)
}

fn add(a: Vec3, b: Vec3) -> Vec3 {
    geometry::add_scaled(a, 1.0, b)
}

fn stages() -> Vec<Stage> {
    vec![
        Stage {
            duration_s: 1.2,
            attention: Attention::NeedleGrasp,
            plan: |env, t| {
                let n = needle(env)?;
                let right = ArmTarget {
                    pos: [n[0] + GRASP_FROM_CENTRE_M, n[1], n[2] + GRASP_TCP_ABOVE_CENTRE_M + HOVER_M],
                    quat: top_down(Arm::Right),
                    gripper: 1.0,
                };
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: Attention::NeedleGrasp,
            plan: |env, t| {
                let n = needle(env)?;
                let right = ArmTarget {
                    pos: [n[0] + GRASP_FROM_CENTRE_M, n[1], n[2] + GRASP_TCP_ABOVE_CENTRE_M],
                    ..t.right
                };
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 0.5,
            attention: Attention::NeedleGrasp,
            plan: |_, t| Ok((t.left, ArmTarget { gripper: 0.0, ..t.right })),
        },
        Stage {
            duration_s: 1.0,
            attention: Attention::Slot,
            plan: |_, t| {
                let mut right = t.right;
                right.pos[2] = LIFT_Z_M;
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 1.2,
            attention: Attention::Slot,
            plan: |env, t| {
                let b = wall(env)?;
                let right = ArmTarget {
                    pos: add([b[0] + PRE_INSERT_X_M, b[1], b[2] + SLOT_CENTRE_Z_M], t.grasp_offset),
                    ..t.right
                };
                // The left gripper waits level, fingers along +x, well clear of the wall.
                let left = ArmTarget {
                    pos: [b[0] + LEFT_WAIT_X_M, b[1], b[2] + SLOT_CENTRE_Z_M],
                    quat: level(Arm::Left),
                    gripper: 1.0,
                };
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 1.4,
            attention: Attention::Slot,
            plan: |env, t| {
                let b = wall(env)?;
                let right = ArmTarget {
                    pos: add([b[0] + INSERTED_X_M, b[1], b[2] + SLOT_CENTRE_Z_M], t.grasp_offset),
                    ..t.right
                };
                Ok((t.left, right))
            },
        },
        Stage {
            duration_s: 1.0,
            attention: Attention::NeedleTip,
            plan: |env, t| {
                // Slide the open fingers along the needle's axis over its protruding end.
                let n = needle(env)?;
                let left = ArmTarget { pos: [n[0] - GRASP_FROM_CENTRE_M, n[1], n[2]], ..t.left };
                Ok((left, t.right))
            },
        },
        Stage {
            duration_s: 0.5,
            attention: Attention::NeedleTip,
            plan: |_, t| Ok((ArmTarget { gripper: 0.0, ..t.left }, t.right)),
        },
        Stage {
            duration_s: 0.4,
            attention: Attention::NeedleTip,
            plan: |_, t| Ok((t.left, ArmTarget { gripper: 1.0, ..t.right })),
        },
        Stage {
            duration_s: 1.0,
            attention: Attention::NeedleHeld,
            plan: |_, t| {
                let mut right = t.right;
                right.pos = add(right.pos, [0.06, 0.0, 0.08]);
                // Straight out of the hole first: lifting inside it would jam on the hole's edge.
                let mut left = t.left;
                left.pos = add(left.pos, [-PULL_OUT_X_M, 0.0, 0.0]);
                Ok((left, right))
            },
        },
        Stage {
            duration_s: 0.8,
            attention: Attention::NeedleHeld,
            plan: |_, t| {
                let mut left = t.left;
                left.pos = add(left.pos, [-0.03, 0.0, 0.08]);
                Ok((left, t.right))
            },
        },
    ]
}

/// Index of the stage after which the right gripper holds the needle (its grasp offset is
/// measured then).
const GRASP_CLOSED_STAGE: usize = 2;

/// The scripted expert. Create one per episode, after `Env::reset`.
pub struct ScriptedExpert {
    ik: IkSolver,
    stages: Vec<Stage>,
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
            grasp_offset: [0.0; 3],
        };
        let mut expert = ScriptedExpert {
            ik,
            stages: stages(),
            stage: 0,
            stage_start_s: 0.0,
            from: targets,
            to: targets,
            joints: [start.clone(), start, robot::CAMERA_ARM_START.to_vec()],
            joints_time_s: env.time_s(),
            camera_target: needle(env)?,
        };
        expert.begin_stage(env, 0, 0.0)?;
        Ok(expert)
    }

    fn begin_stage(&mut self, env: &Env, index: usize, now_s: f64) -> Result<(), SimError> {
        self.from = self.to;
        if index == GRASP_CLOSED_STAGE + 1 {
            // The needle now sits wherever the fingers put it: remember where, relative to the TCP.
            let (tcp, _) = env.site_pose(Arm::Right.tool_site())?;
            self.from.grasp_offset = geometry::sub(tcp, needle(env)?);
        }
        self.stage = index;
        self.stage_start_s = now_s;
        if let Some(stage) = self.stages.get(index) {
            let (left, right) = (stage.plan)(env, &self.from)?;
            self.to = Targets { left, right, grasp_offset: self.from.grasp_offset };
        }
        Ok(())
    }

    /// What the current stage concerns.
    pub fn attention(&self) -> Attention {
        self.stages.get(self.stage).map_or(Attention::NeedleHeld, |s| s.attention)
    }

    /// The attention after the current stage (where the eyes go a few hundred ms early).
    pub fn next_attention(&self) -> Attention {
        self.stages.get(self.stage + 1).map_or(self.attention(), |s| s.attention)
    }

    /// Seconds until the current stage ends (infinite after the last one).
    pub fn time_to_next_stage_s(&self, now_s: f64) -> f64 {
        self.stages.get(self.stage).map_or(f64::INFINITY, |s| self.stage_start_s + s.duration_s - now_s)
    }

    /// The world point that `attention` refers to in the current scene.
    pub fn attention_point(&self, env: &Env, attention: Attention) -> Result<Vec3, SimError> {
        let n = needle(env)?;
        let b = wall(env)?;
        Ok(match attention {
            Attention::NeedleGrasp => [n[0] + GRASP_FROM_CENTRE_M, n[1], n[2]],
            Attention::Slot => [b[0], b[1], SLOT_CENTRE_Z_M],
            Attention::NeedleTip => {
                let (_, q) = env.body_pose("needle")?;
                let axis = geometry::mat_mul_vec(&geometry::quat_to_mat(q), [1.0, 0.0, 0.0]);
                // The end farther toward −x world.
                let s = if axis[0] > 0.0 { -1.0 } else { 1.0 };
                geometry::add_scaled(n, s * (NEEDLE_HALF_SIZE_M[0] - 0.015), axis)
            }
            Attention::NeedleHeld => n,
        })
    }

    /// The joint targets for the env step that ends at `target_time_s` (the env's time plus
    /// one step), in the action layout. `look_at` is where the camera arm should point.
    pub fn act(
        &mut self,
        env: &Env,
        target_time_s: f64,
        look_at: Vec3,
    ) -> Result<[f32; ACTION_DIM], SimError> {
        while let Some(stage) = self.stages.get(self.stage) {
            if target_time_s < self.stage_start_s + stage.duration_s {
                break;
            }
            let next_start = self.stage_start_s + stage.duration_s;
            self.begin_stage(env, self.stage + 1, next_start)?;
        }
        let alpha = self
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
            let sol = self.ik.solve_tcp(arm, pos, Some(&rot), &self.joints[k]);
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

    /// True once every stage has run.
    pub fn finished(&self) -> bool {
        self.stage >= self.stages.len()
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
            .map(|l| l.objects.iter().map(|o| o.name.clone()).filter(|n| n != "needle").collect())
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

/// Runs one scripted episode with synthetic gaze from `reset(seed, variant)` to success or the
/// step budget, calling `on_frame` for every frame. Gaze is projected at `gaze_image_size`
/// (width, height), the resolution the dataset stores.
pub fn run_scripted_episode(
    env: &mut Env,
    seed: u64,
    variant: Variant,
    gaze_config: GazeConfig,
    gaze_image_size: (u32, u32),
    mut on_frame: impl FnMut(DemoFrame) -> Result<(), SimError>,
) -> Result<EpisodeSummary, SimError> {
    let mut observation = env.reset(seed, variant)?;
    let mut agent = GazingExpert::new(env, seed, gaze_config)?;
    let (mut frames, mut max_reward) = (0, 0);
    loop {
        let (look, action) = agent.step(env)?;
        let sample = agent.gaze.sample(env, look.point, look.head, look.glancing, gaze_image_size)?;
        let ee_poses = [
            site_transform(env, Arm::Left.pose_site())?,
            site_transform(env, Arm::Right.pose_site())?,
            site_transform(env, Arm::Camera.pose_site())?,
        ];
        let step = env.step(&action)?;
        max_reward = max_reward.max(step.reward);
        frames += 1;
        on_frame(DemoFrame { observation, gaze: sample, action, ee_poses, reward: step.reward })?;
        observation = step.observation;
        if step.done {
            return Ok(EpisodeSummary { frames, max_reward, success: step.success });
        }
    }
}

/// The camera whose image the gaze refers to (the left stereo camera, SPEC §3).
pub const GAZE_CAMERA: Camera = Camera::ZedLeft;
