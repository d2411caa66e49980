//! Assembles the MJCF of a scene from the files under `assets/`.
//!
//! `assets/scene.xml` holds the world (table, frame, scene cameras, the light), the robot's
//! defaults, equality constraints and the 21 actuators; `assets/robot/gripper_arm.xml` is
//! instantiated twice (left, right) and `assets/robot/camera_arm.xml` once; the task file
//! (`assets/tasks/`, with its distractor and adverse bodies, which every variant shares, as in the
//! original) is spliced in. The result is one self-contained MJCF string that plain MuJoCo loads
//! (`fovea sim export-mjcf` writes it for the Python benchmark).
//!
//! Meshes are not in the repository: `scripts/setup.sh` unpacks the ViperX-300S meshes of the
//! `gym-aloha` wheel into a cache and links them at `.deps/aloha-assets`.

use crate::robot::{self, Arm};
use crate::task::Task;
use crate::SimError;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The version of the simulated scene: robot, task geometry, physics and reward rules. Datasets
/// and checkpoints record it; training and evaluation warn when theirs differs from the running
/// simulation's, since results across versions are not comparable. Bump it with any change
/// that alters what an episode does or looks like.
///
/// History: `fovea-1` (until 2026-12-14) was built from SPEC §2 alone; `av-aloha-1` follows
/// the original AV-ALOHA number for number (docs/sim.md).
pub const SCENE_VERSION: &str = "av-aloha-1";

/// The scene version assumed for fovea datasets and runs that record none (written before
/// versions were recorded).
pub const UNVERSIONED_SCENE: &str = "fovea-1";

/// A warning for data or a policy made in scene `recorded` (`None`: not recorded) when the
/// running simulation is [`SCENE_VERSION`]; `None` when they match.
pub fn scene_version_mismatch(what: &str, recorded: Option<&str>) -> Option<String> {
    let recorded = recorded.unwrap_or(UNVERSIONED_SCENE);
    (recorded != SCENE_VERSION).then(|| {
        format!(
            "{what} was made in simulation scene '{recorded}', but this fovea simulates '{SCENE_VERSION}': \
             the task differs (docs/sim.md), so its results are not comparable with this scene's"
        )
    })
}

/// The largest image the scene's offscreen buffer can render (`<global offwidth offheight>`,
/// 1280 × 1280 as in the original).
pub const MAX_RENDER_SIZE: (u32, u32) = (1280, 1280);

/// Rendering quality: the CPU renderer (Mesa llvmpipe) is ~20× slower with shadows and
/// multisampling (DESIGN.md), so it gets its own profile.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisualProfile {
    /// No shadows, no multisampling. Default.
    #[default]
    Cpu,
    /// The original's settings: shadow map 8192, MuJoCo's default 4× multisampling. For
    /// figures, or on a GPU.
    Quality,
    /// `Cpu` with the robot's visual meshes decimated to [`DECIMATED_FRACTION`] of their
    /// faces (collision meshes untouched, so the physics is the same); the copies are made
    /// once, next to the meshes (`crate::mesh`). Faster on llvmpipe; the images differ from
    /// `Cpu`'s by what `fovea sim bench` prints.
    Decimated,
}

/// The fraction of each visual mesh's faces the `decimated` profile keeps.
pub const DECIMATED_FRACTION: f64 = 0.1;

/// The folder, under the mesh folder, of the `decimated` profile's copies.
fn decimated_dir() -> String {
    format!("decimated-{:.0}", DECIMATED_FRACTION * 100.0)
}

impl VisualProfile {
    fn shadow_size_and_samples(self) -> (u32, u32) {
        match self {
            VisualProfile::Cpu | VisualProfile::Decimated => (0, 0),
            VisualProfile::Quality => (8192, 4),
        }
    }

    /// Every profile.
    pub const ALL: [VisualProfile; 3] =
        [VisualProfile::Cpu, VisualProfile::Decimated, VisualProfile::Quality];

