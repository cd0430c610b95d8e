//! The U-Nets' hyper-parameters: what each network is built from, the official values, and
//! how a converted model file records them (`config.*`, checked by `model_config`).

use crate::error::{Error, Result};
use crate::model_file::ModelFile;

/// Width of the text (CLIP) condition.
pub const TEXT_DIM: usize = 768;
/// ViT patch tokens the sketch cross-attention attends to (16 x 16, CLS dropped).
pub const SKETCH_TOKENS: usize = 256;
/// Width of the official ViT's features.
pub const OFFICIAL_SKETCH_DIM: usize = 1280;
/// Depths the U-Net spans below the leaves: log2(upfactor 2) + 4 = 5 levels.
pub const LEVELS: usize = 5;

/// Hyper-parameters of the occupancy U-Net.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OccupancyConfig {
    /// R: 8, 32 or 64.
    pub image_size: usize,
    pub base_channels: usize,
    /// Grids r with self-attention (official: 16, 8).
    pub attention_resolutions: Vec<usize>,
    pub num_heads: usize,
    pub text: bool,
    /// Sketch-conditioned: cross-attention to ViT patch features at grids 8^3 and 4^3.
    pub sketch: bool,
    /// Width of the ViT features a sketch model reads (1280 for the official ViT-H).
    pub sketch_dim: usize,
}

impl OccupancyConfig {
    /// The official category model: R = 64, b = 32, attention at 16^3 and 8^3, 4 heads, text.
    pub fn official_category() -> Self {
        OccupancyConfig {
            image_size: 64,
            base_channels: 32,
            attention_resolutions: vec![16, 8],
            num_heads: 4,
            text: true,
            sketch: false,
            sketch_dim: OFFICIAL_SKETCH_DIM,
        }
    }

    /// (c_in, c_out) per level.
    pub fn levels(&self) -> Result<Vec<(usize, usize)>> {
        let multipliers: &[usize] = match self.image_size {
            64 => &[1, 2, 4, 8, 8],
            32 => &[1, 2, 4, 8],
            8 => &[1, 4, 8],
            r => return Err(Error::invalid(format!("occupancy U-Net: image_size {r} is not one of 8, 32, 64"))),
        };
        let b = self.base_channels;
        let ch: Vec<usize> = std::iter::once(b).chain(multipliers.iter().map(|m| b * m)).collect();
        Ok(ch.windows(2).map(|w| (w[0], w[1])).collect())
    }

    /// Whether the grid R / ds has self-attention.
    pub(crate) fn attention_at(&self, ds: usize) -> bool {
        self.attention_resolutions.iter().any(|&r| r * ds == self.image_size)
    }

    /// Whether the grid R / ds has a sketch cross-attention.
    pub(crate) fn cross_attention_at(&self, ds: usize) -> bool {
        self.sketch && matches!(self.image_size / ds, 4 | 8)
    }

    pub fn emb_dim(&self) -> usize {
        4 * self.base_channels
    }
}

impl OccupancyConfig {
    /// The architecture recorded in a converted model file (`config.*` from the checkpoint's
    /// hyper_parameters: image_size, base_channels, attention_resolutions ("16,8" or a JSON
    /// list), with_attention, num_heads, use_text_condition, use_sketch_condition, vit_global,
    /// vit_local).
    pub fn from_model(model: &ModelFile) -> Result<Self> {
        let flag = |k: &str| model.config.get(k).is_some_and(|v| v == "true" || v == "1" || v == "True");
        let image_size = model.config_usize("image_size")?;
        let attention_resolutions = if model.config.contains_key("with_attention") && !flag("with_attention") {
            Vec::new()
        } else {
            let text = model.config.get("attention_resolutions").map_or("16,8", String::as_str);
            crate::model_config::attention_resolutions(text, image_size)?
        };
        let sketch = flag("use_sketch_condition");
        // Global ViT features (the class token) take another attention layout.
        let local_only = !flag("vit_global") && (!model.config.contains_key("vit_local") || flag("vit_local"));
        if sketch && !local_only {
            return Err(Error::invalid(
                "sketch model with vit_global or without vit_local: only local ViT features (vit_local=True, vit_global=False, as the official sketch model) are supported",
            ));
        }
        Ok(OccupancyConfig {
            image_size,
            base_channels: model.config_usize("base_channels")?,
            attention_resolutions,
            // Official default when absent; a present value was checked by model_config.
            num_heads: if model.config.contains_key("num_heads") { model.config_usize("num_heads")? } else { 4 },
            text: flag("use_text_condition"),
            sketch,
            // The ViT width is in the cross-attention's key projection.
            sketch_dim: model
                .tensors
                .get("mid_cross_attn.k.weight")
                .map_or(OFFICIAL_SKETCH_DIM, |(s, _)| s.get(1).copied().unwrap_or(0)),
        })
    }
}

/// Hyper-parameters of the SDF U-Net.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SdfUnetConfig {
    pub base_channels: usize,
    /// Learned sinusoidal frequencies of the time embedding (16 official).
    pub time_freqs: usize,
}

impl SdfUnetConfig {
    /// The official SDF model: base 32.
    pub const OFFICIAL: SdfUnetConfig = SdfUnetConfig { base_channels: 32, time_freqs: 16 };

    /// Channels per level, [b, b, 2b, 4b, 8b, 8b].
    pub fn channels(&self) -> [usize; LEVELS + 1] {
        let b = self.base_channels;
        [b, b, 2 * b, 4 * b, 8 * b, 8 * b]
    }

    /// Width of the time embedding, 4b.
    pub fn emb_dim(&self) -> usize {
        4 * self.base_channels
    }

    /// The architecture of an SDF model file: its config's base_channels, the time
    /// embedding's frequencies from its tensor.
    pub fn from_model(model: &ModelFile) -> Result<Self> {
        let base = model.config_usize("base_channels")?;
        let freqs = model.tensors.get("time_pos_emb.weights").map_or(16, |t| t.0.first().copied().unwrap_or(16));
        Ok(SdfUnetConfig { base_channels: base, time_freqs: freqs })
    }
}
