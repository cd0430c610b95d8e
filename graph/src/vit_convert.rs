//! ViT weight layouts (docs/spec-notes.md section 10, the key layouts): OpenCLIP's visual tower
//! and Hugging Face's CLIPVisionModel mapped onto timm's names, which `VitWeights` loads; the
//! CLIP projection head is dropped (LAS does not use it). Also the las-vk ViT file: timm keys
//! in safetensors, with `heads` and `eps` in the metadata, f32 or f16.

use std::collections::BTreeMap;
use std::path::Path;

use crate::error::Result;
use crate::vit::{VitConfig, VitError};

/// Name -> (shape, values).
pub type Tensors = BTreeMap<String, (Vec<usize>, Vec<f32>)>;

/// Where a ViT checkpoint's names come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum VitLayout {
    Timm,
    OpenClip,
    HuggingFace,
}

impl VitLayout {
    /// The layout of a set of parameter names, if it is one of the three.
    pub fn detect(tensors: &Tensors) -> Option<VitLayout> {
        if tensors.contains_key("patch_embed.proj.weight") {
            Some(VitLayout::Timm)
        } else if tensors.contains_key("visual.conv1.weight") {
            Some(VitLayout::OpenClip)
        } else if tensors.contains_key("vision_model.embeddings.patch_embedding.weight") {
            Some(VitLayout::HuggingFace)
        } else {
            None
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            VitLayout::Timm => "timm",
            VitLayout::OpenClip => "OpenCLIP",
            VitLayout::HuggingFace => "Hugging Face CLIP",
        }
    }
}

fn take(src: &mut Tensors, name: &str) -> Result<(Vec<usize>, Vec<f32>), VitError> {
    src.remove(name).ok_or_else(|| VitError::MissingTensor { name: name.to_string() })
}

/// [`take`] of a tensor that must have `rank` dimensions.
fn take_rank(src: &mut Tensors, name: &str, rank: usize) -> Result<(Vec<usize>, Vec<f32>), VitError> {
    let t = take(src, name)?;
    if t.0.len() != rank {
        return Err(VitError::TensorRank { name: name.to_string(), shape: t.0, rank });
    }
    Ok(t)
}

/// Number of transformer blocks: the largest N with `<prefix>N.<probe>` present, plus one.
fn block_count(src: &Tensors, prefix: &str, probe: &str) -> usize {
    src.keys()
        .filter_map(|k| k.strip_prefix(prefix)?.strip_suffix(probe)?.parse::<usize>().ok())
        .max()
        .map_or(0, |n| n + 1)
}

