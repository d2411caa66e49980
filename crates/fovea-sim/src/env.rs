//! The environment: reset to a seeded layout, step with 21-D joint targets, observe state,
//! environment state and camera images.
//!
//! Timing (docs/av-aloha.md §7): one physics step is [`robot::PHYSICS_DT_S`]; a control tick is
//! [`robot::CONTROL_DT_S`] (20 physics steps, 25 Hz). At [`ControlRate::Policy`] one env step is
//! 3 ticks (8.333 Hz) and the joint target moves linearly from the previous target to the new
//! one over those ticks; at [`ControlRate::Recording`] one env step is one tick (25 Hz). The
//! reward (and the threading latch) is evaluated once per env step, after its last tick, as in
//! the original.

use crate::camera::Camera;
use crate::geometry::{Mat3, Quat, Vec3};
use crate::image::Image;
use crate::mjcf::{self, AssetPaths, SceneConfig, VisualProfile, MAX_RENDER_SIZE};
use crate::robot::{self, Arm, ACTION_DIM, ACTUATOR_NAMES};
use crate::task::{Contacts, Layout, LightSetting, SceneView, Task, TaskVariant, LIGHT_NAME};
use crate::SimError;
use mujoco_rs::prelude::*;
use mujoco_rs::renderer::MjRenderer;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Mutex;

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
    /// Switches for deviations from the original scene. Default: none (the original's values).
    pub scene: SceneConfig,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            task: Task::THREAD_NEEDLE,
            cameras: vec![Camera::ZedLeft],
            image_width: 320,
            image_height: 240,
            rate: ControlRate::Policy,
            max_steps: None,
            visual: VisualProfile::Cpu,
            scene: SceneConfig::default(),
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
    /// Joint positions in the action layout; grippers normalised (0 closed, 1 open, not
    /// clipped: a squeezing gripper reads a little below 0).
    pub state: [f32; ACTION_DIM],
    /// The free-joint qpos (position, quaternion w-x-y-z, world) of each of the task's state
    /// bodies in turn ([`Task::env_state_names`]): the needle's, then the wall's, for
    /// thread-needle.
    pub environment_state: Vec<f32>,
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
    /// Reward stage 0..=5 after the step (docs/av-aloha.md §5.2).
    pub reward: u8,
    /// The reward is the task's maximum.
    pub success: bool,
    /// The episode is over: success, the step budget spent, or a physics reset.
    pub done: bool,
    /// MuJoCo found the state diverging during this step (a NaN or huge position, velocity
    /// or acceleration: its BADQPOS/BADQVEL/BADQACC warnings) and reset the simulation, as
    /// it does in the original too. The original carries on from the reset state; fovea ends
    /// the episode here, failed, and says so (docs/sim.md).
    pub physics_reset: bool,
}

/// MuJoCo's count of diverging-state warnings in `data` (its reset clears and restarts it).
fn divergence_warnings(data: &MjData<Box<MjModel>>) -> i64 {
    let w = &data.ffi().warning;
    [MjtWarning::mjWARN_BADQPOS, MjtWarning::mjWARN_BADQVEL, MjtWarning::mjWARN_BADQACC]
        .iter()
        .map(|&k| w[k as usize].number as i64)
        .sum()
}

/// The physics of one env step: the joint targets ramped from the episode's last ones to
/// `new_target` over `ticks` control ticks of [`robot::physics_steps_per_tick`] physics steps,
/// then one forward pass, so that the reward, the state and the images all describe the state
/// after the last physics step. Touches only `scene` and `episode` (both `Send`: no OpenGL),
/// so [`Env::step_many`] runs it on worker threads. Returns the clock and the divergence
/// warnings before it (how a reset by MuJoCo shows).
fn advance_physics(
    scene: &mut Scene,
    episode: &mut Episode,
    new_target: [f64; ACTION_DIM],
    ticks: u32,
) -> (f64, i64) {
    let before = (scene.data.ffi().time, divergence_warnings(&scene.data));
    for tick in 1..=ticks {
        let alpha = tick as f64 / ticks as f64;
        for (c, (from, to)) in scene.data.ctrl_mut().iter_mut().zip(episode.target.iter().zip(&new_target)) {
            *c = from + (to - from) * alpha;
        }
        for _ in 0..robot::physics_steps_per_tick() {
            scene.data.step();
        }
    }
    scene.data.forward();
    episode.target = new_target;
    before
}

