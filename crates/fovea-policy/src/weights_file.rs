//! A trained policy in one file, for publishing: one checkpoint's weights (EMA or live) as
//! safetensors, with everything needed to run it in the file's `__metadata__` under
//! [`METADATA_KEY`] (a JSON [`WeightsFileInfo`]: the checkpoint's step and configurations, and
//! the dataset's task, scene version and image size that evaluation renders at).
//!
//! Trainable parameters may be stored as float16 (half the size; the EMA weights of a cpu-preset
//! policy are ≈ 19 MB); buffers (the normalisation statistics) always stay float32, because
//! their error would move every action. Loading converts back to the model's float32. Python
//! reads the file with `safetensors.safe_open(path, "pt")` (`.metadata()["fovea"]`).

use crate::model::Policy;
use crate::run::{
    latest_checkpoint, load_checkpoint, placeholder_stats, read_run_info, run_dir_of, CheckpointInfo,
    DatasetInfo, TrainError, Weights,
};
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// The `__metadata__` key that holds the [`WeightsFileInfo`] JSON.
pub const METADATA_KEY: &str = "fovea";
/// Layout version of weights files.
pub const WEIGHTS_FILE_VERSION: u32 = 1;

/// How the trainable parameters are stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StorageDtype {
    /// IEEE half precision.
    F16,
    /// Single precision, as trained: a lossless copy.
    F32,
}

impl std::str::FromStr for StorageDtype {
    type Err = TrainError;
    fn from_str(s: &str) -> Result<Self, TrainError> {
        Self::parse(s)
    }
}

impl StorageDtype {
    /// The short names [`StorageDtype::parse`] reads (`float16`, `float32` too).
    pub const NAMES: [&'static str; 2] = ["f16", "f32"];

    /// `f16` or `f32`.
    pub fn parse(name: &str) -> Result<Self, TrainError> {
        match name {
            "f16" | "float16" => Ok(Self::F16),
            "f32" | "float32" => Ok(Self::F32),
            other => Err(TrainError::Config(format!("unknown --dtype '{other}': use f16 or f32"))),
        }
    }

    /// `float16` or `float32`.
    pub fn name(self) -> &'static str {
        match self {
            Self::F16 => "float16",
            Self::F32 => "float32",
        }
    }

    fn kind(self) -> Kind {
        match self {
            Self::F16 => Kind::Half,
            Self::F32 => Kind::Float,
        }
    }
}

/// What a weights file says about itself (`__metadata__["fovea"]`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct WeightsFileInfo {
    /// [`WEIGHTS_FILE_VERSION`].
    pub version: u32,
    /// The checkpoint the weights come from: step, model and trainer configuration, time.
    pub checkpoint: CheckpointInfo,
    /// What the run was trained on.
    pub dataset: DatasetInfo,
    /// Which of the checkpoint's weights.
    pub weights: Weights,
    /// How the trainable parameters are stored.
    pub dtype: StorageDtype,
    /// The checkpoint folder it was exported from, as given.
    pub source: String,
}

/// Whether `path` names a weights file (a `.safetensors` file) rather than a folder.
pub fn is_weights_file(path: &Path) -> bool {
    path.is_file() && path.extension().is_some_and(|e| e == "safetensors")
}

/// Writes `checkpoint`'s `weights` into the single file `out` (atomically). A run folder
/// stands for its latest checkpoint; [`WeightsFileInfo::source`] names the one exported.
pub fn export(
    checkpoint: &Path,
    weights: Weights,
    dtype: StorageDtype,
    out: &Path,
) -> Result<WeightsFileInfo, TrainError> {
    let latest;
    let checkpoint = match run_dir_of(checkpoint) {
        Some(run) if run == checkpoint => {
            latest = latest_checkpoint(&run).ok_or_else(|| {
                TrainError::Config(format!("{} has no checkpoints yet: train it first", run.display()))
            })?;
            latest.as_path()
        }
        _ => checkpoint,
    };
    // A weights file loads too (and is then refused below: it is in no run folder).
    let (policy, checkpoint_info) = if is_weights_file(checkpoint) {
        let (policy, info) = load(checkpoint, Device::Cpu)?;
        (policy, info.checkpoint)
    } else {
        load_checkpoint(checkpoint, weights, Device::Cpu)?
    };
    let run = run_dir_of(checkpoint).ok_or_else(|| {
        TrainError::Config(format!(
            "{} is not inside a run folder (RUN/checkpoints/STEP with RUN/run.json): export needs the run's dataset record",
            checkpoint.display()
        ))
    })?;
    let info = WeightsFileInfo {
        version: WEIGHTS_FILE_VERSION,
        checkpoint: checkpoint_info,
        dataset: read_run_info(&run)?.dataset,
        weights,
        dtype,
        source: checkpoint.display().to_string(),
    };
    write(&policy, &info, out)?;
    Ok(info)
}

