//! What `sample` records about each shape: one JSON object with every setting that made it
//! (printed with `--json`, written beside the mesh as `<mesh stem>.json`, and appended to the
//! output folder's manifest).
//!
//! The manifest is `manifest.jsonl`, or `manifest.shard-I-of-K.jsonl` for `--shard I/K`: one
//! file per shard, so the processes of a sharded request never write one file (shared
//! folders are often NFS or Lustre, where O_APPEND writes from several clients may
//! interleave or overwrite). Each line is still one `write` on an O_APPEND file, so runs
//! that do share one manifest on a local disk add whole lines.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;
use sha2::{Digest, Sha256};

use crate::args::{PrecisionArg, Stage};
use crate::error::{CliError, Result};

/// A model file and its SHA-256.
#[derive(Clone, Debug, Serialize)]
pub struct ModelHash {
    /// occupancy, sdf or vit.
    pub stage: String,
    /// The path given, or `bundled:models/<file>`.
    pub file: String,
    pub sha256: String,
}

impl ModelHash {
    /// Hashes a file (streamed).
    pub fn of_file(stage: &str, path: &Path) -> Result<Self> {
        let mut f = std::fs::File::open(path).map_err(|e| CliError::io(path, e))?;
        let mut h = Sha256::new();
        std::io::copy(&mut f, &mut h).map_err(|e| CliError::io(path, e))?;
        Ok(ModelHash { stage: stage.into(), file: path.display().to_string(), sha256: hex(&h.finalize()) })
    }

    fn bundled(stage: &str, file: &str, sha256: &str) -> Self {
        ModelHash { stage: stage.into(), file: format!("bundled:models/{file}"), sha256: sha256.into() }
    }

    /// The bundled category model's files.
    pub fn bundled_category() -> Vec<Self> {
        vec![
            Self::bundled("occupancy", "occupancy.safetensors", env!("BUNDLED_OCCUPANCY_SHA256")),
            Self::bundled("sdf", "sdf.safetensors", env!("BUNDLED_SDF_SHA256")),
        ]
    }

    /// The bundled sketch model's files (its SDF stage is the category model's) and its ViT.
    pub fn bundled_sketch() -> Vec<Self> {
        vec![
            Self::bundled("occupancy", "sketch_occupancy.safetensors", env!("BUNDLED_SKETCH_OCCUPANCY_SHA256")),
            Self::bundled("sdf", "sdf.safetensors", env!("BUNDLED_SDF_SHA256")),
            Self::bundled("vit", "sketch_vit.safetensors", env!("BUNDLED_SKETCH_VIT_SHA256")),
        ]
    }
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// The sketch condition of a shape.
#[derive(Clone, Debug, Serialize)]
pub struct SketchRecord {
    /// The sketch image (`--sketch`), or None with `--mix`.
    pub file: Option<String>,
    /// The `--mix` spec, or None.
    pub mix: Option<String>,
    /// The sketch camera (`--view`).
    pub view: Option<String>,
    pub kernel_size: f32,
    pub vit_heads: Option<usize>,
}

/// The settings shared by every shape of a run.
#[derive(Clone, Debug, Serialize)]
pub struct Settings {
    pub steps: usize,
    pub sdf_steps: usize,
    pub guidance: f32,
    pub ddim: bool,
    pub precision: PrecisionArg,
    pub stage: Stage,
    pub keep_all: bool,
    pub grid_frame: bool,
    pub format: &'static str,
}

/// Stage times of the batch a shape ran in, in seconds.
#[derive(Clone, Debug, Serialize)]
pub struct Times {
    pub occupancy: f64,
    pub handoff: f64,
    pub sdf: f64,
    pub mesh: f64,
}

/// One shape. `seed` with `batch_size` and `index` reproduce it: `--seed SEED --num
/// BATCH_SIZE` makes it as that batch's shape `index`; with `--seeds` every batch is one shape
/// (`batch_size` 1), and `--seeds SEED` makes it again.
#[derive(Clone, Debug, Serialize)]
pub struct ShapeRecord {
    pub las_vk_version: &'static str,
    /// The mesh file.
    pub file: String,
    /// Its preview PNG (`--preview`), if any.
    pub preview: Option<String>,
    pub seed: u64,
    pub index: usize,
    pub batch_size: usize,
    /// `I/K` with `--shard`.
    pub shard: Option<String>,
    pub category: Option<&'static str>,
    pub sketch: Option<SketchRecord>,
    pub settings: Settings,
    pub models: Vec<ModelHash>,
    pub device: String,
    pub triangles: usize,
    pub vertices: usize,
    pub cells: usize,
    pub leaves: usize,
    pub times_s: Times,
}

impl ShapeRecord {
    /// One line of JSON (no newline).
    pub fn line(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| CliError::context("settings record", e))
    }

    /// Where the record of a mesh goes: beside it, `<mesh stem>.json` (like the preview's
    /// `<mesh stem>.png`).
    pub fn sidecar_path(mesh: &Path) -> PathBuf {
        mesh.with_extension("json")
    }
}

/// The manifest of an output folder: `manifest.jsonl`, or one file per shard.
pub fn manifest_path(out: &Path, shard: Option<crate::sample::seeds::Shard>) -> PathBuf {
    match shard {
        None => out.join("manifest.jsonl"),
        Some(s) => out.join(format!("manifest.shard-{}-of-{}.jsonl", s.index, s.count)),
    }
}

/// Appends one line with one `write` call on an O_APPEND file.
pub fn append_line(path: &Path, line: &str) -> Result<()> {
    let mut f = std::fs::OpenOptions::new().create(true).append(true).open(path).map_err(|e| CliError::io(path, e))?;
    let mut bytes = Vec::with_capacity(line.len() + 1);
    bytes.extend_from_slice(line.as_bytes());
    bytes.push(b'\n');
    let n = f.write(&bytes).map_err(|e| CliError::io(path, e))?;
    if n != bytes.len() {
        return Err(format!(
            "{}: short write ({n} of {} bytes) appending a manifest line",
            path.display(),
            bytes.len()
        )
        .into());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn file_hashes_are_sha256() {
        let p = std::env::temp_dir().join(format!("las-vk-hash-test-{}", std::process::id()));
        std::fs::write(&p, b"abc").unwrap();
        let h = ModelHash::of_file("sdf", &p).unwrap();
        std::fs::remove_file(&p).unwrap();
        assert_eq!(h.sha256, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    }

    #[test]
    fn bundled_hashes_match_the_model_files() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models");
        for h in ModelHash::bundled_sketch().into_iter().chain(ModelHash::bundled_category()) {
            let file = h.file.strip_prefix("bundled:models/").unwrap();
            assert_eq!(ModelHash::of_file(&h.stage, &dir.join(file)).unwrap().sha256, h.sha256);
        }
    }

    #[test]
    fn manifest_lines_append() {
        let p = std::env::temp_dir().join(format!("las-vk-manifest-test-{}.jsonl", std::process::id()));
        let _ = std::fs::remove_file(&p);
        append_line(&p, "{\"a\":1}").unwrap();
        append_line(&p, "{\"a\":2}").unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        std::fs::remove_file(&p).unwrap();
        assert_eq!(text, "{\"a\":1}\n{\"a\":2}\n");
    }
}