/// One environment's share of [`Env::step_many`].
struct PhysicsJob<'a> {
    scene: &'a mut Scene,
    episode: &'a mut Episode,
    target: [f64; ACTION_DIM],
    ticks: u32,
    before: (f64, i64),
}

impl PhysicsJob<'_> {
    fn run(&mut self) {
        self.before = advance_physics(self.scene, self.episode, self.target, self.ticks);
    }
}

/// MuJoCo ids the task needs, resolved once per compiled scene.
struct TaskIds {
    /// qpos addresses of the state bodies' free joints (the environment state).
    state_qpos: Vec<usize>,
    /// The task's geom groups of every geom (a bit mask each), by geom id.
    groups: Vec<u64>,
    /// The task's sensor pairs, as geom ids.
    sensor_pairs: Vec<(usize, usize)>,
    table_geom: usize,
    /// The optional objects (distractors, adverse): name, geom ids, free-joint dof address.
    optional: Vec<OptionalObject>,
    light: usize,
}

struct OptionalObject {
    name: &'static str,
    geoms: Vec<usize>,
    dof: usize,
}

/// Free-joint damping of a parked object (docs/av-aloha.md §6.1): it does not move.
const PARKED_DAMPING: f64 = 1e8;
/// Where parked objects wait: under the table.
const PARKED_POS: Vec3 = [0.0, 0.0, -1.0];

/// A compiled scene and its simulation state.
struct Scene {
    data: MjData<Box<MjModel>>,
    ids: TaskIds,
    /// qpos address of the joint each actuator drives, of each gripper arm's follower finger,
    /// and of the finger each gripper reports (left arm: its actuated finger; right arm: its
    /// follower, as the original reads them).
    actuated_qpos: [usize; ACTION_DIM],
    follower_finger_qpos: [usize; 2],
    reported_finger_qpos: [usize; 2],
    camera_ids: BTreeMap<Camera, usize>,
}