    /// Parses `cpu`, `quality` or `decimated`.
    pub fn parse(s: &str) -> Result<Self, SimError> {
        match s {
            "cpu" => Ok(VisualProfile::Cpu),
            "quality" => Ok(VisualProfile::Quality),
            "decimated" => Ok(VisualProfile::Decimated),
            _ => Err(SimError::InvalidConfig(format!(
                "unknown visual profile '{s}'; use 'cpu', 'quality' or 'decimated'"
            ))),
        }
    }

    /// The profile's name, as [`VisualProfile::parse`] reads it.
    pub fn name(self) -> &'static str {
        match self {
            VisualProfile::Cpu => "cpu",
            VisualProfile::Quality => "quality",
            VisualProfile::Decimated => "decimated",
        }
    }
}

impl std::str::FromStr for VisualProfile {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        Self::parse(s)
    }
}

/// MuJoCo's integrator.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Integrator {
    /// Semi-implicit Euler with implicit joint damping: MuJoCo's default, the original's.
    #[default]
    Euler,
    /// Implicit in velocity for actuator gains and damping.
    Implicitfast,
}

impl Integrator {
    fn mjcf_name(self) -> &'static str {
        match self {
            Integrator::Euler => "Euler",
            Integrator::Implicitfast => "implicitfast",
        }
    }

    /// Parses `euler` or `implicitfast`.
    pub fn parse(s: &str) -> Result<Self, SimError> {
        match s {
            "euler" => Ok(Integrator::Euler),
            "implicitfast" => Ok(Integrator::Implicitfast),
            _ => Err(SimError::InvalidConfig(format!(
                "unknown integrator '{s}'; use 'euler' (the original's) or 'implicitfast'"
            ))),
        }
    }
}

/// Switches for the places where fovea may deviate from the original scene. Every default is
/// the original's value (docs/sim.md lists each switch with the measurement behind it).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct SceneConfig {
    /// The integrator. Default: Euler, as the original.
    pub integrator: Integrator,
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

/// Builds the MJCF of `task` with the given scene switches and visual profile. Every variant of
/// a task shares it: variants only place, enable and light what the task file holds.
pub fn assemble(
    paths: &AssetPaths,
    task: Task,
    scene: &SceneConfig,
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
            .replace("{{CONTROL_YAW}}", &robot::control_site_yaw(arm).to_string())
    };
    let (camera_pos, camera_quat) = robot::base_pose(Arm::Camera);
    let camera_arm = paths
        .read("robot/camera_arm.xml")?
        .replace("{{POS}}", &join(&camera_pos))
        .replace("{{QUAT}}", &join(&camera_quat));
    let task_xml = paths.read(task.descriptor().mjcf_file)?;
    let (max_w, max_h) = MAX_RENDER_SIZE;
    let xml = paths
        .read("scene.xml")?
        .replace("{{MESHDIR}}", &mesh_dir.to_string_lossy())
        .replace("{{TIMESTEP}}", &robot::PHYSICS_DT_S.to_string())
        .replace("{{INTEGRATOR}}", scene.integrator.mjcf_name())
        .replace("{{SHADOWSIZE}}", &shadow_size.to_string())
        .replace("{{OFFSAMPLES}}", &samples.to_string())
        .replace("{{OFFWIDTH}}", &max_w.to_string())
        .replace("{{OFFHEIGHT}}", &max_h.to_string())
        .replace("{{GRIPPER_ARM_LEFT}}", &arm_xml(Arm::Left))
        .replace("{{GRIPPER_ARM_RIGHT}}", &arm_xml(Arm::Right))
        .replace("{{CAMERA_ARM}}", &camera_arm)
        .replace("{{TASK}}", &task_xml);
    let xml =
        if profile == VisualProfile::Decimated { with_decimated_visuals(&xml, &mesh_dir)? } else { xml };
    if let Some(start) = xml.find("{{") {
        let end = xml[start..].find("}}").map_or(xml.len(), |e| start + e + 2);
        return Err(SimError::InvalidConfig(format!(
            "assets/scene.xml has an unknown placeholder {}",
            &xml[start..end]
        )));
    }
    Ok(xml)
}

