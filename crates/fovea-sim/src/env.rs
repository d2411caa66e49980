//! The environment: reset to a seeded layout, step with 21-D joint targets, observe state,
//! environment state and camera images.
//!
//! Timing (SPEC §2): one physics step is [`robot::PHYSICS_DT_S`]; a control tick is
//! [`robot::CONTROL_DT_S`] (20 physics steps, 25 Hz). At [`ControlRate::Policy`] one env step is
//! 3 ticks (8.333 Hz) and the joint target moves linearly from the previous target to the new
//! one over those ticks; at [`ControlRate::Recording`] one env step is one tick (25 Hz).

use crate::camera::Camera;
use crate::geometry::{Mat3, Quat, Vec3};
use crate::image::Image;
use crate::mjcf::{self, AssetPaths, VisualProfile, MAX_RENDER_SIZE};
use crate::robot::{self, Arm, ACTION_DIM, ACTUATOR_NAMES, ENV_STATE_DIM};
use crate::task::thread_needle::{self, NeedleContacts};
use crate::task::{Layout, Task, Variant};
use crate::SimError;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// How many control ticks one env step spans.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlRate {
    /// 3 ticks per step, 8.333 Hz, target interpolated: the policy's rate. Default.
    #[default]
    Policy,
    /// 1 tick per step, 25 Hz: the rate datasets are recorded at.
    Recording,
}

impl ControlRate {
    /// Control ticks per env step.
    pub fn ticks_per_step(self) -> u32 {
        match self {
            ControlRate::Policy => robot::POLICY_TICKS_PER_STEP,
            ControlRate::Recording => 1,
        }
    }

    /// Duration of one env step, seconds.
    pub fn step_dt_s(self) -> f64 {
        robot::CONTROL_DT_S * self.ticks_per_step() as f64
    }
}

/// Configuration of an [`Env`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EnvConfig {
    /// The task. Default: thread-needle.
    pub task: Task,
    /// Cameras rendered into each observation; none means no images. Default: `zed_cam_left`.
    pub cameras: Vec<Camera>,
    /// Image width, pixels. Default: 320 (the policy's resolution, SPEC §5).
    pub image_width: u32,
    /// Image height, pixels. Default: 240.
    pub image_height: u32,
    /// Env step rate. Default: policy (8.333 Hz).
    pub rate: ControlRate,
    /// Episode length in env steps; `None` = the task's duration at `rate` (91 policy steps for
    /// thread-needle). Default: `None`.
    pub max_steps: Option<u32>,
    /// Rendering quality. Default: cpu.
    pub visual: VisualProfile,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            task: Task::ThreadNeedle,
            cameras: vec![Camera::ZedLeft],
            image_width: 320,
            image_height: 240,
            rate: ControlRate::Policy,
            max_steps: None,
            visual: VisualProfile::Cpu,
        }
    }
}

impl EnvConfig {
    /// Preset for policy rollouts: 8.333 Hz, left stereo image at 240×320 (SPEC §5).
    #[must_use]
    pub fn policy() -> Self {
        EnvConfig::default()
    }

    /// Preset for recording datasets: 25 Hz (SPEC §4), all cameras at 240×320.
    #[must_use]
    pub fn recording() -> Self {
        EnvConfig { rate: ControlRate::Recording, cameras: Camera::ALL.to_vec(), ..EnvConfig::default() }
    }

    /// Sets the cameras.
    #[must_use]
    pub fn with_cameras(mut self, cameras: Vec<Camera>) -> Self {
        self.cameras = cameras;
        self
    }

    /// Sets the image size, pixels.
    #[must_use]
    pub fn with_image_size(mut self, width: u32, height: u32) -> Self {
        self.image_width = width;
        self.image_height = height;
        self
    }

    /// Sets the episode length in env steps.
    #[must_use]
    pub fn with_max_steps(mut self, max_steps: u32) -> Self {
        self.max_steps = Some(max_steps);
        self
    }

