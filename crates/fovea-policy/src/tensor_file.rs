//! Plain safetensors files of named tensors, read and written through libtorch tensors: the
//! original implementation's weights, and `fovea policy predict`'s inputs and outputs.

use crate::run::TrainError;
use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;
use tch::{Device, Kind, Tensor};

fn file_error(path: &Path, why: impl Into<Box<dyn std::error::Error + Send + Sync>>) -> TrainError {
    TrainError::File { path: path.to_path_buf(), source: why.into() }
}

/// Every tensor of the file, by name, on the CPU: floating-point ones as float32, int64 ones
/// as they are.
pub fn read(path: &Path) -> Result<BTreeMap<String, Tensor>, TrainError> {
    let bytes = std::fs::read(path).map_err(|e| file_error(path, e))?;
    let file = SafeTensors::deserialize(&bytes)
        .map_err(|e| file_error(path, format!("not a safetensors file: {e:?}")))?;
    file.tensors()
        .into_iter()
        .map(|(name, view)| {
            let kind = match view.dtype() {
                Dtype::F32 => Kind::Float,
                Dtype::F16 => Kind::Half,
                Dtype::BF16 => Kind::BFloat16,
                Dtype::F64 => Kind::Double,
                Dtype::I64 => Kind::Int64,
                other => {
                    return Err(file_error(
                        path,
                        format!("tensor {name} is {other:?}: fovea reads floats and int64"),
                    ))
                }
            };
            let shape: Vec<i64> = view.shape().iter().map(|&d| d as i64).collect();
            let t = Tensor::from_data_size(view.data(), &shape, kind);
            Ok((name, if kind == Kind::Int64 { t } else { t.to_kind(Kind::Float) }))
        })
        .collect()
}

/// `tensors` (float32 or int64; others are stored as float32) as a safetensors file's bytes,
/// with `metadata` in its header.
pub fn to_bytes(
    tensors: &BTreeMap<String, Tensor>,
    metadata: HashMap<String, String>,
) -> Result<Vec<u8>, String> {
    let data: Vec<(&str, Vec<u8>, Vec<usize>, Dtype)> = tensors
        .iter()
        .map(|(name, t)| {
            let t = t.detach().to_device(Device::Cpu);
            let t = if t.kind() == Kind::Int64 { t } else { t.to_kind(Kind::Float) }.contiguous();
            let dtype = if t.kind() == Kind::Int64 { Dtype::I64 } else { Dtype::F32 };
            let mut bytes = vec![0u8; t.numel() * t.kind().elt_size_in_bytes()];
            t.copy_data_u8(&mut bytes, t.numel());
            (name.as_str(), bytes, t.size().iter().map(|&d| d as usize).collect(), dtype)
        })
        .collect();
    let views: Vec<(&str, TensorView)> = data
        .iter()
        .map(|(name, bytes, shape, dtype)| {
            (*name, TensorView::new(*dtype, shape.clone(), bytes).expect("the byte count matches the shape"))
        })
        .collect();
    safetensors::tensor::serialize(views, &Some(metadata)).map_err(|e| format!("{e:?}"))
}

/// Writes `tensors` to `path` atomically (temp file + rename).
pub fn write(path: &Path, tensors: &BTreeMap<String, Tensor>) -> Result<(), TrainError> {
    let bytes = to_bytes(tensors, HashMap::new()).map_err(|e| file_error(path, e))?;
    fovea_sim::image::write_atomic(path, &bytes).map_err(|e| file_error(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensors_round_trip_through_a_file() {
        let dir = std::env::temp_dir().join(format!("fovea-tensor-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.safetensors");
        let tensors = BTreeMap::from([
            ("a".to_string(), Tensor::from_slice(&[1.5f32, -2.0]).view([2, 1])),
            ("count".to_string(), Tensor::from(7i64)),
        ]);
        write(&path, &tensors).unwrap();
        let back = read(&path).unwrap();
        assert!(back["a"].equal(&tensors["a"]));
        assert_eq!((back["count"].kind(), back["count"].int64_value(&[])), (Kind::Int64, 7));
        assert!(read(&dir.join("none.safetensors")).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
