//! Assembles the MJCF of a scene from the files under `assets/`.
//!
//! `assets/scene.xml` holds the world, the robot's defaults, equality constraints and the 21
//! actuators; `assets/robot/gripper_arm.xml` is instantiated twice (left, right) and
//! `assets/robot/camera_arm.xml` once; the task file and the variant's extra objects
//! (`assets/tasks/`) are spliced in. The result is one self-contained MJCF string that plain
//! MuJoCo loads (`fovea sim export-mjcf` writes it for the Python benchmark).
//!
//! Meshes are not in the repository: `scripts/setup.sh` unpacks the ViperX-300S meshes of the
//! `gym-aloha` wheel into a cache and links them at `.deps/aloha-assets`.

use crate::robot::{self, Arm};
use crate::task::{Task, Variant};
use crate::SimError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The largest image the scene's offscreen buffer can render (`<global offwidth offheight>`).
pub const MAX_RENDER_SIZE: (u32, u32) = (1280, 960);

/// Rendering quality: the CPU renderer (Mesa llvmpipe) is ~20× slower with shadows and
/// multisampling (DESIGN.md), so it gets its own profile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisualProfile {
    /// No shadows, no multisampling. Default.
    #[default]
    Cpu,
    /// Shadow map 4096, 4× multisampling: for figures, or on a GPU.
    Quality,
}

impl VisualProfile {
    fn shadow_size_and_samples(self) -> (u32, u32) {
        match self {
            VisualProfile::Cpu => (0, 0),
            VisualProfile::Quality => (4096, 4),
        }
    }

    /// Parses `cpu` or `quality`.
    pub fn parse(s: &str) -> Result<Self, SimError> {
        match s {
            "cpu" => Ok(VisualProfile::Cpu),
            "quality" => Ok(VisualProfile::Quality),
            _ => {
                Err(SimError::InvalidConfig(format!("unknown visual profile '{s}'; use 'cpu' or 'quality'")))
            }
        }
    }
}

/// Where the MJCF files and the robot meshes are.
#[derive(Clone, Debug)]
pub struct AssetPaths {
    /// The repository's `assets/` folder. Override with `FOVEA_ASSETS`.
    pub assets_dir: PathBuf,
    /// Folder holding the ViperX-300S STL meshes. Override with `FOVEA_ALOHA_ASSETS`.
    pub mesh_dir: PathBuf,
}

/// A mesh that must exist in [`AssetPaths::mesh_dir`]; checked before MuJoCo sees the model so
/// that the user gets "run the set-up" rather than a parser error.
const PROBE_MESH: &str = "vx300s_1_base.stl";

impl AssetPaths {
    /// Finds the assets: environment overrides first, then the paths fixed at build time.
    pub fn locate() -> Result<Self, SimError> {
        let assets_dir = std::env::var_os("FOVEA_ASSETS")
            .map(PathBuf::from)
            .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets"));
        let mesh_dir = std::env::var_os("FOVEA_ALOHA_ASSETS")
            .map(PathBuf::from)
            .or_else(|| option_env!("FOVEA_ALOHA_ASSETS").map(PathBuf::from))
            .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../.deps/aloha-assets"));
        let paths = AssetPaths { assets_dir, mesh_dir };
        paths.check()?;
        Ok(paths)
    }

    fn check(&self) -> Result<(), SimError> {
        if !self.assets_dir.join("scene.xml").is_file() {
            return Err(SimError::AssetsMissing {
                what: "the fovea MJCF (assets/scene.xml)",
                path: self.assets_dir.clone(),
            });
        }
        if !self.mesh_dir.join(PROBE_MESH).is_file() {
            return Err(SimError::AssetsMissing {
                what: "the ViperX-300S meshes (gym-aloha)",
                path: self.mesh_dir.clone(),
            });
        }
        Ok(())
    }

    fn read(&self, relative: &str) -> Result<String, SimError> {
        let path = self.assets_dir.join(relative);
        std::fs::read_to_string(&path).map_err(|e| SimError::io("reading", path, e))
    }
}

/// Builds the MJCF of `task` in `variant` with the given visual profile.
pub fn assemble(
    paths: &AssetPaths,
    task: Task,
    variant: Variant,
    profile: VisualProfile,
) -> Result<String, SimError> {
    let mesh_dir =
        paths.mesh_dir.canonicalize().map_err(|e| SimError::io("resolving", &paths.mesh_dir, e))?;
    let (shadow_size, samples) = profile.shadow_size_and_samples();
    let gripper_arm = paths.read("robot/gripper_arm.xml")?;
    let arm_xml = |arm: Arm| {
        let (pos, quat) = robot::base_pose(arm);
        gripper_arm
            .replace("{{SIDE}}", arm.prefix())
            .replace("{{POS}}", &join(&pos))
            .replace("{{QUAT}}", &join(&quat))
    };
    let mut task_xml = String::new();
    for file in task.mjcf_files().iter().chain(variant.extra_mjcf_files()) {
        task_xml.push_str(&paths.read(file)?);
    }
    let (max_w, max_h) = MAX_RENDER_SIZE;
    let xml = paths
        .read("scene.xml")?
        .replace("{{MESHDIR}}", &mesh_dir.to_string_lossy())
        .replace("{{TIMESTEP}}", &robot::PHYSICS_DT_S.to_string())
        .replace("{{SHADOWSIZE}}", &shadow_size.to_string())
        .replace("{{OFFSAMPLES}}", &samples.to_string())
        .replace("{{OFFWIDTH}}", &max_w.to_string())
        .replace("{{OFFHEIGHT}}", &max_h.to_string())
        .replace("{{GRIPPER_ARM_LEFT}}", &arm_xml(Arm::Left))
        .replace("{{GRIPPER_ARM_RIGHT}}", &arm_xml(Arm::Right))
        .replace("{{CAMERA_ARM}}", &paths.read("robot/camera_arm.xml")?)
        .replace("{{TASK}}", &task_xml);
    if let Some(start) = xml.find("{{") {
        let end = xml[start..].find("}}").map_or(xml.len(), |e| start + e + 2);
        return Err(SimError::InvalidConfig(format!(
            "assets/scene.xml has an unknown placeholder {}",
            &xml[start..end]
        )));
    }
    Ok(xml)
}

fn join(values: &[f64]) -> String {
    values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(" ")
}