    /// Episode length in env steps.
    pub fn episode_steps(&self) -> u32 {
        self.max_steps
            .unwrap_or_else(|| (self.task.episode_duration_s() / self.rate.step_dt_s() + 1e-9).floor() as u32)
    }

    /// Checks the values; errors quote them.
    pub fn validate(&self) -> Result<(), SimError> {
        check_image_size(self.image_width, self.image_height)?;
        if self.max_steps == Some(0) {
            return Err(SimError::InvalidConfig("max_steps must be at least 1".into()));
        }
        Ok(())
    }
}

fn check_image_size(width: u32, height: u32) -> Result<(), SimError> {
    let (max_w, max_h) = MAX_RENDER_SIZE;
    if width == 0 || height == 0 || width > max_w || height > max_h {
        return Err(SimError::InvalidConfig(format!(
            "image size {width}x{height} is outside 1x1..{max_w}x{max_h} (width x height)"
        )));
    }
    Ok(())
}

/// What the robot sees after a reset or a step.
#[derive(Clone, Debug, PartialEq)]
pub struct Observation {
    /// Joint positions in the action layout (SPEC §2); grippers normalised 0..=1.
    pub state: [f32; ACTION_DIM],
    /// Needle position + quaternion (w, x, y, z), then the block's (world frame).
    pub environment_state: [f32; ENV_STATE_DIM],
    /// One image per configured camera.
    pub images: BTreeMap<Camera, Image>,
    /// Env steps since reset.
    pub step_index: u32,
    /// Simulated time since reset, seconds.
    pub time_s: f64,
}

/// The result of [`Env::step`].
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step.
    pub observation: Observation,
    /// Reward stage 0..=5 after the step (SPEC §2).
    pub reward: u8,
    /// Reward 5 was reached.
    pub success: bool,
    /// The episode is over: success, or the step budget is spent.
    pub done: bool,
}

/// MuJoCo ids the task needs, resolved once per compiled scene.
struct TaskIds {
    needle_body: usize,
    block_body: usize,
    table_geom: usize,
    /// Bodies of each gripper: (gripper link, left finger, right finger).
    right_gripper: [usize; 3],
    left_gripper: [usize; 3],
}

/// A compiled scene and its simulation state.
struct Scene {
    /// Which extra MJCF files it was built with (variants sharing it share this key).
    key: &'static [&'static str],
    data: MjData<Box<MjModel>>,
    ids: TaskIds,
    /// qpos address of the joint each actuator drives, and of the mirrored second fingers.
    actuated_qpos: [usize; ACTION_DIM],
    second_finger_qpos: [usize; 2],
    camera_ids: BTreeMap<Camera, usize>,
    /// The scene's own light directions and colours, restored for non-lighting variants.
    default_lights: Vec<([f64; 3], [f32; 3])>,
    /// The scene's own headlight (ambient, diffuse).
    default_headlight: ([f32; 3], [f32; 3]),
}

struct Episode {
    layout: Layout,
    threaded: bool,
    steps: u32,
    /// Joint targets of the last step (the interpolation's start), actuator units.
    target: [f64; ACTION_DIM],
}

/// The simulated robot and task. Not `Send`: it owns an OpenGL context.
pub struct Env {
    config: EnvConfig,
    paths: AssetPaths,
    scene: Option<Scene>,
    renderers: Vec<((u32, u32), MjRenderer)>,
    episode: Option<Episode>,
}

fn id_of(model: &MjModel, kind: MjtObjBase, name: &str) -> Result<usize, SimError> {
    model.name_to_id(kind, name).ok_or_else(|| SimError::ModelLoad {
        variant: "assembled".into(),
        message: format!("the MJCF has no {kind:?} named '{name}' (assets/ out of date?)"),
    })
}

impl Env {
    /// Creates an environment; the scene is compiled at the first [`Env::reset`].
    pub fn new(config: EnvConfig) -> Result<Env, SimError> {
        config.validate()?;
        let paths = AssetPaths::locate()?;
        Ok(Env { config, paths, scene: None, renderers: Vec::new(), episode: None })
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.config
    }