/// The tensors under timm's names (only the vision tower; text towers and heads dropped).
pub fn to_timm(mut src: Tensors) -> Result<Tensors, VitError> {
    let layout = VitLayout::detect(&src).ok_or(VitError::NotVit)?;
    let mut out = Tensors::new();
    let mut put = |name: &str, (shape, v): (Vec<usize>, Vec<f32>)| {
        out.insert(name.to_string(), (shape, v));
    };
    match layout {
        VitLayout::Timm => {
            for (k, v) in src {
                if !k.starts_with("head.") && !k.starts_with("fc_norm.") {
                    put(&k, v);
                }
            }
        }
        VitLayout::OpenClip => {
            let (s, cls) = take_rank(&mut src, "visual.class_embedding", 1)?;
            put("cls_token", (vec![1, 1, s[0]], cls));
            let (s, pos) = take_rank(&mut src, "visual.positional_embedding", 2)?;
            put("pos_embed", (vec![1, s[0], s[1]], pos));
            put("patch_embed.proj.weight", take(&mut src, "visual.conv1.weight")?);
            for (from, to) in [("ln_pre", "norm_pre"), ("ln_post", "norm")] {
                for p in ["weight", "bias"] {
                    put(&format!("{to}.{p}"), take(&mut src, &format!("visual.{from}.{p}"))?);
                }
            }
            for i in 0..block_count(&src, "visual.transformer.resblocks.", ".ln_1.weight") {
                let b = format!("visual.transformer.resblocks.{i}.");
                for (from, to) in [
                    ("ln_1.weight", "norm1.weight"),
                    ("ln_1.bias", "norm1.bias"),
                    ("attn.in_proj_weight", "attn.qkv.weight"),
                    ("attn.in_proj_bias", "attn.qkv.bias"),
                    ("attn.out_proj.weight", "attn.proj.weight"),
                    ("attn.out_proj.bias", "attn.proj.bias"),
                    ("ln_2.weight", "norm2.weight"),
                    ("ln_2.bias", "norm2.bias"),
                    ("mlp.c_fc.weight", "mlp.fc1.weight"),
                    ("mlp.c_fc.bias", "mlp.fc1.bias"),
                    ("mlp.c_proj.weight", "mlp.fc2.weight"),
                    ("mlp.c_proj.bias", "mlp.fc2.bias"),
                ] {
                    put(&format!("blocks.{i}.{to}"), take(&mut src, &format!("{b}{from}"))?);
                }
            }
        }
        VitLayout::HuggingFace => {
            let e = "vision_model.embeddings.";
            let (s, cls) = take_rank(&mut src, &format!("{e}class_embedding"), 1)?;
            put("cls_token", (vec![1, 1, s[0]], cls));
            let (s, pos) = take_rank(&mut src, &format!("{e}position_embedding.weight"), 2)?;
            put("pos_embed", (vec![1, s[0], s[1]], pos));
            put("patch_embed.proj.weight", take(&mut src, &format!("{e}patch_embedding.weight"))?);
            // "pre_layrnorm" is Hugging Face's spelling.
            for (from, to) in [("pre_layrnorm", "norm_pre"), ("post_layernorm", "norm")] {
                for p in ["weight", "bias"] {
                    put(&format!("{to}.{p}"), take(&mut src, &format!("vision_model.{from}.{p}"))?);
                }
            }
            for i in 0..block_count(&src, "vision_model.encoder.layers.", ".layer_norm1.weight") {
                let b = format!("vision_model.encoder.layers.{i}.");
                for p in ["weight", "bias"] {
                    // q, k, v projections concatenated in that order into qkv.
                    let mut rows = 0;
                    let mut cols = Vec::new();
                    let mut values = Vec::new();
                    for part in ["q_proj", "k_proj", "v_proj"] {
                        let rank = if p == "weight" { 2 } else { 1 };
                        let (s, v) = take_rank(&mut src, &format!("{b}self_attn.{part}.{p}"), rank)?;
                        rows += s[0];
                        cols = s[1..].to_vec();
                        values.extend(v);
                    }
                    let mut shape = vec![rows];
                    shape.extend(cols);
                    put(&format!("blocks.{i}.attn.qkv.{p}"), (shape, values));
                }
                for (from, to) in [
                    ("layer_norm1.weight", "norm1.weight"),
                    ("layer_norm1.bias", "norm1.bias"),
                    ("self_attn.out_proj.weight", "attn.proj.weight"),
                    ("self_attn.out_proj.bias", "attn.proj.bias"),
                    ("layer_norm2.weight", "norm2.weight"),
                    ("layer_norm2.bias", "norm2.bias"),
                    ("mlp.fc1.weight", "mlp.fc1.weight"),
                    ("mlp.fc1.bias", "mlp.fc1.bias"),
                    ("mlp.fc2.weight", "mlp.fc2.weight"),
                    ("mlp.fc2.bias", "mlp.fc2.bias"),
                ] {
                    put(&format!("blocks.{i}.{to}"), take(&mut src, &format!("{b}{from}"))?);
                }
            }
        }
    }
    Ok(out)
}