struct Episode {
    layout: Layout,
    /// The task's latched reward conditions (see [`crate::task::TaskDef::reward`]).
    latches: u64,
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

/// How many compiled scenes [`compiled_model`] keeps (one per task and profile in use).
const COMPILED_MODELS_KEPT: usize = 8;

/// The compiled model of `xml`. Compiling the assembled scene (meshes, convex hulls) takes
/// ≈ 0.2 s; every further environment of the process with the same MJCF gets a copy of the
/// first compilation (`mj_copyModel`: equal bit for bit, its own memory, so the per-episode
/// changes of light and optional objects stay in one environment).
fn compiled_model(xml: &str) -> Result<MjModel, String> {
    static COMPILED: Mutex<Vec<(String, MjModel)>> = Mutex::new(Vec::new());
    let cached = |xml: &str| {
        let kept = COMPILED.lock().unwrap_or_else(|e| e.into_inner());
        kept.iter().find(|(x, _)| x == xml).map(|(_, m)| m.clone())
    };
    if let Some(model) = cached(xml) {
        return Ok(model);
    }
    // Compiled outside the lock: two threads may both compile a new scene once.
    let model = MjModel::from_xml_string(xml).map_err(|e| e.to_string())?;
    let mut kept = COMPILED.lock().unwrap_or_else(|e| e.into_inner());
    if !kept.iter().any(|(x, _)| x == xml) {
        if kept.len() == COMPILED_MODELS_KEPT {
            kept.remove(0);
        }
        kept.push((xml.to_string(), model.clone()));
    }
    Ok(model)
}

fn id_of(model: &MjModel, kind: MjtObjBase, name: &str) -> Result<usize, SimError> {
    model.name_to_id(kind, name).ok_or_else(|| SimError::ModelLoad {
        scene: "assembled".into(),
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

    /// The MJCF of the task, as MuJoCo will load it (every variant shares it).
    pub fn mjcf(&self) -> Result<String, SimError> {
        mjcf::assemble(&self.paths, self.config.task, &self.config.scene, self.config.visual)
    }

    fn load_scene(&mut self) -> Result<(), SimError> {
        if self.scene.is_some() {
            return Ok(());
        }
        let xml = self.mjcf()?;
        let model = compiled_model(&xml)
            .map_err(|message| SimError::ModelLoad { scene: self.config.task.name().into(), message })?;
        let geom = |n: &str| id_of(&model, MjtObjBase::mjOBJ_GEOM, n);
        let qpos_of = |joint: &str| -> Result<usize, SimError> {
            let j = id_of(&model, MjtObjBase::mjOBJ_JOINT, joint)?;
            Ok(model.jnt_qposadr()[j] as usize)
        };
        let task = self.config.task.def();
        let groups = (0..model.ffi().ngeom as usize)
            .map(|g| task.geom_groups(model.id_to_name(MjtObjBase::mjOBJ_GEOM, g).unwrap_or("")))
            .collect();
        let descriptor = task.descriptor();
        let sensor_pairs = descriptor
            .sensor_pairs
            .iter()
            .map(|(a, b)| Ok((geom(a)?, geom(b)?)))
            .collect::<Result<_, SimError>>()?;
        let state_qpos = descriptor
            .state_bodies
            .iter()
            .map(|b| qpos_of(&format!("{b}_joint")))
            .collect::<Result<_, SimError>>()?;
        let mut optional = Vec::new();
        for name in descriptor.optional_bodies {
            let body = id_of(&model, MjtObjBase::mjOBJ_BODY, name)?;
            let joint = id_of(&model, MjtObjBase::mjOBJ_JOINT, &format!("{name}_joint"))?;
            let geoms = (0..model.ffi().ngeom as usize)
                .filter(|g| model.geom_bodyid()[*g] as usize == body)
                .collect();
            optional.push(OptionalObject { name, geoms, dof: model.jnt_dofadr()[joint] as usize });
        }
        let ids = TaskIds {
            state_qpos,
            groups,
            sensor_pairs,
            table_geom: geom("table")?,
            optional,
            light: id_of(&model, MjtObjBase::mjOBJ_LIGHT, LIGHT_NAME)?,
        };
        let mut actuated_qpos = [0usize; ACTION_DIM];
        for (i, slot) in actuated_qpos.iter_mut().enumerate() {
            *slot = qpos_of(&robot::actuated_joint_name(i))?;
        }
        let finger = |f: fn(Arm) -> Option<&'static str>| -> Result<[usize; 2], SimError> {
            Ok([qpos_of(f(Arm::Left).unwrap_or_default())?, qpos_of(f(Arm::Right).unwrap_or_default())?])
        };
        let follower_finger_qpos = finger(robot::follower_finger_joint)?;
        let reported_finger_qpos = finger(robot::reported_finger_joint)?;
        // The actuators must be in the SPEC order, which the rest of fovea relies on.
        for (i, name) in ACTUATOR_NAMES.iter().enumerate() {
            if model.name_to_id(MjtObjBase::mjOBJ_ACTUATOR, name) != Some(i) {
                return Err(SimError::ModelLoad {
                    scene: self.config.task.name().into(),
                    message: format!("actuator {i} is not '{name}' (assets/scene.xml out of order)"),
                });
            }
        }
        let mut camera_ids = BTreeMap::new();
        for cam in Camera::ALL {
            camera_ids.insert(cam, id_of(&model, MjtObjBase::mjOBJ_CAMERA, cam.name())?);
        }
        let data = MjData::new(Box::new(model));
        self.scene =
            Some(Scene { data, ids, actuated_qpos, follower_finger_qpos, reported_finger_qpos, camera_ids });
        Ok(())
    }

    fn scene_mut(&mut self) -> Result<&mut Scene, SimError> {
        self.scene.as_mut().ok_or(SimError::NotReset)
    }

    /// Starts an episode: the layout of `(task, variant, seed)`, the robot in its start pose.
    /// Deterministic: equal arguments give equal observations, images included.
    ///
    /// Order as the original's: physics reset, light, robot pose and targets, then the task
    /// parks every optional object (no collisions, damped still) and places the objects in play.
    pub fn reset(&mut self, seed: u64, variant: TaskVariant) -> Result<Observation, SimError> {
        self.load_scene()?;
        let task = self.config.task;
        if !task.has_variant(variant) {
            return Err(SimError::VariantNotInTask {
                task: task.name(),
                variant: variant.name(),
                known: task.variants().iter().map(|v| v.name()).collect::<Vec<_>>().join(", "),
            });
        }
        let layout = Layout::sample(task, variant, seed);
        let scene = self.scene_mut()?;
        scene.data.reset();
        apply_light(scene, &layout.light);
        let start = robot::start_action();
        let target = action_to_targets(&start);
        set_robot_positions(scene, &target);
        scene.data.ctrl_mut().copy_from_slice(&target);
        for k in 0..scene.ids.optional.len() {
            let name = scene.ids.optional[k].name;
            set_optional_enabled(scene, k, false);
            set_free_pose(scene, name, PARKED_POS, [1.0, 0.0, 0.0, 0.0])?;
        }
        for object in &layout.objects {
            if let Some(k) = scene.ids.optional.iter().position(|o| o.name == object.name) {
                set_optional_enabled(scene, k, true);
            }
            set_free_pose(scene, &object.name, object.pos, object.quat)?;
        }
        scene.data.forward();
        self.episode = Some(Episode { layout, latches: 0, steps: 0, target });
        self.observe()
    }

    /// Advances one env step towards the joint targets `action` (joint angles in radians,
    /// grippers 0..=1). Joint targets beyond a joint's range are clipped to its actuator's
    /// control range and gripper values to 0..=1, as the original does; NaN or infinity is an
    /// error.
    pub fn step(&mut self, action: &[f32]) -> Result<Step, SimError> {
        let action = validate_action(action)?;
        let ticks = self.config.rate.ticks_per_step();
        let episode = self.episode.as_mut().ok_or(SimError::NotReset)?;
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        let before = advance_physics(scene, episode, action_to_targets(&action), ticks);
        self.finish_step(before)
    }

    /// [`Env::step`] of several environments, `actions[k]` for `envs[k]`: the physics of each
    /// (the ramped ticks, most of an env step's time at the policy rate) on up to `threads`
    /// threads at once, then each one's reward and images in turn on this thread (the
    /// renderers' OpenGL contexts belong to it). Each environment has its own MuJoCo data, so
    /// the steps are those of stepping the environments one by one, bit for bit, whatever
    /// `threads` is (test `stepping_many_at_once_equals_stepping_one_by_one`).
    pub fn step_many(
        envs: &mut [&mut Env],
        actions: &[&[f32]],
        threads: usize,
    ) -> Result<Vec<Step>, SimError> {
        assert_eq!(envs.len(), actions.len(), "one action per environment");
        let mut jobs = Vec::with_capacity(envs.len());
        for (env, action) in envs.iter_mut().zip(actions) {
            let target = action_to_targets(&validate_action(action)?);
            let ticks = env.config.rate.ticks_per_step();
            let Env { scene, episode, .. } = &mut **env;
            let scene = scene.as_mut().ok_or(SimError::NotReset)?;
            let episode = episode.as_mut().ok_or(SimError::NotReset)?;
            jobs.push(PhysicsJob { scene, episode, target, ticks, before: (0.0, 0) });
        }
        let per_thread = jobs.len().div_ceil(threads.clamp(1, jobs.len().max(1)));
        if per_thread >= jobs.len() {
            jobs.iter_mut().for_each(PhysicsJob::run);
        } else {
            std::thread::scope(|s| {
                let mut chunks = jobs.chunks_mut(per_thread);
                let mine = chunks.next();
                for chunk in chunks {
                    s.spawn(move || chunk.iter_mut().for_each(PhysicsJob::run));
                }
                mine.into_iter().flatten().for_each(PhysicsJob::run);
            });
        }
        let befores: Vec<(f64, i64)> = jobs.into_iter().map(|j| j.before).collect();
        envs.iter_mut().zip(befores).map(|(env, before)| env.finish_step(before)).collect()
    }

    /// The part of a step after its physics: the reward, the end conditions and the
    /// observation. `before`: the clock and the divergence warnings before the physics.
    fn finish_step(&mut self, (time_before, warnings_before): (f64, i64)) -> Result<Step, SimError> {
        let ticks = self.config.rate.ticks_per_step();
        let substeps = robot::physics_steps_per_tick();
        let max_steps = self.config.episode_steps();
        let episode = self.episode.as_mut().ok_or(SimError::NotReset)?;
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        episode.steps += 1;
        let reward = evaluate_reward(self.config.task, &episode.layout, scene, &mut episode.latches);
        let advanced_s = (ticks * substeps) as f64 * robot::PHYSICS_DT_S;
        // A reset shows as the clock going back (mj_resetData sets time 0) or as new warnings.
        let physics_reset = scene.data.ffi().time < time_before + 0.5 * advanced_s
            || divergence_warnings(&scene.data) > warnings_before;
        let success = reward == self.config.task.max_reward() && !physics_reset;
        let done = success || physics_reset || episode.steps >= max_steps;
        if physics_reset {
            tracing::warn!(
                "MuJoCo reset a diverging simulation at step {}: the episode ends, failed",
                episode.steps
            );
        }
        Ok(Step { observation: self.observe()?, reward, success, done, physics_reset })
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

    /// The task's latched reward conditions in this episode (bits the task defines; 0 until
    /// one is set — for thread-needle, bit 0 = threaded).
    pub fn latches(&self) -> u64 {
        self.episode.as_ref().map_or(0, |e| e.latches)
    }

    /// The reward of the current state, after recomputing contacts (updates the latch, as the
    /// original's reward does).
    pub fn reward_now(&mut self) -> Result<u8, SimError> {
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        let episode = self.episode.as_mut().ok_or(SimError::NotReset)?;
        scene.data.forward();
        Ok(evaluate_reward(self.config.task, &episode.layout, scene, &mut episode.latches))
    }

    // --- Direct access to the scene state: for tests, inverse kinematics and teleoperation. ---

    /// The joint state now (the action layout, grippers 0..1), without rendering.
    pub fn joint_state(&self) -> Result<[f32; ACTION_DIM], SimError> {
        Ok(read_state(self.scene.as_ref().ok_or(SimError::NotReset)?))
    }

    /// The task's environment state now (its state bodies' free-joint poses), without rendering.
    pub fn environment_state(&self) -> Result<Vec<f32>, SimError> {
        Ok(read_environment_state(self.scene.as_ref().ok_or(SimError::NotReset)?))
    }

    /// Puts the scene into a reported state — `joints` in the action layout (grippers 0..1)
    /// and the task's `environment_state` — at rest (velocities zeroed): how a client that
    /// mirrors a remote scene re-plans from where the robot really is.
    pub fn set_state(&mut self, joints: &[f32], environment_state: &[f32]) -> Result<(), SimError> {
        if joints.len() != ACTION_DIM {
            return Err(SimError::InvalidConfig(format!(
                "a joint state has {ACTION_DIM} values, got {}",
                joints.len()
            )));
        }
        let expected = self.scene.as_ref().ok_or(SimError::NotReset)?.ids.state_qpos.len() * 7;
        if environment_state.len() != expected {
            return Err(SimError::InvalidConfig(format!(
                "this task's environment state has {expected} values, got {}",
                environment_state.len()
            )));
        }
        for arm in [Arm::Left, Arm::Right, Arm::Camera] {
            let o = arm.action_offset();
            let n = arm.joint_names().len();
            let q: Vec<f64> = joints[o..o + n].iter().map(|v| *v as f64).collect();
            self.set_arm_joints(arm, &q)?;
            if let Some(g) = arm.gripper_index() {
                self.set_gripper_opening(arm, joints[g] as f64)?;
            }
        }
        let target = action_to_targets(&validate_action(joints)?);
        let scene = self.scene.as_mut().ok_or(SimError::NotReset)?;
        for (k, adr) in scene.ids.state_qpos.clone().into_iter().enumerate() {
            for (j, v) in environment_state[7 * k..7 * k + 7].iter().enumerate() {
                scene.data.qpos_mut()[adr + j] = *v as f64;
            }
        }
        scene.data.qvel_mut().fill(0.0);
        // The next step ramps from the mirrored joints, not from this scene's old target.
        scene.data.ctrl_mut().copy_from_slice(&target);
        scene.data.forward();
        if let Some(episode) = self.episode.as_mut() {
            episode.target = target;
        }
        Ok(())
    }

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
        let second = scene.follower_finger_qpos[if arm == Arm::Left { 0 } else { 1 }];
        scene.data.qpos_mut()[adr] = finger;
        scene.data.qpos_mut()[second] = finger;
        scene.data.forward();
        Ok(())
    }

    /// Places a free object (`needle`, `wall`, `distractor1`, ...) at a world pose (its body
    /// origin), at rest.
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
        evaluate_reward(self.config.task, &episode.layout, scene, &mut episode.latches);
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

    /// World pose (position, rotation matrix) of a site, e.g. `right_gripper`.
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
        // Unnamed geoms (most robot links) are shown as "<body>#<geom id>".
        let name = |g: i32| match model.id_to_name(MjtObjBase::mjOBJ_GEOM, g as usize) {
            Some(n) if !n.is_empty() => n.to_string(),
            _ => {
                let body = model.geom_bodyid()[g as usize] as usize;
                format!("{}#{g}", model.id_to_name(MjtObjBase::mjOBJ_BODY, body).unwrap_or("?"))
            }
        };
        let on_table = |g: i32| g as usize == scene.ids.table_geom;
        Ok(scene
            .data
            .contact()
            .iter()
            .filter(|c| c.dist < -depth_m && !on_table(c.geom[0]) && !on_table(c.geom[1]))
            .map(|c| (name(c.geom[0]), name(c.geom[1]), -c.dist))
            .collect())
    }
}

impl SceneView for Env {
    fn body_pose(&self, name: &str) -> Result<(Vec3, Quat), SimError> {
        Env::body_pose(self, name)
    }
    fn site_pose(&self, name: &str) -> Result<(Vec3, Mat3), SimError> {
        Env::site_pose(self, name)
    }
    fn layout(&self) -> Option<&Layout> {
        Env::layout(self)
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
    qpos[scene.follower_finger_qpos[0]] = target[6];
    qpos[scene.follower_finger_qpos[1]] = target[13];
}

/// Switches an optional object's collisions and lets it move (enabled) or parks it: no
/// collisions and a free joint damped still (docs/av-aloha.md §6.1).
fn set_optional_enabled(scene: &mut Scene, index: usize, enabled: bool) {
    let (contact, damping) = if enabled { (1, 0.0) } else { (0, PARKED_DAMPING) };
    let object = &scene.ids.optional[index];
    // SAFETY: only contact flags and damping of existing geoms and dofs change; no size, index
    // or address of the model is touched, so the data stays consistent with the model.
    let model = unsafe { scene.data.model_mut() };
    for g in &object.geoms {
        model.geom_contype_mut()[*g] = contact;
        model.geom_conaffinity_mut()[*g] = contact;
    }
    model.dof_damping_mut()[object.dof..object.dof + 6].fill(damping);
}

fn set_free_pose(scene: &mut Scene, name: &str, pos: Vec3, quat: Quat) -> Result<(), SimError> {
    let model = scene.data.model();
    let joint = id_of(model, MjtObjBase::mjOBJ_JOINT, &format!("{name}_joint"))?;
    let qadr = model.jnt_qposadr()[joint] as usize;
    let vadr = model.jnt_dofadr()[joint] as usize;
    scene.data.qpos_mut()[qadr..qadr + 3].copy_from_slice(&pos);
    scene.data.qpos_mut()[qadr + 3..qadr + 7].copy_from_slice(&quat);
    scene.data.qvel_mut()[vadr..vadr + 6].fill(0.0);
    Ok(())
}

fn apply_light(scene: &mut Scene, light: &LightSetting) {
    let id = scene.ids.light;
    // SAFETY: as in `set_optional_enabled`: the light's own fields only.
    let model = unsafe { scene.data.model_mut() };
    model.light_type_mut()[id] =
        if light.directional { MjtLightType::mjLIGHT_DIRECTIONAL } else { MjtLightType::mjLIGHT_SPOT };
    model.light_pos_mut()[id] = light.pos;
    model.light_dir_mut()[id] = light.dir;
    model.light_ambient_mut()[id] = light.ambient;
    model.light_diffuse_mut()[id] = light.diffuse;
}

fn read_state(scene: &Scene) -> [f32; ACTION_DIM] {
    let qpos = scene.data.qpos();
    let mut state = [0.0f32; ACTION_DIM];
    for (i, adr) in scene.actuated_qpos.iter().enumerate() {
        state[i] = qpos[*adr] as f32;
    }
    for (k, arm) in [Arm::Left, Arm::Right].into_iter().enumerate() {
        let g = arm.gripper_index().unwrap_or_default();
        state[g] = robot::finger_m_to_gripper(qpos[scene.reported_finger_qpos[k]]) as f32;
    }
    state
}

fn read_environment_state(scene: &Scene) -> Vec<f32> {
    let qpos = scene.data.qpos();
    scene.ids.state_qpos.iter().flat_map(|adr| qpos[*adr..*adr + 7].iter().map(|v| *v as f32)).collect()
}

/// Whether two geoms overlap, by MuJoCo's own distance (the original's pin "contacts"). For
/// convex pairs `mj_geomDistance` reports overlap as 0, not as a negative depth (measured).
fn overlap(scene: &mut Scene, a: usize, b: usize) -> bool {
    scene.data.geom_distance(a, b, PIN_QUERY_DIST_M, None) <= 0.0
}

/// Distances beyond this are not resolved: only the sign matters.
const PIN_QUERY_DIST_M: f64 = 0.01;

/// The reward of the current state (positions and contacts computed); updates the latches.
fn evaluate_reward(task: Task, layout: &Layout, scene: &mut Scene, latches: &mut u64) -> u8 {
    let mut contacts = Contacts::default();
    let groups = &scene.ids.groups;
    for c in scene.data.contact() {
        // Only contacts the solver acts on: those the original's contact list holds.
        if c.exclude == 0 {
            contacts.add(groups[c.geom[0] as usize], groups[c.geom[1] as usize]);
        }
    }
    for k in 0..scene.ids.sensor_pairs.len() {
        let (a, b) = scene.ids.sensor_pairs[k];
        contacts.set_overlap(k, overlap(scene, a, b));
    }
    task.def().reward(layout, &contacts, latches)
}