    /// The MJCF of the task in `variant`, as MuJoCo will load it.
    pub fn mjcf(&self, variant: Variant) -> Result<String, SimError> {
        mjcf::assemble(&self.paths, self.config.task, variant, self.config.visual)
    }

    fn load_scene(&mut self, variant: Variant) -> Result<(), SimError> {
        if self.scene.as_ref().is_some_and(|s| s.key == variant.scene_key()) {
            return Ok(());
        }
        let xml = self.mjcf(variant)?;
        let model = MjModel::from_xml_string(&xml)
            .map_err(|e| SimError::ModelLoad { variant: variant.name().into(), message: e.to_string() })?;
        let body = |n: &str| id_of(&model, MjtObjBase::mjOBJ_BODY, n);
        let gripper = |side: &str| -> Result<[usize; 3], SimError> {
            Ok([
                body(&format!("{side}/gripper_link"))?,
                body(&format!("{side}/left_finger_link"))?,
                body(&format!("{side}/right_finger_link"))?,
            ])
        };
        let ids = TaskIds {
            needle_body: body("needle")?,
            block_body: body("block")?,
            table_geom: id_of(&model, MjtObjBase::mjOBJ_GEOM, "table")?,
            right_gripper: gripper("right")?,
            left_gripper: gripper("left")?,
        };
        let qpos_of = |joint: &str| -> Result<usize, SimError> {
            let j = id_of(&model, MjtObjBase::mjOBJ_JOINT, joint)?;
            Ok(model.jnt_qposadr()[j] as usize)
        };
        let mut actuated_qpos = [0usize; ACTION_DIM];
        for (i, slot) in actuated_qpos.iter_mut().enumerate() {
            *slot = qpos_of(&robot::actuated_joint_name(i))?;
        }
        let second_finger_qpos = [qpos_of("left/right_finger")?, qpos_of("right/right_finger")?];
        // The actuators must be in the SPEC order, which the rest of fovea relies on.
        for (i, name) in ACTUATOR_NAMES.iter().enumerate() {
            if model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name) != Some(i) {
                return Err(SimError::ModelLoad {
                    variant: variant.name().into(),
                    message: format!("actuator {i} is not '{name}' (assets/scene.xml out of order)"),
                });
            }
        }
        let mut camera_ids = BTreeMap::new();
        for cam in Camera::ALL {
            camera_ids.insert(cam, id_of(&model, MjtObjBase::mjOBJ_CAMERA, cam.name())?);
        }
        let default_lights =
            model.light_dir().iter().copied().zip(model.light_diffuse().iter().copied()).collect();
        let default_headlight = (model.vis().headlight.ambient, model.vis().headlight.diffuse);
        let data = MjData::new(Box::new(model));
        self.scene = Some(Scene {
            key: variant.scene_key(),
            data,
            ids,
            actuated_qpos,
            second_finger_qpos,
            camera_ids,
            default_lights,
            default_headlight,
        });
        Ok(())
    }

    fn scene_mut(&mut self) -> Result<&mut Scene, SimError> {
        self.scene.as_mut().ok_or(SimError::NotReset)
    }

    /// Starts an episode: the layout of `(task, variant, seed)`, the robot in its start pose.
    /// Deterministic: equal arguments give equal observations, images included.
    pub fn reset(&mut self, seed: u64, variant: Variant) -> Result<Observation, SimError> {
        self.load_scene(variant)?;
        let layout = Layout::sample(self.config.task, variant, seed);
        let scene = self.scene_mut()?;
        scene.data.reset();
        apply_lights(scene, &layout)?;
        let start = robot::start_action();
        let target = action_to_targets(&start);
        set_robot_positions(scene, &target);
        for object in &layout.objects {
            set_free_pose(scene, &object.name, object.pos, object.quat)?;
        }
        scene.data.ctrl_mut().copy_from_slice(&target);
        scene.data.forward();
        self.episode = Some(Episode { layout, threaded: false, steps: 0, target });
        self.observe()
    }

    /// Advances one env step towards the joint targets `action` (SPEC §2 layout: joint angles
    /// in radians, grippers 0..=1). Values beyond a joint's range are limited by its actuator;
    /// NaN or infinity is an error.
    pub fn step(&mut self, action: &[f32]) -> Result<Step, SimError> {
        let action = validate_action(action)?;
        let ticks = self.config.rate.ticks_per_step();
        let substeps = robot::physics_steps_per_tick();
        let max_steps = self.config.episode_steps();
        let episode = self.episode.as_mut().ok_or(SimError::NotReset)?;
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        let new_target = action_to_targets(&action);
        for tick in 1..=ticks {
            let alpha = tick as f64 / ticks as f64;
            for (c, (from, to)) in
                scene.data.ctrl_mut().iter_mut().zip(episode.target.iter().zip(&new_target))
            {
                *c = from + (to - from) * alpha;
            }
            for _ in 0..substeps {
                scene.data.step();
            }
            // Checked every tick: a fast pass through the slot is not missed between steps.
            episode.threaded |= needle_in_slot(scene);
        }
        // Recompute positions and contacts for the state after the last physics step, so that
        // the reward, the state and the images all describe the same instant.
        scene.data.forward();
        episode.threaded |= needle_in_slot(scene);
        episode.target = new_target;
        episode.steps += 1;
        let reward = thread_needle::reward_stage(&needle_contacts(scene), episode.threaded);
        let success = reward == 5;
        let done = success || episode.steps >= max_steps;
        Ok(Step { observation: self.observe()?, reward, success, done })
    }

    /// The observation of the current state (renders the configured cameras).
    pub fn observe(&mut self) -> Result<Observation, SimError> {
        let (w, h) = (self.config.image_width, self.config.image_height);
        let mut images = BTreeMap::new();
        for cam in self.config.cameras.clone() {
            images.insert(cam, self.render(cam, w, h)?);
        }
        let episode = self.episode.as_ref().ok_or(SimError::NotReset)?;
        let scene = self.scene.as_ref().ok_or(SimError::NotReset)?;
        Ok(Observation {
            state: read_state(scene),
            environment_state: read_environment_state(scene),
            images,
            step_index: episode.steps,
            time_s: scene.data.ffi().time,
        })
    }

    /// Renders `camera` at `width`×`height` in the current state.
    pub fn render(&mut self, camera: Camera, width: u32, height: u32) -> Result<Image, SimError> {
        check_image_size(width, height)?;
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        let idx = match self.renderers.iter().position(|(size, _)| *size == (width, height)) {
            Some(i) => i,
            None => {
                let r = MjRenderer::builder()
                    .width(width)
                    .height(height)
                    .rgb(true)
                    .depth(false)
                    .build(scene.data.model())
                    .map_err(|e| SimError::Render(e.to_string()))?;
                self.renderers.push(((width, height), r));
                self.renderers.len() - 1
            }
        };
        let renderer = &mut self.renderers[idx].1;
        renderer.set_camera(MjvCamera::new_fixed(scene.camera_ids[&camera]));
        renderer.sync_data(&mut scene.data).map_err(|e| SimError::Render(e.to_string()))?;
        renderer.render().map_err(|e| SimError::Render(e.to_string()))?;
        let rgb = renderer.rgb_flat().ok_or_else(|| SimError::Render("no RGB buffer".into()))?.to_vec();
        Ok(Image { width, height, rgb })
    }

    /// Simulated time since reset, seconds.
    pub fn time_s(&self) -> f64 {
        self.scene.as_ref().map_or(0.0, |s| s.data.ffi().time)
    }

    /// The layout of the current episode.
    pub fn layout(&self) -> Option<&Layout> {
        self.episode.as_ref().map(|e| &e.layout)
    }

    /// Whether the needle has been threaded in this episode (stage 4 is latched).
    pub fn threaded(&self) -> bool {
        self.episode.as_ref().is_some_and(|e| e.threaded)
    }

    /// The reward stage of the current state, after recomputing contacts.
    pub fn reward_now(&mut self) -> Result<u8, SimError> {
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        scene.data.forward();
        let threaded_now = needle_in_slot(scene);
        let episode = self.episode.as_mut().ok_or(SimError::NotReset)?;
        episode.threaded |= threaded_now;
        Ok(thread_needle::reward_stage(&needle_contacts(scene), episode.threaded))
    }

    // --- Direct access to the scene state: for tests, inverse kinematics and teleoperation. ---

    /// Sets the joint positions of an arm (and zeroes its velocities); grippers keep theirs.
    pub fn set_arm_joints(&mut self, arm: Arm, joints: &[f64]) -> Result<(), SimError> {
        let n = arm.joint_names().len();
        if joints.len() != n {
            return Err(SimError::InvalidConfig(format!(
                "the {} arm has {n} joints, got {}",
                arm.prefix(),
                joints.len()
            )));
        }
        let scene = self.scene_mut()?;
        for (i, q) in joints.iter().enumerate() {
            let adr = scene.actuated_qpos[arm.action_offset() + i];
            scene.data.qpos_mut()[adr] = *q;
        }
        scene.data.qvel_mut().fill(0.0);
        scene.data.forward();
        Ok(())
    }

    /// Sets a gripper's opening (0 = closed, 1 = open) in the state, both fingers.
    pub fn set_gripper_opening(&mut self, arm: Arm, opening: f64) -> Result<(), SimError> {
        let index = arm
            .gripper_index()
            .ok_or_else(|| SimError::InvalidConfig("the camera arm has no gripper".into()))?;
        let scene = self.scene_mut()?;
        let finger = robot::gripper_to_finger_m(opening);
        let adr = scene.actuated_qpos[index];
        let second = scene.second_finger_qpos[if arm == Arm::Left { 0 } else { 1 }];
        scene.data.qpos_mut()[adr] = finger;
        scene.data.qpos_mut()[second] = finger;
        scene.data.forward();
        Ok(())
    }

    /// Places a free object (`needle`, `block`, `distractor/...`) at a world pose, at rest.
    pub fn set_object_pose(&mut self, name: &str, pos: Vec3, quat: Quat) -> Result<(), SimError> {
        let scene = self.scene_mut()?;
        set_free_pose(scene, name, pos, quat)?;
        scene.data.forward();
        Ok(())
    }

    /// Holds `action` as the joint target and simulates `ticks` control ticks (no
    /// interpolation, no step counting, no observation).
    pub fn hold(&mut self, action: &[f32], ticks: u32) -> Result<(), SimError> {
        let action = validate_action(action)?;
        let target = action_to_targets(&action);
        let episode = self.episode.as_mut().ok_or(SimError::NotReset)?;
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        scene.data.ctrl_mut().copy_from_slice(&target);
        for _ in 0..ticks * robot::physics_steps_per_tick() {
            scene.data.step();
        }
        scene.data.forward();
        episode.threaded |= needle_in_slot(scene);
        episode.target = target;
        Ok(())
    }

    /// An inverse-kinematics solver on a copy of the current scene's model.
    pub fn ik_solver(&self, config: crate::ik::IkConfig) -> Result<crate::ik::IkSolver, SimError> {
        crate::ik::IkSolver::new(self.scene.as_ref().ok_or(SimError::NotReset)?.data.model(), config)
    }

    /// World pose of a camera: position and row-major rotation (columns: image right, image
    /// up, backward), and its vertical field of view in degrees.
    pub fn camera_pose(&self, camera: Camera) -> Result<(Vec3, Mat3, f64), SimError> {
        let scene = self.scene.as_ref().ok_or(SimError::NotReset)?;
        let id = scene.camera_ids[&camera];
        Ok((scene.data.cam_xpos()[id], scene.data.cam_xmat()[id], scene.data.model().cam_fovy()[id]))
    }

    /// Where a world point appears in `camera`'s image of `width`×`height` pixels (x right,
    /// y down), or `None` behind the camera. See [`crate::camera::project_to_pixel`].
    pub fn project(
        &self,
        camera: Camera,
        point: Vec3,
        width: u32,
        height: u32,
    ) -> Result<Option<[f64; 2]>, SimError> {
        let (pos, mat, fovy) = self.camera_pose(camera)?;
        Ok(crate::camera::project_to_pixel(pos, &mat, fovy, (width, height), point))
    }

    /// MuJoCo's generalised positions (`qpos`), in the model's order.
    pub fn qpos(&self) -> Result<&[f64], SimError> {
        Ok(self.scene.as_ref().ok_or(SimError::NotReset)?.data.qpos())
    }

    /// World pose (position, rotation matrix) of a site, e.g. `right/tcp`.
    pub fn site_pose(&self, name: &str) -> Result<(Vec3, Mat3), SimError> {
        let scene = self.scene.as_ref().ok_or(SimError::NotReset)?;
        let id = id_of(scene.data.model(), MjtObjBase::mjOBJ_SITE, name)?;
        Ok((scene.data.site_xpos()[id], scene.data.site_xmat()[id]))
    }

    /// World pose (position, quaternion) of a body.
    pub fn body_pose(&self, name: &str) -> Result<(Vec3, Quat), SimError> {
        let scene = self.scene.as_ref().ok_or(SimError::NotReset)?;
        let id = id_of(scene.data.model(), MjtObjBase::mjOBJ_BODY, name)?;
        Ok((scene.data.xpos()[id], scene.data.xquat()[id]))
    }

    /// Contacts between pairs of free objects (and between objects and the robot) that
    /// penetrate deeper than `depth_m`, as (geom name, geom name, penetration in metres).
    pub fn penetrations(&self, depth_m: f64) -> Result<Vec<(String, String, f64)>, SimError> {
        let scene = self.scene.as_ref().ok_or(SimError::NotReset)?;
        let model = scene.data.model();
        let name = |g: i32| model.id_to_name(MjtObjBase::mjOBJ_GEOM, g as usize).unwrap_or("?").to_string();
        Ok(scene
            .data
            .contact()
            .iter()
            .filter(|c| {
                c.dist < -depth_m
                    && c.geom[0] as usize != scene.ids.table_geom
                    && c.geom[1] as usize != scene.ids.table_geom
            })
            .map(|c| (name(c.geom[0]), name(c.geom[1]), -c.dist))
            .collect())
    }
}