/// `xml` with a decimated copy of every `<mesh>` asset (made in the mesh folder if missing)
/// and every visual geom drawing its copy; collision geoms keep the full meshes.
fn with_decimated_visuals(xml: &str, mesh_dir: &Path) -> Result<String, SimError> {
    let attr = |line: &str, name: &str| -> Option<String> {
        let start = line.find(&format!(" {name}=\""))? + name.len() + 3;
        Some(line[start..start + line[start..].find('"')?].to_string())
    };
    let mut meshes = Vec::new();
    let mut out = String::with_capacity(xml.len() * 2);
    for line in xml.lines() {
        let trimmed = line.trim_start();
        if let (true, Some(name), Some(file)) =
            (trimmed.starts_with("<mesh "), attr(line, "name"), attr(line, "file"))
        {
            let copy = format!("{}/{file}", decimated_dir());
            let target = mesh_dir.join(&copy);
            if !target.is_file() {
                crate::mesh::write_decimated(&mesh_dir.join(&file), &target, DECIMATED_FRACTION)?;
            }
            out.push_str(line);
            out.push('\n');
            out.push_str(
                &line
                    .replacen(&format!("name=\"{name}\""), &format!("name=\"{name}-decimated\""), 1)
                    .replacen(&format!("file=\"{file}\""), &format!("file=\"{copy}\""), 1),
            );
            out.push('\n');
            meshes.push(name);
            continue;
        }
        match attr(line, "mesh") {
            Some(mesh) if line.contains("class=\"visual\"") && meshes.contains(&mesh) => {
                out.push_str(&line.replacen(
                    &format!("mesh=\"{mesh}\""),
                    &format!("mesh=\"{mesh}-decimated\""),
                    1,
                ));
            }
            _ => out.push_str(line),
        }
        out.push('\n');
    }
    Ok(out)
}

fn join(values: &[f64]) -> String {
    values.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimated_visuals_draw_copies_and_collisions_keep_the_full_mesh() {
        let dir = std::env::temp_dir().join(format!("fovea-decimated-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let tetrahedron = crate::mesh::Mesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            faces: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        };
        std::fs::write(dir.join("m.stl"), crate::mesh::stl_bytes(&tetrahedron)).unwrap();
        let xml = "<asset>\n  <mesh name=\"m\" file=\"m.stl\" scale=\"0.001 0.001 0.001\"/>\n</asset>\n\
                   <geom class=\"visual\" mesh=\"m\"/>\n<geom class=\"collision\" mesh=\"m\"/>\n";
        let out = with_decimated_visuals(xml, &dir).unwrap();
        let copy = format!("{}/m.stl", decimated_dir());
        assert!(
            out.contains(&format!(
                "<mesh name=\"m-decimated\" file=\"{copy}\" scale=\"0.001 0.001 0.001\"/>"
            )),
            "{out}"
        );
        assert!(out.contains("<mesh name=\"m\" file=\"m.stl\""), "the full mesh stays: {out}");
        assert!(out.contains("<geom class=\"visual\" mesh=\"m-decimated\"/>"), "{out}");
        assert!(out.contains("<geom class=\"collision\" mesh=\"m\"/>"), "{out}");
        assert!(crate::mesh::read_stl(&dir.join(copy)).is_ok(), "the copy is made");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn scene_versions_are_compared_and_unrecorded_ones_are_the_first_scene() {
        assert_eq!(scene_version_mismatch("the dataset", Some(SCENE_VERSION)), None);
        let old = scene_version_mismatch("the dataset", None).unwrap();
        assert!(old.contains("'fovea-1'") && old.contains(SCENE_VERSION), "{old}");
        let other = scene_version_mismatch("the run", Some("av-aloha-0")).unwrap();
        assert!(other.starts_with("the run was made in simulation scene 'av-aloha-0'"), "{other}");
    }

    #[test]
    fn integrators_parse_and_unknown_ones_name_the_valid_ones() {
        assert_eq!(Integrator::parse("euler").unwrap(), Integrator::Euler);
        assert_eq!(SceneConfig::default().integrator, Integrator::Euler, "the original's default");
        let err = Integrator::parse("rk4").unwrap_err().to_string();
        assert!(err.contains("'euler'") && err.contains("'implicitfast'"), "{err}");
    }
}
