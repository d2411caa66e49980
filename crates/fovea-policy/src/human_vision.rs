//! Weights interchange with the original implementation, human-vision's LeRobot fork
//! (github.com/ian-chuang/human-vision), whose `flare` policy is saved as a LeRobot
//! `pretrained_model` folder: `config.json` (its `FlareConfig`, as draccus writes it) and
//! `model.safetensors` (the policy's whole `state_dict`, float32).
//!
//! [`import`] reads such a folder into a fovea policy with [`Numerics::HumanVision`], so that
//! it computes what the original computes; [`export`] writes one from a fovea policy, which
//! the original's `FlarePolicy.from_pretrained` loads with strict key matching. The module
//! names, the condition's column order and every numerical difference between the two are
//! set out in docs/research/original-flare-policy.md; in short:
//!
//! - names: fovea's `encoder.layer2.…` is the original's `flow.net.vision_encoder.backbone.
//!   backbone.5.…`, `blocks.3.adaln_modulation` is `flow.net.decoder.layers.3.adaLN_modulation.1`,
//!   and so on ([`original_key`]);
//! - the condition Linear sees, per history step, [image feature, gaze, state] in fovea and all
//!   states, then all image features in the original: its columns are permuted
//!   ([`condition_columns`]);
//! - the original's state also holds buffers fovea keeps as constants (the ImageNet statistics,
//!   the spatial softmax's grid, BatchNorm batch counters): checked on import, written on export.

use crate::config::{DenoiserHead, ImageInput, Numerics, PolicyConfig, PolicyVariant, TrainConfig};
use crate::model::{Policy, IMAGENET_MEAN, IMAGENET_STD};
use crate::run::{placeholder_stats, CheckpointInfo, DatasetInfo, TrainError, RUN_VERSION};
use crate::weights_file::{StorageDtype, WeightsFileInfo, WEIGHTS_FILE_VERSION};
use fovea_sim::Task;
use serde_json::{json, Value};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// The folder's configuration file.
pub const CONFIG_FILE: &str = "config.json";
/// The folder's weights file.
pub const MODEL_FILE: &str = "model.safetensors";

/// The original's policy rate: 25 Hz recordings, one policy step per 3 frames.
const ORIGINAL_FPS: f64 = 8.333333333;
/// The smp UNet's decoder channels (its default, which the original does not change).
const SMP_DECODER: [i64; 5] = [256, 128, 64, 32, 16];
/// torchvision's ResNet18 base width, the only one the original builds.
const RESNET18_WIDTH: i64 = 64;

/// What [`import`] made of a folder.
pub struct Imported {
    /// The policy, float32 on the CPU.
    pub policy: Policy,
    /// Its description as a fovea weights file (`weights_file::write` writes both).
    pub info: WeightsFileInfo,
    /// Actions the original executes per chunk (`n_action_steps`): `fovea eval --execute N`.
    pub n_action_steps: usize,
}

fn config_error(dir: &Path, why: impl std::fmt::Display) -> TrainError {
    TrainError::Config(format!("{}: {why}", dir.join(CONFIG_FILE).display()))
}