fn validate_action(action: &[f32]) -> Result<[f32; ACTION_DIM], SimError> {
    let action: [f32; ACTION_DIM] =
        action.try_into().map_err(|_| SimError::ActionLength { expected: ACTION_DIM, got: action.len() })?;
    if let Some((index, value)) = action.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(SimError::NonFiniteAction { index, actuator: ACTUATOR_NAMES[index], value: *value });
    }
    Ok(action)
}

/// Action (grippers normalised) to actuator targets (grippers in finger metres): the values
/// MuJoCo's `ctrl` receives.
pub fn action_to_targets(action: &[f32; ACTION_DIM]) -> [f64; ACTION_DIM] {
    let mut t = action.map(f64::from);
    for arm in [Arm::Left, Arm::Right] {
        let g = arm.gripper_index().unwrap_or_default();
        t[g] = robot::gripper_to_finger_m(t[g]);
    }
    t
}

fn set_robot_positions(scene: &mut Scene, target: &[f64; ACTION_DIM]) {
    let qpos = scene.data.qpos_mut();
    for (adr, q) in scene.actuated_qpos.iter().zip(target) {
        qpos[*adr] = *q;
    }
    qpos[scene.second_finger_qpos[0]] = target[6];
    qpos[scene.second_finger_qpos[1]] = target[13];
}

