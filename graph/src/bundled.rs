//! The default model in `models/` (trained on procedural shapes; see models/README.md),
//! compiled in so that `las-vk sample` and C ABI hosts need no files and no downloads.

use std::path::Path;

use crate::model_file::ModelFile;

const OCCUPANCY: &[u8] = include_bytes!("../../models/occupancy.safetensors");
const SDF: &[u8] = include_bytes!("../../models/sdf.safetensors");

/// Both stages of the bundled model.
pub fn models() -> Result<Vec<ModelFile>, String> {
    [(OCCUPANCY, "models/occupancy.safetensors (bundled)"), (SDF, "models/sdf.safetensors (bundled)")]
        .iter()
        .map(|(bytes, name)| ModelFile::parse(bytes, Path::new(name)).map_err(|e| e.to_string()))
        .collect()
}