fn file_error(path: &Path, why: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> TrainError {
    TrainError::File { path: path.to_path_buf(), source: why.into() }
}

/// fovea's name of a variable → the original's `state_dict` key (`None`: a variable the
/// original does not have, e.g. `final-adaln`'s modulation or `state+Nobs`'s projection).
pub fn original_key(name: &str) -> Option<String> {
    const NET: &str = "flow.net.";
    let (module, rest) = name.split_once('.')?;
    Some(match module {
        "normalizer" => match rest {
            "state_min" => "normalize_inputs.buffer_observation_state.min".into(),
            "state_max" => "normalize_inputs.buffer_observation_state.max".into(),
            "action_min" => "unnormalize_outputs.buffer_action.min".into(),
            "action_max" => "unnormalize_outputs.buffer_action.max".into(),
            _ => return None,
        },
        "gaze_unet" => format!("{NET}vision_encoder.gaze_model.{rest}"),
        // The GroupNorm ResNet18 is a Sequential of torchvision's children: 0 conv1, 1 bn1,
        // (2 relu, 3 maxpool), 4..7 layer1..4.
        "encoder" => {
            let (part, tail) = rest.split_once('.')?;
            let index = match part {
                "conv1" => 0,
                "bn1" => 1,
                "layer1" => 4,
                "layer2" => 5,
                "layer3" => 6,
                "layer4" => 7,
                _ => return None,
            };
            format!("{NET}vision_encoder.backbone.backbone.{index}.{tail}")
        }
        "feature" => format!("{NET}vision_encoder.linear.{rest}"),
        "state_proj" => format!("{NET}robot_state_proj.0.{rest}"),
        "cond_proj" => format!("{NET}global_cond_proj.{rest}"),
        "time_fc1" => format!("{NET}timestep_encoder.1.{rest}"),
        "time_fc2" => format!("{NET}timestep_encoder.3.{rest}"),
        "action_in" => format!("{NET}noise_input_proj.{rest}"),
        "action_out" => format!("{NET}action_head.{rest}"),
        "blocks" => {
            let (layer, tail) = rest.split_once('.')?;
            let (part, param) = tail.split_once('.')?;
            let part = match part {
                "attn_qkv" => "attn.qkv",
                "attn_proj" => "attn.proj",
                "mlp_fc1" => "mlp.fc1",
                "mlp_fc2" => "mlp.fc2",
                "adaln_modulation" => "adaLN_modulation.1",
                "norm1" => "norm1",
                "norm2" => "norm2",
                _ => return None,
            };
            format!("{NET}decoder.layers.{layer}.{part}.{param}")
        }
        _ => return None,
    })
}

/// For each column of fovea's condition Linear, the original's column.
///
/// fovea's input is, per history step t, [image feature (F'), state (S)]: column t·(F'+S) + q
/// is feature q of step t, column t·(F'+S) + F' + k is state k of step t. The original's is all
/// states, then all image features: state k of step t at t·S + k, feature q of step t at
/// T·S + t·F' + q. `per_frame` is F' (the image feature, with the gaze when there is one).
pub fn condition_columns(history: i64, state_dim: i64, per_frame: i64) -> Vec<i64> {
    let per_step = per_frame + state_dim;
    (0..history * per_step)
        .map(|column| {
            let (t, q) = (column / per_step, column % per_step);
            if q < per_frame {
                history * state_dim + t * per_frame + q
            } else {
                t * state_dim + (q - per_frame)
            }
        })
        .collect()
}

/// The inverse permutation of `columns`.
fn inverse(columns: &[i64]) -> Vec<i64> {
    let mut inv = vec![0i64; columns.len()];
    for (fovea, &original) in columns.iter().enumerate() {
        inv[original as usize] = fovea as i64;
    }
    inv
}

/// F' of `config`: the image feature and, for gaze variants, the gaze's (x, y).
fn per_frame(config: &PolicyConfig) -> i64 {
    config.feature_dim + if config.variant.uses_gaze() { 2 } else { 0 }
}

/// The key prefix of an input's normalisation buffers (LeRobot: `buffer_` + the key with `.`
/// as `_`).
fn buffer_key(feature: &str) -> String {
    format!("buffer_{}", feature.replace('.', "_"))
}

fn camera_key(camera: &str) -> String {
    fovea_data::features::image(camera)
}

/// The `(H, W)` pair of a draccus tuple.
fn pair(dir: &Path, v: &Value, name: &str) -> Result<(i64, i64), TrainError> {
    match v.as_array().map(|a| a.iter().map(Value::as_i64).collect::<Option<Vec<_>>>()) {
        Some(Some(a)) if a.len() == 2 && a.iter().all(|&x| x > 0) => Ok((a[0], a[1])),
        _ => Err(config_error(dir, format!("{name} must be two positive integers, got {v}"))),
    }
}

/// Reads config.json into fovea's configuration (human-vision numerics), refusing what fovea's
/// model cannot compute exactly. Returns the configuration and `n_action_steps`.
fn policy_config(dir: &Path, cfg: &Value) -> Result<(PolicyConfig, usize), TrainError> {
    let bad = |why: String| config_error(dir, why);
    let field = |name: &str| cfg.get(name).unwrap_or(&Value::Null);
    let int = |name: &str, default: i64| -> Result<i64, TrainError> {
        match field(name) {
            Value::Null => Ok(default),
            v => v.as_i64().ok_or_else(|| bad(format!("{name} must be an integer, got {v}"))),
        }
    };
    let float = |v: &Value, name: &str, default: f64| -> Result<f64, TrainError> {
        match v {
            Value::Null => Ok(default),
            v => v.as_f64().ok_or_else(|| bad(format!("{name} must be a number, got {v}"))),
        }
    };
    let text = |v: &Value, default: &str| v.as_str().unwrap_or(default).to_string();
    if text(field("type"), "") != "flare" {
        return Err(bad(format!(
            "policy type {} is not the original's flare policy (\"type\": \"flare\")",
            field("type")
        )));
    }
    if text(field("flow_net"), "transformer") != "transformer" {
        return Err(bad("flow_net must be \"transformer\": fovea has no 1-D UNet denoiser".into()));
    }
    let sigma = float(field("flow_matcher_kwargs").get("sigma").unwrap_or(&Value::Null), "sigma", 0.0)?;
    if text(field("flow_matcher"), "target") != "target" || sigma != 0.0 {
        return Err(bad(
            "the flow matcher must be \"target\" with sigma 0 (rectified flow), as fovea's".into()
        ));
    }
    let modes = field("normalization_mapping");
    for (kind, mode) in [("VISUAL", "MEAN_STD"), ("STATE", "MIN_MAX"), ("ACTION", "MIN_MAX")] {
        if !modes.is_null() && text(&modes[kind], mode) != mode {
            return Err(bad(format!("normalization_mapping {kind} must be {mode}, as fovea normalises")));
        }
    }
    let fps = float(field("fps"), "fps", ORIGINAL_FPS)?;
    if (fps - ORIGINAL_FPS).abs() > 1e-3 {
        return Err(bad(format!("fps {fps}: fovea's policy runs at {ORIGINAL_FPS} (one step per 3 frames)")));
    }
    if int("n_obs_step_size", 1)? != 1 {
        return Err(bad(
            "n_obs_step_size must be 1: fovea's history is as far apart as the chunk's actions".into()
        ));
    }
    let vision = field("vision");
    let vfield = |name: &str| vision.get(name).unwrap_or(&Value::Null);
    let flag = |name: &str, default: bool| vfield(name).as_bool().unwrap_or(default);
    if flag("use_spatial_softmax", true) {
        return Err(bad(
            "vision.use_spatial_softmax is true: fovea's encoder pools by average, as the paper's runs (false)"
                .into(),
        ));
    }
    if flag("gaze_add_small_features", false) {
        return Err(bad(
            "vision.gaze_add_small_features is true: fovea has no second ResNet on the fovea".into()
        ));
    }
    let keys = |name: &str, default: &str| -> Vec<String> {
        vfield(name)
            .as_array()
            .map(|a| a.iter().filter_map(|k| k.as_str().map(str::to_string)).collect())
            .unwrap_or_else(|| vec![default.to_string()])
    };
    let images = keys("image_keys", "observation.images.zed_cam_left");
    let camera = match images.as_slice() {
        [one] => one
            .strip_prefix("observation.images.")
            .ok_or_else(|| bad(format!("image key {one} is not observation.images.CAMERA")))?
            .to_string(),
        _ => return Err(bad(format!("vision.image_keys {images:?}: fovea's policy sees one camera"))),
    };
    let use_gaze = flag("use_gaze", false);
    if use_gaze && keys("eye_keys", fovea_data::features::LEFT_EYE).len() != 1 {
        return Err(bad("vision.eye_keys: fovea predicts one eye's gaze".into()));
    }
    let observation_keys = field("observation_keys");
    if observation_keys.as_array().is_some_and(|a| {
        a.iter().any(|k| {
            k.as_str() != Some(&camera_key(&camera)) && k.as_str() != Some(fovea_data::features::STATE)
        })
    }) {
        return Err(bad(format!(
            "observation_keys {observation_keys}: fovea's policy sees the camera and observation.state only"
        )));
    }
    let shape = |features: &str, key: &str| -> Option<i64> {
        field(features).get(key)?.get("shape")?.as_array()?.first()?.as_i64()
    };
    let state_dim = shape("input_features", fovea_data::features::STATE).unwrap_or(21);
    let action_dim = shape("output_features", fovea_data::features::ACTION).unwrap_or(21);
    let resize = pair(dir, vfield("resize_shape"), "vision.resize_shape")?;
    let crop = pair(dir, vfield("crop_shape"), "vision.crop_shape")?;
    let gaze_crop = match vfield("gaze_crop_shape") {
        Value::Null => (48, 64),
        v => pair(dir, v, "vision.gaze_crop_shape")?,
    };
    let (dim_model, heads, layers) =
        (int("dim_model", 512)?, int("n_heads", 8)?, int("n_decoder_layers", 6)?);
    let time_dim = int("time_dim", 128)?;
    if time_dim * 4 != dim_model {
        return Err(bad(format!(
            "time_dim {time_dim}: the original's time MLP is time_dim·4 wide, fovea's dim_model ({dim_model}) wide; they must be equal"
        )));
    }
    let chunk = int("chunk_size", 16)?;
    if int("rope_max_seq_len", 16)? < chunk {
        return Err(bad("rope_max_seq_len is below chunk_size: the original could not run it".into()));
    }
    let mlp_ratio = float(field("mlp_ratio"), "mlp_ratio", 4.0)?;
    let history = int("n_obs_steps", 1)?;
    if !(1..=64).contains(&history) {
        return Err(bad(format!("n_obs_steps {history}: fovea's history is 1 to 64 observations")));
    }
    let (image, image_size, train_crop, downscaled_resize) = if use_gaze {
        (ImageInput::Fovea, resize, crop, (53, 71))
    } else if crop == gaze_crop && crop != resize {
        // The downscaled variant: the whole frame, of the dataset's size (input_features; the
        // paper's 240×320 when not given), resized to resize_shape and cropped to the fovea's
        // size. No training crop of the frame comes first.
        let frame = field("input_features")
            .get(camera_key(&camera))
            .and_then(|f| f.get("shape"))
            .map(|s| {
                pair(
                    dir,
                    &Value::Array(s.as_array().map_or(vec![], |a| a.iter().skip(1).cloned().collect())),
                    "the image feature's shape",
                )
            })
            .transpose()?
            .unwrap_or((240, 320));
        (ImageInput::Downscaled, frame, frame, resize)
    } else {
        (ImageInput::Full, resize, crop, (53, 71))
    };
    let variant = PolicyVariant { image, history: history as usize };
    let config = PolicyConfig {
        preset: "imported".into(),
        variant,
        camera,
        image_size,
        train_crop,
        gaze_input: gaze_crop,
        fovea: gaze_crop,
        downscaled_resize,
        unet_width: RESNET18_WIDTH,
        unet_decoder: SMP_DECODER.to_vec(),
        encoder_width: RESNET18_WIDTH,
        feature_dim: match vfield("out_dim") {
            Value::Null => 64,
            v => v.as_i64().ok_or_else(|| bad(format!("vision.out_dim must be an integer, got {v}")))?,
        },
        feature_dropout: float(vfield("dropout"), "vision.dropout", 0.1)?,
        state_dropout: float(field("state_dropout"), "state_dropout", 0.3)?,
        state_dim,
        env_state_dim: 0,
        action_dim,
        chunk,
        frame_stride: 3,
        action_offset: 0,
        dit_width: dim_model,
        dit_layers: layers,
        dit_heads: heads,
        dit_mlp: (dim_model as f64 * mlp_ratio) as i64,
        time_embedding: time_dim,
        time_scale: 1.0,
        head: DenoiserHead::Linear,
        numerics: Numerics::HumanVision,
        flow_steps: int("num_sampling_steps", 6)? as usize,
        gaze_loss_weight: 1.0,
        crop_gradient: false,
        unet_batch_over_frames: false,
    };
    config.validate().map_err(|e| bad(format!("gives a model fovea cannot build: {e}")))?;
    let n_action_steps = int("n_action_steps", 8)?;
    if !(1..=chunk).contains(&n_action_steps) {
        return Err(bad(format!("n_action_steps {n_action_steps} must be 1 to chunk_size ({chunk})")));
    }
    Ok((config, n_action_steps as usize))
}

fn max_difference(a: &Tensor, b: &Tensor) -> f64 {
    if a.size() != b.size() {
        return f64::INFINITY;
    }
    (a - b).abs().max().double_value(&[])
}

/// The original's buffers that fovea keeps as constants, with their values for `config`:
/// the image statistics (ImageNet, (3, 1, 1)), the spatial-softmax grid ((H·W, 2), rows
/// (x_j, y_i)), and the target normalisation's copy of the action range.
fn constant_buffers(config: &PolicyConfig, policy: &Policy) -> Vec<(String, Tensor)> {
    let stats = policy.norm_stats();
    let image = buffer_key(&camera_key(&config.camera));
    let mut out = vec![
        (format!("normalize_inputs.{image}.mean"), Tensor::from_slice(&IMAGENET_MEAN).view([3, 1, 1])),
        (format!("normalize_inputs.{image}.std"), Tensor::from_slice(&IMAGENET_STD).view([3, 1, 1])),
        ("normalize_targets.buffer_action.min".into(), Tensor::from_slice(&stats.action_min)),
        ("normalize_targets.buffer_action.max".into(), Tensor::from_slice(&stats.action_max)),
    ];
    if config.variant.uses_gaze() {
        let (h, w) = config.gaze_input;
        let (xs, ys) = (crate::ops::corner_grid(w), crate::ops::corner_grid(h));
        let rows: Vec<f32> = ys.iter().flat_map(|&y| xs.iter().flat_map(move |&x| [x, y])).collect();
        out.push((
            "flow.net.vision_encoder.spatial_softmax.pos_grid".into(),
            Tensor::from_slice(&rows).view([h * w, 2]),
        ));
    }
    out
}

/// Reads the original's `pretrained_model` folder `dir` into a fovea policy (human-vision
/// numerics, float32, CPU). Every tensor of the folder is used or checked, and every
/// variable of the policy comes from the folder: a missing or unknown tensor, or a shape
/// that does not fit, is an error that lists them. `task` (default: the folder's
/// train_config.json's environment task, else thread-needle) is what `fovea eval` runs it on.
pub fn import(dir: &Path, task: Option<Task>) -> Result<Imported, TrainError> {
    let config_path = dir.join(CONFIG_FILE);
    let text = std::fs::read_to_string(&config_path).map_err(|e| {
        file_error(
            &config_path,
            format!("{e}: a pretrained_model folder holds config.json and model.safetensors"),
        )
    })?;
    let cfg: Value = serde_json::from_str(&text).map_err(|e| file_error(&config_path, e))?;
    let (config, n_action_steps) = policy_config(dir, &cfg)?;
    let policy = Policy::new(config.clone(), &placeholder_stats(&config), Device::Cpu)?;
    let model_path = dir.join(MODEL_FILE);
    let mut tensors = crate::tensor_file::read(&model_path)?;
    let mismatch = |why: String| file_error(&model_path, why);
    // safetensors drops one of two names that share storage: take the action range from
    // either normalisation.
    for bound in ["min", "max"] {
        let (out, target) = (
            format!("unnormalize_outputs.buffer_action.{bound}"),
            format!("normalize_targets.buffer_action.{bound}"),
        );
        if !tensors.contains_key(&out) {
            if let Some(t) = tensors.get(&target) {
                let t = t.shallow_clone();
                tensors.insert(out, t);
            }
        } else if !tensors.contains_key(&target) {
            let t = tensors[&out].shallow_clone();
            tensors.insert(target, t);
        }
    }

    // Every variable from its key.
    let columns = condition_columns(config.variant.history as i64, config.state_dim, per_frame(&config));
    let mut missing = Vec::new();
    let mut misshapen = Vec::new();
    let mut values: Vec<(String, Tensor)> = Vec::new();
    for (name, var) in policy.vs.variables() {
        let Some(key) = original_key(&name) else {
            return Err(TrainError::Config(format!(
                "fovea variable {name} has no counterpart in the original"
            )));
        };
        let Some(t) = tensors.remove(&key) else {
            missing.push(key);
            continue;
        };
        let t = if name == "cond_proj.weight" && t.dim() == 2 && t.size()[1] == columns.len() as i64 {
            t.index_select(1, &Tensor::from_slice(&columns))
        } else {
            t
        };
        if t.size() != var.size() {
            misshapen.push(format!("{key} {:?} (fovea's {name} is {:?})", t.size(), var.size()));
            continue;
        }
        values.push((name, t));
    }
    if !missing.is_empty() || !misshapen.is_empty() {
        // The variables come in a HashMap's order: sorted, the message is the same every time.
        missing.sort();
        misshapen.sort();
        let mut why = String::new();
        if !missing.is_empty() {
            why += &format!("{} tensors missing: {}", missing.len(), missing.join(", "));
        }
        if !misshapen.is_empty() {
            why += &format!(
                "{}{} tensors of another shape: {}",
                if why.is_empty() { "" } else { "; " },
                misshapen.len(),
                misshapen.join(", ")
            );
        }
        return Err(mismatch(format!("{why} (config.json describes another model than these weights)")));
    }
    // The normalisation buffers' tensors in the policy share storage with these variables.
    tch::no_grad(|| {
        let vars = policy.vs.variables();
        for (name, t) in &values {
            let mut var = vars[name].shallow_clone();
            var.copy_(t);
        }
    });

    // The rest: constants fovea computes (checked), BatchNorm counters (unused in evaluation).
    let mut unknown = Vec::new();
    let constants: HashMap<String, Tensor> = constant_buffers(&config, &policy).into_iter().collect();
    for (key, t) in std::mem::take(&mut tensors) {
        if key.ends_with(".num_batches_tracked") && key.starts_with("flow.net.vision_encoder.gaze_model.") {
            continue;
        }
        match constants.get(&key) {
            Some(want) => {
                let d = max_difference(&t.to_kind(Kind::Float), want);
                if d > 1e-6 {
                    return Err(mismatch(format!(
                        "{key} differs from what fovea computes (max |Δ| {d:e}): fovea uses ImageNet image statistics, the corner-aligned gaze grid and one action range"
                    )));
                }
            }
            None => unknown.push(key),
        }
    }
    if !unknown.is_empty() {
        return Err(mismatch(format!(
            "{} tensors fovea's model has no place for: {} (is this a flare policy of another layout?)",
            unknown.len(),
            unknown.join(", ")
        )));
    }

    let step = dir.parent().and_then(|p| p.file_name()).and_then(|n| n.to_str()).and_then(|n| n.parse().ok());
    let task = task.or_else(|| recorded_task(dir)).unwrap_or_else(Task::before_it_was_recorded);
    let (h, w) = config.image_size;
    let info = WeightsFileInfo {
        version: WEIGHTS_FILE_VERSION,
        checkpoint: CheckpointInfo {
            version: RUN_VERSION,
            step: step.unwrap_or(0),
            policy: config.clone(),
            train: TrainConfig::default(),
            elapsed_s: 0.0,
            paused_s: 0.0,
            cpus: vec![],
            peak_memory_bytes: 0,
        },
        dataset: DatasetInfo {
            path: dir.display().to_string(),
            episodes: 0,
            frames: 0,
            has_gaze: config.variant.uses_gaze(),
            scene_version: None,
            task,
            image_size: (w as u32, h as u32),
        },
        weights: crate::run::Weights::Live,
        dtype: StorageDtype::F32,
        source: dir.display().to_string(),
    };
    Ok(Imported { policy, info, n_action_steps })
}

/// The fovea task of the original's environment (`train_config.json` beside config.json:
/// `env.task`, e.g. `thread-needle-v1`).
fn recorded_task(dir: &Path) -> Option<Task> {
    let text = std::fs::read_to_string(dir.join("train_config.json")).ok()?;
    let cfg: Value = serde_json::from_str(&text).ok()?;
    let name = cfg.get("env")?.get("task")?.as_str()?;
    let name = name.rsplit_once("-v").map_or(name, |(base, version)| {
        if version.chars().all(|c| c.is_ascii_digit()) {
            base
        } else {
            name
        }
    });
    name.parse::<Task>().ok()
}

/// Why `config` cannot be written in the original's layout, if it cannot.
pub fn unexportable(config: &PolicyConfig) -> Option<String> {
    let why = if !config.numerics.is_human_vision() {
        "it was trained with fovea's numerics; the original would compute other actions from these weights (train with --numerics human-vision, or import from the original)".to_string()
    } else if config.head != DenoiserHead::Linear {
        "its head is final-adaln; the original has a plain Linear head".into()
    } else if config.time_scale != 1.0 {
        format!("its time scale is {}; the original embeds the raw flow time", config.time_scale)
    } else if !config.variant.uses_images() {
        "it is a state+Nobs variant; the original sees images".into()
    } else if config.encoder_width != RESNET18_WIDTH
        || (config.variant.uses_gaze()
            && (config.unet_width != RESNET18_WIDTH || config.unet_decoder != SMP_DECODER))
    {
        "its ResNet18s are not torchvision's width 64 (or its UNet decoder not smp's 256/128/64/32/16): the original builds those only (the paper preset)".into()
    } else if config.gaze_input != config.fovea {
        "its gaze UNet input and foveal crop differ in size; the original uses gaze_crop_shape for both"
            .into()
    } else if config.dit_width != 4 * config.time_embedding {
        "its time MLP is not 4·time_embedding wide, as the original's".into()
    } else if config.frame_stride != 3 || config.action_offset != 0 {
        "its history or actions are not 3 frames apart from the newest observation on, as the original's"
            .into()
    } else {
        return None;
    };
    Some(why)
}

/// The original's config.json for `config` (draccus's layout of `FlareConfig`: every field,
/// tuples as lists, enums by name).
fn original_config(config: &PolicyConfig, n_action_steps: usize) -> Value {
    use fovea_data::features::{ACTION, LEFT_EYE, STATE};
    let camera = camera_key(&config.camera);
    let (h, w) = config.image_size;
    let downscaled = config.variant.image == ImageInput::Downscaled;
    let (resize_shape, crop_shape) = if downscaled {
        (config.downscaled_resize, config.fovea)
    } else {
        (config.image_size, config.train_crop)
    };
    let list = |(a, b): (i64, i64)| json!([a, b]);
    json!({
        "type": "flare",
        "n_obs_steps": config.variant.history,
        "normalization_mapping": {"VISUAL": "MEAN_STD", "STATE": "MIN_MAX", "ACTION": "MIN_MAX"},
        "observation_keys": [camera, STATE],
        "input_features": {
            (STATE): {"type": "STATE", "shape": [config.state_dim]},
            camera.clone(): {"type": "VISUAL", "shape": [3, h, w]},
        },
        "output_features": {(ACTION): {"type": "ACTION", "shape": [config.action_dim]}},
        "device": "cpu",
        "use_amp": false,
        "use_ema": false,
        "ema_power": 0.75,
        "fps": ORIGINAL_FPS,
        "n_obs_step_size": 1,
        "chunk_size": config.chunk,
        "n_action_steps": n_action_steps,
        "drop_n_last_frames": 24,
        "vision": {
            "resize_shape": list(resize_shape),
            "crop_shape": list(crop_shape),
            "crop_is_random": true,
            "use_spatial_softmax": false,
            "num_kp": 32,
            "out_dim": config.feature_dim,
            "dropout": config.feature_dropout,
            "use_gaze": config.variant.uses_gaze(),
            "gaze_crop_shape": list(config.fovea),
            "gaze_add_small_features": false,
            "gaze_peripheral_dropout": 0.3,
            "eye_keys": [LEFT_EYE],
            "image_keys": [camera],
        },
        "flow_net": "transformer",
        "down_dims": [512, 1024, 2048],
        "kernel_size": 5,
        "n_groups": 8,
        "diffusion_step_embed_dim": 128,
        "use_film_scale_modulation": true,
        "dim_model": config.dit_width,
        "n_heads": config.dit_heads,
        "mlp_ratio": config.dit_mlp as f64 / config.dit_width as f64,
        "n_decoder_layers": config.dit_layers,
        "dropout": 0.1,
        "time_dim": config.time_embedding,
        "rope_max_seq_len": config.chunk.max(16),
        "state_dropout": config.state_dropout,
        "flow_matcher": "target",
        "num_sampling_steps": config.flow_steps,
        "flow_matcher_kwargs": {"sigma": 0.0},
        "optimizer_lr": 1e-4,
        "optimizer_lr_backbone": 1e-4,
        "optimizer_betas": [0.95, 0.999],
        "optimizer_eps": 1e-8,
        "optimizer_weight_decay": 1e-6,
        "scheduler_name": "cosine",
        "scheduler_warmup_steps": 500,
        "grad_clip_norm": 1.0,
    })
}

/// Writes `policy` as the original's `pretrained_model` folder `dir` (config.json and
/// model.safetensors, float32; BatchNorm counters as int64 zeros). The folder is written
/// beside `dir` and renamed into place, so that an interrupted export leaves nothing half-made.
pub fn export(policy: &Policy, n_action_steps: usize, dir: &Path) -> Result<(), TrainError> {
    let config = &policy.config;
    if let Some(why) = unexportable(config) {
        return Err(TrainError::Config(format!(
            "this policy cannot be written in the original's layout: {why}"
        )));
    }
    if !(1..=config.chunk as usize).contains(&n_action_steps) {
        return Err(TrainError::Config(format!(
            "n_action_steps {n_action_steps} must be 1 to the chunk ({})",
            config.chunk
        )));
    }
    let inverse_columns =
        inverse(&condition_columns(config.variant.history as i64, config.state_dim, per_frame(config)));
    let mut stored: BTreeMap<String, Tensor> = BTreeMap::new();
    for (name, var) in policy.vs.variables() {
        let key = original_key(&name).ok_or_else(|| {
            TrainError::Config(format!("fovea variable {name} has no counterpart in the original"))
        })?;
        let t = var.detach().to_device(Device::Cpu).to_kind(Kind::Float);
        let t = if name == "cond_proj.weight" {
            t.index_select(1, &Tensor::from_slice(&inverse_columns))
        } else {
            t
        };
        // BatchNorm's batch counter, which the original saves and evaluation never reads.
        if let Some(bn) = key.strip_suffix(".running_var") {
            stored.insert(format!("{bn}.num_batches_tracked"), Tensor::zeros([], (Kind::Int64, Device::Cpu)));
        }
        stored.insert(key, t.contiguous());
    }
    for (key, t) in constant_buffers(config, policy) {
        stored.insert(key, t.contiguous());
    }
    let metadata = HashMap::from([("format".to_string(), "pt".to_string())]);
    let bytes = crate::tensor_file::to_bytes(&stored, metadata).map_err(|e| file_error(dir, e))?;
    let config_text =
        serde_json::to_string_pretty(&original_config(config, n_action_steps)).expect("serialisable");

    let name = dir
        .file_name()
        .ok_or_else(|| TrainError::Config(format!("{}: name the folder to write", dir.display())))?;
    let parent = dir.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| file_error(parent, e))?;
    let staging = parent.join(format!(".{}.tmp-{}", name.to_string_lossy(), std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir_all(&staging).map_err(|e| file_error(&staging, e))?;
    std::fs::write(staging.join(MODEL_FILE), &bytes).map_err(|e| file_error(&staging.join(MODEL_FILE), e))?;
    std::fs::write(staging.join(CONFIG_FILE), config_text)
        .map_err(|e| file_error(&staging.join(CONFIG_FILE), e))?;
    if dir.exists() {
        // Only a folder this function wrote is replaced.
        let ours = dir.join(CONFIG_FILE).is_file() && dir.join(MODEL_FILE).is_file();
        let entries = std::fs::read_dir(dir).map_err(|e| file_error(dir, e))?.count();
        if !ours || entries != 2 {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(TrainError::Config(format!(
                "{} exists and is not a pretrained_model folder of two files: choose another --out",
                dir.display()
            )));
        }
        std::fs::remove_dir_all(dir).map_err(|e| file_error(dir, e))?;
    }
    std::fs::rename(&staging, dir).map_err(|e| file_error(dir, e))
}

/// The original's keys that [`import`] reads (every variable's, the checked constants'), for
/// tests and listings.
pub fn expected_keys(policy: &Policy) -> BTreeSet<String> {
    let mut keys: BTreeSet<String> = policy.vs.variables().keys().filter_map(|n| original_key(n)).collect();
    keys.extend(constant_buffers(&policy.config, policy).into_iter().map(|(k, _)| k));
    keys
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::NormStats;
    use rand::{Rng, SeedableRng};

    #[test]
    fn condition_columns_by_hand() {
        // T = 2 steps, S = 1 state, F' = 2 features. fovea: [f0 f0' s0 | f1 f1' s1]; the
        // original: [s0 s1 | f0 f0' f1 f1'].
        let columns = condition_columns(2, 1, 2);
        assert_eq!(columns, vec![2, 3, 0, 4, 5, 1]);
        assert_eq!(inverse(&columns), vec![2, 5, 0, 1, 3, 4]);
    }

    #[test]
    fn original_keys_by_hand() {
        for (fovea, original) in [
            (
                "encoder.layer2.0.downsample.1.weight",
                "flow.net.vision_encoder.backbone.backbone.5.0.downsample.1.weight",
            ),
            ("encoder.bn1.bias", "flow.net.vision_encoder.backbone.backbone.1.bias"),
            ("blocks.3.adaln_modulation.weight", "flow.net.decoder.layers.3.adaLN_modulation.1.weight"),
            ("blocks.0.norm2.weight", "flow.net.decoder.layers.0.norm2.weight"),
            (
                "gaze_unet.decoder.blocks.4.conv2.1.running_var",
                "flow.net.vision_encoder.gaze_model.decoder.blocks.4.conv2.1.running_var",
            ),
            ("time_fc2.bias", "flow.net.timestep_encoder.3.bias"),
            ("normalizer.action_max", "unnormalize_outputs.buffer_action.max"),
        ] {
            assert_eq!(original_key(fovea).as_deref(), Some(original), "{fovea}");
        }
        assert_eq!(original_key("final_modulation.weight"), None);
    }

    /// The paper's vision (torchvision/smp ResNet18s, which export needs) with a small image,
    /// fovea and transformer, so that the test runs in seconds.
    fn small_config(variant: &str) -> PolicyConfig {
        PolicyConfig {
            preset: "test".into(),
            image_size: (48, 64),
            train_crop: (44, 60),
            gaze_input: (12, 16),
            fovea: (12, 16),
            downscaled_resize: (14, 19),
            feature_dim: 32,
            dit_width: 32,
            dit_layers: 2,
            dit_heads: 2,
            dit_mlp: 64,
            time_embedding: 8,
            numerics: Numerics::HumanVision,
            ..PolicyConfig::paper(PolicyVariant::parse(variant).unwrap())
        }
    }

    /// Every variable drawn at random (gains and variances positive), so that no block is the
    /// identity and every tensor's mapping shows.
    fn random_policy(config: PolicyConfig, seed: u64) -> Policy {
        let mut stats = NormStats::symmetric(&config, 1.0);
        stats.state_min.iter_mut().enumerate().for_each(|(i, v)| *v -= i as f32 * 0.1);
        let policy = Policy::new(config, &stats, Device::Cpu).unwrap();
        // From a generator of the test's own, in name order: the same weights on any machine
        // and whatever other tests draw from torch's global generator meanwhile.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        tch::no_grad(|| {
            let variables: BTreeMap<String, Tensor> = policy.vs.variables().into_iter().collect();
            for (name, mut t) in variables {
                if name.starts_with("normalizer.") {
                    continue;
                }
                let positive =
                    name.ends_with("running_var") || name.contains("norm") && name.ends_with(".weight");
                let (lo, hi) = if positive { (0.75, 1.25) } else { (-0.09, 0.09) };
                t.copy_(&uniform(&mut rng, &t.size(), lo, hi));
            }
        });
        policy
    }

    /// A float32 tensor of `shape` uniform in [lo, hi) from `rng`.
    fn uniform(rng: &mut rand_chacha::ChaCha8Rng, shape: &[i64], lo: f32, hi: f32) -> Tensor {
        let n: i64 = shape.iter().product();
        let values: Vec<f32> = (0..n).map(|_| rng.gen_range(lo..hi)).collect();
        Tensor::from_slice(&values).view(shape)
    }

    fn temp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("fovea-hv-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn config_json(folder: &Path) -> Value {
        serde_json::from_str(&std::fs::read_to_string(folder.join(CONFIG_FILE)).unwrap()).unwrap()
    }

    #[test]
    fn export_then_import_is_the_identity_on_every_tensor() {
        let dir = temp("round-trip");
        for variant in ["crop+2obs", "1obs", "downscaled+2obs"] {
            let policy = random_policy(small_config(variant), 3);
            let folder = dir.join(variant).join("pretrained_model");
            export(&policy, 8, &folder).unwrap();
            // The folder holds the original's keys and nothing else.
            let keys: BTreeSet<String> =
                crate::tensor_file::read(&folder.join(MODEL_FILE)).unwrap().into_keys().collect();
            let counters = keys.iter().filter(|k| k.ends_with("num_batches_tracked")).count();
            assert_eq!(keys.len(), expected_keys(&policy).len() + counters, "{variant}");
            assert_eq!(config_json(&folder)["type"], "flare");
            let imported = import(&folder, None).unwrap();
            // What the original does not record: the downscaled resize of other variants, and a
            // training crop of the frame before the downscaled variant's resize.
            let mut config = policy.config.clone();
            config.preset = "imported".into();
            if config.variant.image == ImageInput::Downscaled {
                config.train_crop = config.image_size;
            } else {
                config.downscaled_resize = (53, 71);
            }
            assert_eq!(
                imported.policy.config, config,
                "{variant}: the configuration survives the round trip"
            );
            assert_eq!(imported.n_action_steps, 8);
            let back = imported.policy.vs.variables();
            for (name, t) in policy.vs.variables() {
                assert!(back[&name].equal(&t), "{variant}: {name} changed");
            }
            assert_eq!(imported.info.dataset.task, Task::THREAD_NEEDLE);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn import_refuses_a_missing_an_unknown_or_a_misshapen_tensor_and_names_it() {
        let dir = temp("refuse");
        let policy = random_policy(small_config("crop+1obs"), 4);
        let folder = dir.join("pretrained_model");
        export(&policy, 8, &folder).unwrap();
        let model = folder.join(MODEL_FILE);
        let original = crate::tensor_file::read(&model).unwrap();
        let rewrite = |edit: &dyn Fn(&mut BTreeMap<String, Tensor>)| {
            let mut tensors: BTreeMap<String, Tensor> =
                original.iter().map(|(k, t)| (k.clone(), t.shallow_clone())).collect();
            edit(&mut tensors);
            crate::tensor_file::write(&model, &tensors).unwrap();
            match import(&folder, None) {
                Ok(_) => panic!("the import must fail"),
                Err(e) => e.to_string(),
            }
        };
        let gone = "flow.net.decoder.layers.1.norm1.weight";
        let e = rewrite(&|t| {
            t.remove(gone);
        });
        assert!(e.contains("missing") && e.contains(gone), "{e}");
        let e = rewrite(&|t| {
            t.insert(
                "flow.net.vision_encoder.pool.weight".into(),
                Tensor::zeros([4], (Kind::Float, Device::Cpu)),
            );
        });
        assert!(e.contains("no place for") && e.contains("flow.net.vision_encoder.pool.weight"), "{e}");
        let e = rewrite(&|t| {
            t.insert("flow.net.action_head.bias".into(), Tensor::zeros([5], (Kind::Float, Device::Cpu)));
        });
        assert!(e.contains("another shape") && e.contains("flow.net.action_head.bias"), "{e}");
        let e = rewrite(&|t| {
            let grid = "flow.net.vision_encoder.spatial_softmax.pos_grid";
            let moved = t[grid].shallow_clone() * 0.5;
            t.insert(grid.into(), moved);
        });
        assert!(e.contains("pos_grid") && e.contains("differs"), "{e}");
        // A configuration outside what fovea computes is refused by name.
        crate::tensor_file::write(&model, &original).unwrap();
        let mut cfg = config_json(&folder);
        cfg["vision"]["use_spatial_softmax"] = json!(true);
        std::fs::write(folder.join(CONFIG_FILE), cfg.to_string()).unwrap();
        let e = import(&folder, None).err().expect("refused").to_string();
        assert!(e.contains("use_spatial_softmax"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn only_policies_with_the_originals_numerics_and_shapes_export() {
        let fovea_numerics = PolicyConfig { numerics: Numerics::Fovea, ..small_config("crop+1obs") };
        assert!(unexportable(&fovea_numerics).unwrap().contains("--numerics human-vision"));
        let cpu = PolicyConfig {
            numerics: Numerics::HumanVision,
            ..PolicyConfig::cpu(PolicyVariant::parse("crop+8obs").unwrap())
        };
        assert!(unexportable(&cpu).unwrap().contains("width 64"));
        assert_eq!(unexportable(&small_config("8obs")), None);
        assert_eq!(
            unexportable(&PolicyConfig { numerics: Numerics::HumanVision, ..PolicyConfig::default() }),
            None
        );
    }

    /// The golden comparison with the original implementation: per case, a policy of random
    /// weights (from a seed) exported in the original's layout, inputs, and what the original's
    /// code predicted for them (tests/golden/human-vision/README.md says how they were recorded).
    struct GoldenCase {
        name: &'static str,
        variant: &'static str,
        batch: i64,
        /// The frames' size: the policy's, or another the original resizes from.
        frame: (i64, i64),
        /// The paper preset's model exactly (56.7 M parameters, 240×320 frames); its inputs
        /// (7 MB) are drawn again from their seed rather than stored.
        paper: bool,
    }

    const GOLDEN_CASES: [GoldenCase; 6] = [
        GoldenCase { name: "crop8obs", variant: "crop+8obs", batch: 1, frame: (48, 64), paper: false },
        GoldenCase { name: "crop1obs", variant: "crop+1obs", batch: 2, frame: (96, 128), paper: false },
        GoldenCase { name: "8obs", variant: "8obs", batch: 1, frame: (48, 64), paper: false },
        GoldenCase { name: "1obs", variant: "1obs", batch: 2, frame: (48, 64), paper: false },
        GoldenCase {
            name: "downscaled8obs",
            variant: "downscaled+8obs",
            batch: 1,
            frame: (48, 64),
            paper: false,
        },
        GoldenCase { name: "paper-crop8obs", variant: "crop+8obs", batch: 1, frame: (240, 320), paper: true },
    ];

    fn golden_dir() -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/human-vision")
    }

    /// Sum and absolute sum of every tensor of a model file: enough to tell whether this
    /// machine drew the same random weights as the one that recorded the case.
    fn fingerprint(model: &Path) -> (f64, f64) {
        crate::tensor_file::read(model).unwrap().values().fold((0.0, 0.0), |(s, a), t| {
            let t = t.to_kind(Kind::Double);
            (s + t.sum(Kind::Double).double_value(&[]), a + t.abs().sum(Kind::Double).double_value(&[]))
        })
    }

    fn golden_inputs(case: &GoldenCase, config: &PolicyConfig, seed: u64) -> BTreeMap<String, Tensor> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let t = config.variant.history as i64;
        let (h, w) = case.frame;
        // Frames as 8-bit images are (k/255), as a renderer gives them.
        let frames =
            (uniform(&mut rng, &[case.batch, t, 3, h, w], 0.0, 256.0).floor() / 255.0).clamp(0.0, 1.0);
        // A standard normal sample of the noise, by Box–Muller.
        let (u1, u2) = (
            uniform(&mut rng, &[case.batch, 16, 21], 1e-7, 1.0),
            uniform(&mut rng, &[case.batch, 16, 21], 0.0, 1.0),
        );
        let noise = (u1.log() * -2.0).sqrt() * (u2 * (2.0 * std::f64::consts::PI)).cos();
        BTreeMap::from([
            (crate::predict_io::image_key(&config.camera), frames),
            (crate::predict_io::STATE.to_string(), uniform(&mut rng, &[case.batch, t, 21], -1.0, 1.0)),
            (crate::predict_io::NOISE.to_string(), noise),
        ])
    }

    #[test]
    fn imported_policies_predict_what_the_original_predicts() {
        let golden = golden_dir();
        // FOVEA_HUMAN_VISION_GOLDEN_OUT=DIR writes the cases for recording instead (README).
        let record = std::env::var_os("FOVEA_HUMAN_VISION_GOLDEN_OUT").map(std::path::PathBuf::from);
        let scratch = temp("golden");
        for (k, case) in GOLDEN_CASES.iter().enumerate() {
            let config = if case.paper {
                let variant = PolicyVariant::parse(case.variant).unwrap();
                PolicyConfig { numerics: Numerics::HumanVision, ..PolicyConfig::paper(variant) }
            } else {
                small_config(case.variant)
            };
            let policy = random_policy(config, 100 + k as u64);
            let case_dir = golden.join(case.name);
            let folder = record.as_ref().unwrap_or(&scratch).join(case.name).join("pretrained_model");
            export(&policy, 8, &folder).unwrap();
            let (sum, abs_sum) = fingerprint(&folder.join(MODEL_FILE));
            // Stored inputs in the case's folder; the paper case's beside its weights.
            let inputs_file = if case.paper {
                folder.with_file_name("inputs.safetensors")
            } else {
                case_dir.join("inputs.safetensors")
            };
            if record.is_some() {
                std::fs::create_dir_all(&case_dir).unwrap();
                crate::tensor_file::write(&inputs_file, &golden_inputs(case, &policy.config, 200 + k as u64))
                    .unwrap();
                let print = json!({"sum": sum, "abs_sum": abs_sum});
                std::fs::write(case_dir.join("weights.json"), print.to_string()).unwrap();
                continue;
            }
            let recorded: Value =
                serde_json::from_str(&std::fs::read_to_string(case_dir.join("weights.json")).unwrap())
                    .unwrap();
            let same = |a: f64, b: &Value| (a - b.as_f64().unwrap()).abs() <= 1e-9 * a.abs().max(1.0);
            assert!(
                same(sum, &recorded["sum"]) && same(abs_sum, &recorded["abs_sum"]),
                "{}: this machine's random weights are not the recorded ones ({sum}, {abs_sum} vs {recorded}): libtorch's generator differs, the comparison would be meaningless",
                case.name
            );
            let imported = import(&folder, None).unwrap();
            let inputs = if case.paper {
                golden_inputs(case, &policy.config, 200 + k as u64)
            } else {
                crate::tensor_file::read(&inputs_file).unwrap()
            };
            let want = crate::tensor_file::read(&case_dir.join("outputs.safetensors")).unwrap();
            let got = crate::predict_io::predict(&imported.policy, &inputs).unwrap();
            let action_error = max_difference(&got.actions, &want["action"]);
            assert!(
                action_error <= 1e-3,
                "{}: actions differ from the original's by {action_error:e}",
                case.name
            );
            let gaze_error = got.gaze.as_ref().map(|g| max_difference(g, &want["gaze"]));
            if let Some(e) = gaze_error {
                assert!(e <= 1e-4, "{}: gaze differs from the original's by {e:e}", case.name);
            }
            // The comparison can fail: the same weights with fovea's own numerics predict
            // otherwise, by far more than the tolerance.
            let fovea_config = PolicyConfig { numerics: Numerics::Fovea, ..imported.policy.config.clone() };
            let fovea = Policy::new(fovea_config, &imported.policy.norm_stats(), Device::Cpu).unwrap();
            tch::no_grad(|| {
                let from = imported.policy.vs.variables();
                for (name, mut t) in fovea.vs.variables() {
                    t.copy_(&from[&name]);
                }
            });
            let fovea_frames = if case.frame == fovea.config.image_size { inputs } else { BTreeMap::new() };
            if let Ok(other) = crate::predict_io::predict(&fovea, &fovea_frames) {
                let apart = max_difference(&other.actions, &want["action"]);
                assert!(
                    apart > 1e-2,
                    "{}: fovea's numerics are only {apart:e} away: the case cannot tell them apart",
                    case.name
                );
            }
            eprintln!("{}: max |Δ| actions {action_error:e}, gaze {gaze_error:?}", case.name);
        }
        std::fs::remove_dir_all(&scratch).unwrap();
    }
}