fn set_free_pose(scene: &mut Scene, name: &str, pos: Vec3, quat: Quat) -> Result<(), SimError> {
    let model = scene.data.model();
    let joint = id_of(model, MjtObjBase::mjOBJ_JOINT, name)?;
    let qadr = model.jnt_qposadr()[joint] as usize;
    let vadr = model.jnt_dofadr()[joint] as usize;
    scene.data.qpos_mut()[qadr..qadr + 3].copy_from_slice(&pos);
    scene.data.qpos_mut()[qadr + 3..qadr + 7].copy_from_slice(&quat);
    scene.data.qvel_mut()[vadr..vadr + 6].fill(0.0);
    Ok(())
}

fn apply_lights(scene: &mut Scene, layout: &Layout) -> Result<(), SimError> {
    let settings: Vec<(usize, [f64; 3], [f32; 3])> = if layout.lights.is_empty() {
        scene.default_lights.iter().enumerate().map(|(i, (d, c))| (i, *d, *c)).collect()
    } else {
        let model = scene.data.model();
        layout
            .lights
            .iter()
            .map(|l| Ok((id_of(model, MjtObjBase::mjOBJ_LIGHT, &l.name)?, l.dir, l.diffuse)))
            .collect::<Result<_, SimError>>()?
    };
    // SAFETY: only the direction and colour of existing lights change; no size, index or address
    // of the model is touched, so the data stays consistent with the model.
    let model = unsafe { scene.data.model_mut() };
    for (id, dir, diffuse) in settings {
        model.light_dir_mut()[id] = dir;
        model.light_diffuse_mut()[id] = diffuse;
    }
    let (ambient, diffuse) = match layout.headlight {
        Some(h) => ([h.ambient; 3], [h.diffuse; 3]),
        None => scene.default_headlight,
    };
    let headlight = &mut scene.data.model_vis_mut().headlight;
    headlight.ambient = ambient;
    headlight.diffuse = diffuse;
    Ok(())
}