/// The configuration of timm-named tensors; `heads` is not in the shapes (default: width /
/// 80 when that divides, as in the CLIP towers, else width / 64); `eps` defaults to 1e-5 with
/// norm_pre (CLIP) and timm's 1e-6 without.
pub fn infer_config(t: &Tensors, heads: Option<usize>, eps: Option<f32>) -> Result<VitConfig, VitError> {
    let shape =
        |n: &str| t.get(n).map(|(s, _)| s.clone()).ok_or_else(|| VitError::MissingTensor { name: n.to_string() });
    let pe = shape("patch_embed.proj.weight")?;
    let [width, 3, patch, _] = pe[..] else {
        return Err(VitError::PatchShape { shape: pe });
    };
    let pos = shape("pos_embed")?;
    let tokens = pos.get(1).copied().unwrap_or(0);
    let grid = ((tokens.saturating_sub(1)) as f64).sqrt().round() as usize;
    if grid * grid + 1 != tokens {
        return Err(VitError::PositionTokens { tokens });
    }
    let depth = block_count(t, "blocks.", ".norm1.weight");
    let mlp = shape("blocks.0.mlp.fc1.weight")?[0];
    let pre_norm = t.contains_key("norm_pre.weight");
    let heads = heads.unwrap_or(if width.is_multiple_of(80) { width / 80 } else { (width / 64).max(1) });
    let eps = eps.unwrap_or(if pre_norm { 1e-5 } else { 1e-6 });
    Ok(VitConfig { image_size: grid * patch, patch, width, depth, heads, mlp, pre_norm, eps })
}

/// Writes a las-vk ViT file (timm names, `heads` / `eps` / `source` in the metadata) through a
/// temporary file and a rename.
pub fn write(path: &Path, t: &Tensors, cfg: &VitConfig, source: &str, half: bool) -> Result<()> {
    let meta: std::collections::HashMap<String, String> = [
        ("format", "las-vk vit".to_string()),
        ("heads", cfg.heads.to_string()),
        ("eps", cfg.eps.to_string()),
        ("source", source.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    crate::model_file::write_safetensors(path, t, meta, half)
}

/// Reads a ViT checkpoint: safetensors (f32, f16 or bf16; any of the three layouts, with
/// las-vk's metadata if present) or a torch.save file. Returns the tensors under their names
/// in the file and the metadata.
pub fn read(path: &Path) -> Result<(Tensors, BTreeMap<String, String>)> {
    let bytes = lasvk_engine::files::read_limited(path, crate::checkpoint::MAX_CHECKPOINT_BYTES)
        .map_err(|e| VitError::Read(e).in_file(path))?;
    read_bytes(bytes, path)
}

/// [`read`] on the bytes of a file already in memory (`path` names it in errors).
pub fn read_bytes(bytes: Vec<u8>, path: &Path) -> Result<(Tensors, BTreeMap<String, String>)> {
    read_tensors(bytes).map_err(|e| e.in_file(path))
}

fn read_tensors(bytes: Vec<u8>) -> Result<(Tensors, BTreeMap<String, String>), VitError> {
    if bytes.starts_with(b"PK") {
        let ckpt = crate::checkpoint::Checkpoint::from_bytes(bytes).map_err(VitError::Checkpoint)?;
        let t = ckpt.tensors("").map_err(VitError::Checkpoint)?;
        return Ok((t.into_iter().map(|(k, v)| (k, (v.shape, v.values))).collect(), BTreeMap::new()));
    }
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).map_err(VitError::NotSafetensors)?;
    let st = safetensors::SafeTensors::deserialize(&bytes).map_err(VitError::Safetensors)?;
    let mut out = Tensors::new();
    for (name, view) in st.tensors() {
        let d = view.data();
        let values: Vec<f32> = match view.dtype() {
            safetensors::Dtype::F32 => d.chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect(),
            safetensors::Dtype::F16 => {
                d.chunks_exact(2).map(|c| crate::checkpoint::f16_to_f32(u16::from_le_bytes([c[0], c[1]]))).collect()
            }
            safetensors::Dtype::BF16 => {
                d.chunks_exact(2).map(|c| f32::from_bits(u32::from(u16::from_le_bytes([c[0], c[1]])) << 16)).collect()
            }
            other => return Err(VitError::TensorType { name: name.to_string(), dtype: format!("{other:?}") }),
        };
        if let Some(index) = values.iter().position(|v| !v.is_finite()) {
            return Err(VitError::NonFiniteTensor { name: name.to_string(), index });
        }
        out.insert(name.to_string(), (view.shape().to_vec(), values));
    }
    Ok((out, meta.metadata().clone().unwrap_or_default().into_iter().collect()))
}
