//! las-vk's own model file: safetensors with the model description in its metadata.
//!
//! Metadata keys: `format` = "las-vk model", `format_version` = "1", `stage` = "sdf" or
//! "occupancy", `config.<name>` for every architecture hyper-parameter (as text),
//! `hyper_parameters` (the checkpoint's constructor arguments as JSON, for reference),
//! `source` and `weights` ("ema" or "model"). Tensors are f32 or f16 under the official
//! parameter names (without the `ema_model.denoise_fn.` prefix).

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use safetensors::{Dtype, SafeTensors};

use crate::error::{Error, Result};

pub const FORMAT: &str = "las-vk model";
pub const FORMAT_VERSION: &str = "1";
/// Largest model file read (the official models are under 200 MB in f32).
pub const MAX_MODEL_BYTES: u64 = 4 << 30;

/// Which diffusion stage a model file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Occupancy,
    Sdf,
}

impl Stage {
    pub fn name(self) -> &'static str {
        match self {
            Stage::Occupancy => "occupancy",
            Stage::Sdf => "sdf",
        }
    }
}

/// A model file in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelFile {
    pub stage: Stage,
    /// Architecture hyper-parameters, `config.<name>` in the file.
    pub config: BTreeMap<String, String>,
    /// Other metadata (hyper_parameters, source, weights).
    pub info: BTreeMap<String, String>,
    /// Name -> (shape, values).
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
}

fn err<T>(path: &Path, what: impl fmt::Display) -> Result<T> {
    Err(Error::ModelFile { path: path.to_path_buf(), reason: what.to_string() })
}

/// A problem with the model description, outside any one file.
fn config_err(reason: String) -> Error {
    Error::ModelFile { path: PathBuf::new(), reason }
}

impl ModelFile {
    /// A config value, or an error naming it.
    pub fn config_usize(&self, key: &str) -> Result<usize> {
        let v = self.config.get(key).ok_or_else(|| config_err(format!("model config has no `{key}`")))?;
        v.parse().map_err(|_| config_err(format!("model config `{key}` = `{v}` is not an integer")))
    }

    /// Writes the file (f16 storage with `half`) through a temporary file and a rename, so a
    /// failure never leaves a half-written model.
    pub fn write(&self, path: &Path, half: bool) -> Result<()> {
        let mut meta: BTreeMap<String, String> = self.info.clone();
        meta.insert("format".into(), FORMAT.into());
        meta.insert("format_version".into(), FORMAT_VERSION.into());
        meta.insert("stage".into(), self.stage.name().into());
        for (k, v) in &self.config {
            meta.insert(format!("config.{k}"), v.clone());
        }
        write_safetensors(path, &self.tensors, meta.into_iter().collect(), half)
    }

    /// Reads and checks a model file: present, safetensors, complete, our format and version,
    /// a known stage, float tensors without NaN or Inf.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = lasvk_engine::files::read_limited(path, MAX_MODEL_BYTES).or_else(|e| err(path, e))?;
        Self::parse(&bytes, path)
    }

    /// Checks and reads a model file's bytes (`path` names it in errors).
    pub fn parse(bytes: &[u8], path: &Path) -> Result<Self> {
        if bytes.len() < 8 {
            return err(path, "not a safetensors file (shorter than its 8-byte header)");
        }
        let header = u64::from_le_bytes(bytes[..8].try_into().unwrap());
        if header > bytes.len() as u64 - 8 {
            return err(path, "truncated (the header is cut off) or not a safetensors file");
        }
        let st = SafeTensors::deserialize(bytes).or_else(|e| match e {
            safetensors::SafeTensorError::MetadataIncompleteBuffer => {
                err(path, format!("truncated: {} bytes, the header describes more", bytes.len()))
            }
            e => err(path, format!("not a safetensors file or damaged: {e}")),
        })?;
        let (_, meta) = SafeTensors::read_metadata(bytes).or_else(|e| err(path, e))?;
        let meta = meta.metadata().clone().unwrap_or_default();
        if meta.get("format").map(String::as_str) != Some(FORMAT) {
            return err(path, "not a las-vk model file (no `format` = \"las-vk model\"); convert official checkpoints with `las-vk convert`");
        }
        match meta.get("format_version").map(String::as_str) {
            Some(FORMAT_VERSION) => {}
            Some(v) => {
                return err(
                    path,
                    format!("model format version {v} is not supported (this las-vk reads {FORMAT_VERSION})"),
                )
            }
            None => return err(path, "no format_version"),
        }
        let stage = match meta.get("stage").map(String::as_str) {
            Some("sdf") => Stage::Sdf,
            Some("occupancy") => Stage::Occupancy,
            other => return err(path, format!("unknown stage {other:?}")),
        };
        let mut config = BTreeMap::new();
        let mut info = BTreeMap::new();
        for (k, v) in meta {
            match k.strip_prefix("config.") {
                Some(name) => {
                    config.insert(name.to_string(), v);
                }
                None if !matches!(k.as_str(), "format" | "format_version" | "stage") => {
                    info.insert(k, v);
                }
                None => {}
            }
        }
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            let values: Vec<f32> = match view.dtype() {
                Dtype::F32 => view.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect(),
                Dtype::F16 => view
                    .data()
                    .chunks_exact(2)
                    .map(|c| crate::checkpoint::f16_to_f32(u16::from_le_bytes([c[0], c[1]])))
                    .collect(),
                other => return err(path, format!("tensor `{name}` has type {other:?}; model files hold f32 or f16")),
            };
            if let Some(i) = values.iter().position(|v| !v.is_finite()) {
                return err(path, format!("tensor `{name}` element {i} is {}", values[i]));
            }
            tensors.insert(name, (view.shape().to_vec(), values));
        }
        crate::model_config::validate(stage, &config).map_err(|e| e.in_model_file(path))?;
        Ok(ModelFile { stage, config, info, tensors })
    }
}