fn read_state(scene: &Scene) -> [f32; ACTION_DIM] {
    let qpos = scene.data.qpos();
    let mut state = [0.0f32; ACTION_DIM];
    for (i, adr) in scene.actuated_qpos.iter().enumerate() {
        state[i] = qpos[*adr] as f32;
    }
    for arm in [Arm::Left, Arm::Right] {
        let g = arm.gripper_index().unwrap_or_default();
        // Clamped: contact can push a finger a hair past its range.
        state[g] = robot::finger_m_to_gripper(qpos[scene.actuated_qpos[g]]).clamp(0.0, 1.0) as f32;
    }
    state
}

fn read_environment_state(scene: &Scene) -> [f32; ENV_STATE_DIM] {
    let mut s = [0.0f32; ENV_STATE_DIM];
    for (k, body) in [scene.ids.needle_body, scene.ids.block_body].into_iter().enumerate() {
        let pos = scene.data.xpos()[body];
        let quat = scene.data.xquat()[body];
        for (i, v) in pos.iter().chain(quat.iter()).enumerate() {
            s[7 * k + i] = *v as f32;
        }
    }
    s
}

fn needle_in_slot(scene: &Scene) -> bool {
    let (n, b) = (scene.ids.needle_body, scene.ids.block_body);
    let xpos = scene.data.xpos();
    let xmat = scene.data.xmat();
    thread_needle::needle_in_slot(xpos[n], &xmat[n], xpos[b], &xmat[b])
}

fn needle_contacts(scene: &Scene) -> NeedleContacts {
    let ids = &scene.ids;
    let geom_body = scene.data.model().geom_bodyid();
    let mut c = NeedleContacts::default();
    for contact in scene.data.contact() {
        let (g1, g2) = (contact.geom[0] as usize, contact.geom[1] as usize);
        let (b1, b2) = (geom_body[g1] as usize, geom_body[g2] as usize);
        let (other_geom, other_body) = if b1 == ids.needle_body {
            (g2, b2)
        } else if b2 == ids.needle_body {
            (g1, b1)
        } else {
            continue;
        };
        if other_geom == ids.table_geom {
            c.table = true;
        } else if other_body == ids.block_body {
            c.block = true;
        }
        for (gripper, any, fingers) in [
            (&ids.right_gripper, &mut c.right_any, &mut c.right_fingers),
            (&ids.left_gripper, &mut c.left_any, &mut c.left_fingers),
        ] {
            if let Some(k) = gripper.iter().position(|b| *b == other_body) {
                *any = true;
                if k > 0 {
                    fingers[k - 1] = true;
                }
            }
        }
    }
    c
}
