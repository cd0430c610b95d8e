//! `las-vk forward` on sketch-conditioned occupancy models: the condition the official U-Net
//! receives (all the ViT's forward_features tokens and the camera's projection P), checked and
//! turned into what the recorded forward reads.

use std::path::{Path, PathBuf};

use clap::Args;
use lasvk_graph::occupancy_unet::{SketchSetup, SKETCH_TOKENS};
use lasvk_graph::ops::view_mask::MIN_KERNEL_SIZE;
use lasvk_graph::sketch::view::SketchView;

use crate::error::{CliError, Result};
use crate::forward::finite_floats;

/// The official view mask's radius in patches (`--kernel_size` of the official CLI).
const DEFAULT_KERNEL_SIZE: f32 = 4.0;

#[derive(Args)]
pub struct SketchForwardArgs {
    /// Occupancy, sketch models: the ViT's forward_features tokens, class token first, (257, C)
    /// for every sample or (B, 257, C) (the local model reads the 256 patch tokens).
    #[arg(long, value_name = "F.npy")]
    sketch_feature: Option<PathBuf>,
    /// Sketch models: the camera's projection P = K [R | t], (4, 4) or (3, 4) for every sample,
    /// or (B, 4, 4) / (B, 3, 4); the first three rows are used.
    #[arg(long, value_name = "M.npy", conflicts_with = "view")]
    view_matrix: Option<PathBuf>,
    /// Sketch models: the camera as `sample --view` takes it (left, side-left, front,
    /// side-right, right, 0-4, AZIMUTH,ELEVATION, or none: unmasked attention).
    #[arg(long)]
    view: Option<SketchView>,
    /// Sketch models: the view mask's radius in ViT patches (default 4; must exceed 0.657).
    #[arg(long)]
    kernel_size: Option<f32>,
}

/// What the recorded forward of a sketch model reads.
pub struct SketchCondition {
    pub setup: SketchSetup,
    /// (B, 256, C) patch features.
    pub features: Vec<f32>,
    /// (B, 3, 4) projections, None for unmasked attention.
    pub projections: Option<Vec<f32>>,
}

impl SketchForwardArgs {
    /// The sketch flags given on the command line.
    pub fn given(&self) -> Vec<&'static str> {
        let flags = [
            (self.sketch_feature.is_some(), "--sketch-feature"),
            (self.view_matrix.is_some(), "--view-matrix"),
            (self.view.is_some(), "--view"),
            (self.kernel_size.is_some(), "--kernel-size"),
        ];
        flags.into_iter().filter_map(|(on, name)| on.then_some(name)).collect()
    }

    /// The condition of a batch of `batch` for a sketch model reading `dim`-wide features;
    /// `elevation_zero` places the predefined views at elevation 0 (the model's metadata).
    pub fn condition(&self, batch: usize, dim: usize, elevation_zero: bool) -> Result<SketchCondition> {
        let Some(path) = &self.sketch_feature else {
            return Err("this occupancy model is sketch-conditioned: give --sketch-feature F.npy (the ViT tokens) and --view-matrix M.npy or --view V".into());
        };
        let features = patch_features(path, batch, dim)?;
        let projections = match (&self.view_matrix, self.view) {
            (Some(p), None) => Some(view_matrices(p, batch)?),
            (None, Some(v)) => v.projection(elevation_zero).map(|p| {
                let one: Vec<f32> = p.iter().flatten().map(|&x| x as f32).collect();
                one.repeat(batch)
            }),
            (None, None) => {
                return Err("this occupancy model is sketch-conditioned: give its camera, --view-matrix M.npy or --view V (left, side-left, front, side-right, right, 0-4, AZIMUTH,ELEVATION, none)".into())
            }
            (Some(_), Some(_)) => return Err("give --view-matrix or --view, not both".into()),
        };
        let kernel_size = match (self.kernel_size, &projections) {
            (Some(_), None) => {
                return Err("--kernel-size sets the view mask's radius: it has no effect with --view none".into())
            }
            (Some(k), Some(_)) if !(k.is_finite() && k > MIN_KERNEL_SIZE) => {
                return Err(CliError::usage(format!(
                    "--kernel-size {k}: must be a finite number above {MIN_KERNEL_SIZE} (at or below it a voxel can see no patch)"
                )))
            }
            (k, _) => k.unwrap_or(DEFAULT_KERNEL_SIZE),
        };
        let setup = SketchSetup { kernel_size, masked: projections.is_some() };
        Ok(SketchCondition { setup, features, projections })
    }
}

/// (257, C) or (B, 257, C) tokens -> (B, 256, C) patch features (the class token dropped, as the
/// official local model does).
fn patch_features(path: &Path, batch: usize, dim: usize) -> Result<Vec<f32>> {
    let (shape, v) = finite_floats(path, "--sketch-feature")?;
    let tokens = SKETCH_TOKENS + 1;
    let per_sample = tokens * dim;
    let samples = match shape[..] {
        [t, c] if t == tokens && c == dim => vec![&v[..]; batch],
        [b, t, c] if b == batch && t == tokens && c == dim => v.chunks_exact(per_sample).collect(),
        _ => {
            return Err(CliError::usage(format!(
                "--sketch-feature {}: shape {shape:?}, expected ({tokens}, {dim}) or ({batch}, {tokens}, {dim}): the ViT's forward_features tokens, class token first, as wide as the model's features",
                path.display()
            )))
        }
    };
    Ok(samples.into_iter().flat_map(|s| s[dim..].iter().copied()).collect())
}

/// (4, 4), (3, 4), (B, 4, 4) or (B, 3, 4) -> (B, 3, 4): the first three rows of each.
fn view_matrices(path: &Path, batch: usize) -> Result<Vec<f32>> {
    let (shape, v) = finite_floats(path, "--view-matrix")?;
    let (count, rows) = match shape[..] {
        [r @ (3 | 4), 4] => (1, r),
        [b, r @ (3 | 4), 4] if b == batch => (b, r),
        _ => {
            return Err(CliError::usage(format!(
                "--view-matrix {}: shape {shape:?}, expected (4, 4), (3, 4), ({batch}, 4, 4) or ({batch}, 3, 4)",
                path.display()
            )))
        }
    };
    let one: Vec<f32> = v.chunks_exact(rows * 4).flat_map(|m| m[..12].iter().copied()).collect();
    Ok(if count == 1 { one.repeat(batch) } else { one })
}