/// Writes `tensors` (name -> (shape, values)) as f16 or f32 safetensors with `meta`, through
/// a temporary file and a rename, so a failure never leaves a half-written file.
pub fn write_safetensors(
    path: &Path,
    tensors: &BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    meta: std::collections::HashMap<String, String>,
    half: bool,
) -> Result<()> {
    let data: Vec<(String, Vec<usize>, Vec<u8>)> = tensors
        .iter()
        .map(|(name, (shape, values))| {
            let bytes = if half {
                values.iter().flat_map(|&v| f32_to_f16(v).to_le_bytes()).collect()
            } else {
                values.iter().flat_map(|v| v.to_le_bytes()).collect()
            };
            (name.clone(), shape.clone(), bytes)
        })
        .collect();
    let dtype = if half { Dtype::F16 } else { Dtype::F32 };
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = data
        .iter()
        .map(|(n, s, b)| (n.clone(), safetensors::tensor::TensorView::new(dtype, s.clone(), b).expect("sizes match")))
        .collect();
    let bytes = safetensors::serialize(views, Some(meta)).map_err(|e| config_err(e.to_string()))?;
    Ok(lasvk_engine::files::write_atomic(path, &bytes)?)
}

pub use lasvk_engine::half::f32_to_f16;

#[cfg(test)]
mod file_tests {
    use super::*;

    fn sample() -> ModelFile {
        let mut tensors = BTreeMap::new();
        tensors.insert("a.weight".to_string(), (vec![2, 2], vec![1.0, 2.0, 3.0, 4.0]));
        ModelFile {
            stage: Stage::Sdf,
            config: [("base_channels".to_string(), "2".to_string())].into(),
            info: BTreeMap::new(),
            tensors,
        }
    }

    #[test]
    fn loading_names_each_problem() {
        let dir = std::env::temp_dir().join(format!("lasvk-model-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.safetensors");
        sample().write(&p, false).unwrap();
        assert_eq!(ModelFile::open(&p).unwrap(), sample());
        // f16 storage round-trips these values exactly.
        sample().write(&p, true).unwrap();
        assert_eq!(ModelFile::open(&p).unwrap().tensors, sample().tensors);
        let e = ModelFile::open(&dir.join("none.safetensors")).unwrap_err().to_string();
        assert!(e.contains("none.safetensors"), "{e}");
        // Unsupported version (patched in the header, same length).
        sample().write(&p, false).unwrap();
        let mut bytes = std::fs::read(&p).unwrap();
        let key = b"\"format_version\":\"1\"";
        let at = bytes.windows(key.len()).position(|w| w == key).expect("version in the header");
        bytes[at + key.len() - 2] = b'9';
        std::fs::write(&p, &bytes).unwrap();
        let e = ModelFile::open(&p).unwrap_err().to_string();
        assert!(e.contains("version 9 is not supported"), "{e}");
        // NaN in a tensor.
        let mut m = sample();
        m.tensors.get_mut("a.weight").unwrap().1[2] = f32::NAN;
        m.write(&p, false).unwrap();
        let e = ModelFile::open(&p).unwrap_err().to_string();
        assert!(e.contains("`a.weight` element 2 is NaN"), "{e}");
        // Not one of ours.
        std::fs::write(
            &p,
            safetensors::serialize(Vec::<(String, safetensors::tensor::TensorView<'_>)>::new(), None).unwrap(),
        )
        .unwrap();
        let e = ModelFile::open(&p).unwrap_err().to_string();
        assert!(e.contains("not a las-vk model file"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
