//! Small random model files for end-to-end tests of the sketch path (CLI and C ABI): a
//! sketch-conditioned occupancy model and a 224 px ViT with 16 x 16 patches.

use std::path::Path;

use lasvk_graph::model_file::{ModelFile, Stage};
use lasvk_graph::occupancy_unet::OccupancyConfig;
use lasvk_graph::vit::VitConfig;

/// Parameter -> (values, shape).
pub type Weights = std::collections::HashMap<String, (Vec<f32>, Vec<usize>)>;

/// Values of parameter `name` (number `i` in sorted-name order) from the counter-based hash
/// of the fixture scripts (`fill` in make_sketch_unet_fixtures.py): norm gammas 1 + 0.1u,
/// other vectors 0.1u, matrices u / sqrt(fan in).
pub fn hashed_values(seed: u64, i: usize, name: &str, shape: &[usize]) -> Vec<f32> {
    let n: usize = shape.iter().product();
    let u = crate::hash_uniform(seed * 1000 + i as u64, n);
    if shape.len() == 1 && name.ends_with(".weight") {
        u.iter().map(|&x| 1.0 + 0.1 * x).collect()
    } else if shape.len() == 1 {
        u.iter().map(|&x| 0.1 * x).collect()
    } else {
        let fan: usize = shape[1..].iter().product();
        u.iter().map(|&x| (f64::from(x) / (fan as f64).sqrt()) as f32).collect()
    }
}

/// Every parameter of `cfg` with hashed values, and the names in sorted order.
pub fn hashed_occupancy_weights(cfg: &OccupancyConfig, seed: u64) -> (Vec<String>, Weights) {
    let mut params = cfg.parameters().unwrap();
    params.sort();
    let names = params.iter().map(|(n, _)| n.clone()).collect();
    let map = params
        .into_iter()
        .enumerate()
        .map(|(i, (name, shape))| {
            let v = hashed_values(seed, i, &name, &shape);
            (name, (v, shape))
        })
        .collect();
    (names, map)
}

fn values(i: usize, name: &str, shape: &[usize]) -> Vec<f32> {
    hashed_values(17, i, name, shape)
}

/// A small sketch-conditioned occupancy U-Net: R = 32, base 4, no self-attention, 4 heads,
/// ViT width `dim`.
pub fn small_sketch_config(dim: usize) -> OccupancyConfig {
    OccupancyConfig {
        image_size: 32,
        base_channels: 4,
        attention_resolutions: vec![],
        num_heads: 4,
        text: false,
        sketch: true,
        sketch_dim: dim,
    }
}

/// A random sketch-conditioned occupancy model file (`small_sketch_config(dim)`).
pub fn write_sketch_occupancy_model(path: &Path, dim: usize) {
    let cfg = small_sketch_config(dim);
    let tensors = cfg
        .parameters()
        .unwrap()
        .into_iter()
        .enumerate()
        .map(|(i, (name, shape))| {
            let v = values(i, &name, &shape);
            (name, (shape, v))
        })
        .collect();
    let config = [
        ("image_size", "32"),
        ("base_channels", "4"),
        ("with_attention", "false"),
        ("num_heads", "4"),
        ("use_text_condition", "false"),
        ("use_sketch_condition", "true"),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect();
    ModelFile { stage: Stage::Occupancy, config, info: Default::default(), tensors }.write(path, false).unwrap();
}

/// A random 224 px ViT (patch `patch`, width 16, 2 heads, one block) as a las-vk ViT file in
/// timm names; with `openclip`, under OpenCLIP's names instead (for the converter).
pub fn write_vit(path: &Path, patch: usize, openclip: bool) {
    let cfg = VitConfig { image_size: 224, patch, width: 16, depth: 1, heads: 2, mlp: 32, pre_norm: true, eps: 1e-5 };
    let tokens = cfg.tokens();
    let mut t = lasvk_graph::vit_convert::Tensors::new();
    for (i, (name, shape)) in cfg.parameters().into_iter().enumerate() {
        let v = values(i, &name, &shape);
        let (name, shape) = if !openclip {
            (name, shape)
        } else {
            match name.as_str() {
                "cls_token" => ("visual.class_embedding".to_string(), vec![16]),
                "pos_embed" => ("visual.positional_embedding".to_string(), vec![tokens, 16]),
                "patch_embed.proj.weight" => ("visual.conv1.weight".to_string(), shape),
                "norm_pre.weight" | "norm_pre.bias" => (name.replace("norm_pre", "visual.ln_pre"), shape),
                "norm.weight" | "norm.bias" => (name.replace("norm", "visual.ln_post"), shape),
                _ => {
                    let b = name.replace("blocks.0.", "visual.transformer.resblocks.0.");
                    let b = b.replace("norm1", "ln_1").replace("norm2", "ln_2");
                    let b = b
                        .replace("attn.qkv.weight", "attn.in_proj_weight")
                        .replace("attn.qkv.bias", "attn.in_proj_bias");
                    let b = b.replace("attn.proj", "attn.out_proj");
                    (b.replace("mlp.fc1", "mlp.c_fc").replace("mlp.fc2", "mlp.c_proj"), shape)
                }
            }
        };
        t.insert(name, (shape, v));
    }
    lasvk_graph::vit_convert::write(path, &t, &cfg, "test", false).unwrap();
}
