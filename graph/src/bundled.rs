//! The default models in `models/` (trained on procedural shapes; see models/README.md),
//! compiled in so that `las-vk sample` and C ABI hosts need no files and no downloads.

use std::path::Path;

use crate::error::Result;
use crate::model_file::ModelFile;
use crate::sketch::condition::VitSource;

const OCCUPANCY: &[u8] = include_bytes!("../../models/occupancy.safetensors");
const SDF: &[u8] = include_bytes!("../../models/sdf.safetensors");
const SKETCH_OCCUPANCY: &[u8] = include_bytes!("../../models/sketch_occupancy.safetensors");
const SKETCH_VIT: &[u8] = include_bytes!("../../models/sketch_vit.safetensors");

const SDF_NAME: &str = "models/sdf.safetensors (bundled)";

fn parse(files: &[(&[u8], &str)]) -> Result<Vec<ModelFile>> {
    files.iter().map(|(bytes, name)| ModelFile::parse(bytes, Path::new(name))).collect()
}

/// Both stages of the bundled category model.
pub fn models() -> Result<Vec<ModelFile>> {
    parse(&[(OCCUPANCY, "models/occupancy.safetensors (bundled)"), (SDF, SDF_NAME)])
}

/// The bundled sketch model: its occupancy stage and the category model's SDF stage (the SDF
/// stage is conditioned on the occupancy grid only, so one serves both).
pub fn sketch_models() -> Result<Vec<ModelFile>> {
    parse(&[(SKETCH_OCCUPANCY, "models/sketch_occupancy.safetensors (bundled)"), (SDF, SDF_NAME)])
}

/// The small ViT the bundled sketch model was trained with.
pub fn sketch_vit() -> VitSource<'static> {
    VitSource::Bytes(SKETCH_VIT, Path::new("models/sketch_vit.safetensors (bundled)"))
}