/// Writes `policy` with `info` as a weights file `out` (atomically), its trainable parameters
/// stored as `info.dtype`.
pub fn write(policy: &Policy, info: &WeightsFileInfo, out: &Path) -> Result<(), TrainError> {
    if out.extension().is_none_or(|e| e != "safetensors") {
        return Err(TrainError::Config(format!("--out {}: name the file NAME.safetensors", out.display())));
    }
    let dtype = info.dtype;
    // Sorted names: the same checkpoint gives the same bytes.
    let stored: BTreeMap<String, (Tensor, Vec<u8>)> = policy
        .vs
        .variables()
        .into_iter()
        .map(|(name, t)| -> Result<_, TrainError> {
            let kind = if t.requires_grad() { dtype.kind() } else { Kind::Float };
            let t = t.detach().to_kind(kind).contiguous();
            // float16 ends at 65 504: a larger weight would become infinite.
            if !bool::try_from(t.isfinite().all()).unwrap_or(false) {
                return Err(TrainError::Config(format!(
                    "'{name}' does not fit {} (a value beyond its range, or not finite): export with --dtype f32",
                    dtype.name()
                )));
            }
            let mut bytes = vec![0u8; t.numel() * kind.elt_size_in_bytes()];
            t.copy_data_u8(&mut bytes, t.numel());
            Ok((name, (t, bytes)))
        })
        .collect::<Result<_, _>>()?;
    let views = stored
        .iter()
        .map(|(name, (t, bytes))| {
            let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
            let dtype = if t.kind() == Kind::Half { Dtype::F16 } else { Dtype::F32 };
            let view = TensorView::new(dtype, shape, bytes).expect("the byte count matches the shape");
            (name.as_str(), view)
        })
        .collect::<Vec<_>>();
    let metadata =
        HashMap::from([(METADATA_KEY.to_string(), serde_json::to_string(info).expect("serialisable"))]);
    let bytes = safetensors::tensor::serialize(views, &Some(metadata))
        .map_err(|e| TrainError::File { path: out.to_path_buf(), source: format!("{e:?}").into() })?;
    fovea_sim::image::write_atomic(out, &bytes)
        .map_err(|e| TrainError::File { path: out.to_path_buf(), source: e.into() })
}

fn read_file(path: &Path) -> Result<Vec<u8>, TrainError> {
    std::fs::read(path).map_err(|e| TrainError::File { path: path.to_path_buf(), source: e.into() })
}

/// The header of a safetensors file: 8 bytes of little-endian length, then that much JSON.
fn header_len(path: &Path, first8: &[u8]) -> Result<usize, TrainError> {
    let n = first8.try_into().map(u64::from_le_bytes).unwrap_or(u64::MAX);
    // safetensors caps its header at 100 MB.
    if n > 100 << 20 {
        return Err(not_ours(path, "no safetensors header".into()));
    }
    Ok(n as usize)
}

fn not_ours(path: &Path, why: String) -> TrainError {
    TrainError::File {
        path: path.to_path_buf(),
        source: format!("not a fovea weights file ({why}); make one with `fovea policy export`").into(),
    }
}

/// [`WeightsFileInfo`] from the header's JSON.
fn info_from_header(path: &Path, header: &[u8]) -> Result<WeightsFileInfo, TrainError> {
    let header: serde_json::Value =
        serde_json::from_slice(header).map_err(|e| not_ours(path, format!("its header is not JSON: {e}")))?;
    let text = header["__metadata__"][METADATA_KEY]
        .as_str()
        .ok_or_else(|| not_ours(path, format!("no '{METADATA_KEY}' entry in its __metadata__")))?;
    let info: WeightsFileInfo = serde_json::from_str(text).map_err(|e| not_ours(path, e.to_string()))?;
    if info.version != WEIGHTS_FILE_VERSION {
        return Err(TrainError::Config(format!(
            "{} has weights-file layout {} but this fovea reads {WEIGHTS_FILE_VERSION}",
            path.display(),
            info.version
        )));
    }
    Ok(info)
}

/// The metadata of a weights file (its header only is read).
pub fn read_info(path: &Path) -> Result<WeightsFileInfo, TrainError> {
    use std::io::Read;
    let io = |e: std::io::Error| TrainError::File { path: path.to_path_buf(), source: e.into() };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let mut first8 = [0u8; 8];
    file.read_exact(&mut first8).map_err(|_| not_ours(path, "shorter than a header".into()))?;
    let mut header = vec![0u8; header_len(path, &first8)?];
    file.read_exact(&mut header).map_err(|_| not_ours(path, "its header is cut short".into()))?;
    info_from_header(path, &header)
}

/// The policy of a weights file, in float32 on `device`.
pub fn load(path: &Path, device: Device) -> Result<(Policy, WeightsFileInfo), TrainError> {
    let bytes = read_file(path)?;
    let n = header_len(path, bytes.get(..8).unwrap_or_default())?;
    let info = info_from_header(
        path,
        bytes.get(8..8 + n).ok_or_else(|| not_ours(path, "its header is cut short".into()))?,
    )?;
    let tensors = SafeTensors::deserialize(&bytes).map_err(|e| not_ours(path, format!("{e:?}")))?;
    let config = info.checkpoint.policy.clone();
    let policy = Policy::new(config.clone(), &placeholder_stats(&config), device)?;
    let mismatch = |why: String| TrainError::File {
        path: path.to_path_buf(),
        source: format!("{why}: the file does not match the model its metadata describes").into(),
    };
    let variables = policy.vs.variables();
    if tensors.len() != variables.len() {
        return Err(mismatch(format!("{} tensors where the model has {}", tensors.len(), variables.len())));
    }
    for (name, var) in variables {
        let view = tensors.tensor(&name).map_err(|_| mismatch(format!("no tensor '{name}'")))?;
        let kind = match view.dtype() {
            Dtype::F16 => Kind::Half,
            Dtype::F32 => Kind::Float,
            other => return Err(mismatch(format!("'{name}' is {other:?}, not F16 or F32"))),
        };
        let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
        if shape != var.size() {
            return Err(mismatch(format!("'{name}' has shape {shape:?}, the model {:?}", var.size())));
        }
        let source = Tensor::from_data_size(view.data(), &shape, kind);
        // The buffers' tensors in the model share storage with these variables.
        let mut var = var;
        tch::no_grad(|| var.copy_(&source.to_kind(Kind::Float).to_device(device)));
    }
    Ok((policy, info))
}
