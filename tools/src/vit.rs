//! `las-vk convert-vit` (OpenCLIP / Hugging Face CLIP / timm checkpoints -> a las-vk ViT
//! file) and `las-vk vit-features` (a sketch, or the white image, through the ViT on the GPU).

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::sketch::preprocess::{self, SIZE};
use lasvk_graph::vit::{VitConfig, VitError, VitForward, VitWeights};
use lasvk_graph::vit_convert::{self, VitLayout};

use crate::error::Result;

#[derive(Args, Debug)]
pub struct ConvertVitArgs {
    /// The ViT checkpoint: safetensors or a torch.save file (.bin / .pt), in timm, OpenCLIP
    /// (`open_clip_pytorch_model.bin`; the text tower is ignored) or Hugging Face CLIP layout.
    pub input: PathBuf,
    /// Output file (timm names, safetensors; written through a temporary file).
    #[arg(short, long, value_name = "VIT.safetensors")]
    pub out: PathBuf,
    /// Stored weights: f32, or f16 (1.3 GB instead of 2.5 GB for ViT-H; computed in f32).
    #[arg(long, value_enum, default_value_t = crate::args::PrecisionArg::F32)]
    pub precision: crate::args::PrecisionArg,
    /// Attention heads (not recorded in the checkpoints; default: width / 80, the CLIP towers').
    #[arg(long, value_parser = crate::bounds::count(1, crate::bounds::MAX_HEADS))]
    pub vit_heads: Option<usize>,
}

#[derive(Args, Debug)]
pub struct VitFeaturesArgs {
    /// A ViT file (any layout `convert-vit` reads).
    #[arg(long, value_name = "VIT")]
    pub vit: PathBuf,
    /// The sketch (PNG or JPEG), preprocessed as the official code does; omit with --white.
    pub sketch: Option<PathBuf>,
    /// Encode an all-white image instead (the guidance "none" feature).
    #[arg(long, conflicts_with = "sketch")]
    pub white: bool,
    /// Output .npy: (tokens, width) float32 (row 0 the class token).
    #[arg(short, long, value_name = "FEATURES.npy")]
    pub out: PathBuf,
    /// Attention heads, as for convert-vit.
    #[arg(long, value_parser = crate::bounds::count(1, crate::bounds::MAX_HEADS))]
    pub vit_heads: Option<usize>,
}

pub fn convert(a: &ConvertVitArgs) -> Result<()> {
    let t0 = Instant::now();
    let (tensors, _) = vit_convert::read(&a.input)?;
    let layout = VitLayout::detect(&tensors).map_or("unknown", VitLayout::name);
    let in_input = |e: VitError| e.in_file(&a.input);
    let timm = vit_convert::to_timm(tensors).map_err(in_input)?;
    let cfg = vit_convert::infer_config(&timm, a.vit_heads, None).map_err(in_input)?;
    cfg.check_tensors(timm.iter().map(|(k, (s, _))| (k.as_str(), s.as_slice()))).map_err(in_input)?;
    let source =
        a.input.file_name().map_or_else(|| a.input.display().to_string(), |n| n.to_string_lossy().into_owned());
    vit_convert::write(&a.out, &timm, &cfg, &source, a.precision.is_half())?;
    let params: usize = timm.values().map(|(s, _)| s.iter().product::<usize>()).sum();
    crate::say!(
        "{}: ViT from the {layout} layout, {} tensors, {:.1} M parameters ({}); {}x{} px, patch {}, width {}, depth {}, {} heads, MLP {}, {}",
        a.out.display(),
        timm.len(),
        params as f64 / 1e6,
        a.precision.name(),
        cfg.image_size,
        cfg.image_size,
        cfg.patch,
        cfg.width,
        cfg.depth,
        cfg.heads,
        cfg.mlp,
        if cfg.pre_norm { "norm_pre (CLIP)" } else { "patch bias" }
    );
    crate::say!("converted in {:.1} s", t0.elapsed().as_secs_f64());
    Ok(())
}

/// The ViT input of a sketch file, or of a white image.
fn input(sketch: Option<&Path>) -> lasvk_graph::Result<Vec<f32>> {
    match sketch {
        Some(path) => {
            let (x, warnings) = preprocess::preprocess(path)?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            Ok(x)
        }
        None => Ok(preprocess::normalize(&vec![255u8; SIZE * SIZE * 3])),
    }
}

pub fn features(config: &EngineConfig, a: &VitFeaturesArgs) -> Result<()> {
    if a.sketch.is_none() && !a.white {
        return Err("give a sketch image or --white".into());
    }
    let x = input(a.sketch.as_deref())?;
    let ctx = Context::new(config)?;
    let (cfg, out, load_s, run_s) = encode(&ctx, a, &x)?;
    lasvk_graph::npy::write_f32(&a.out, &[cfg.tokens(), cfg.width], &out)?;
    crate::say!(
        "{}: ({}, {}) features; weights loaded in {load_s:.1} s, forward {run_s:.2} s",
        a.out.display(),
        cfg.tokens(),
        cfg.width
    );
    crate::finish(ctx)
}

/// The ViT's features of the input `x`, with the seconds loading and running took.
fn encode(ctx: &Context, a: &VitFeaturesArgs, x: &[f32]) -> lasvk_graph::Result<(VitConfig, Vec<f32>, f64, f64)> {
    let t0 = Instant::now();
    let w = VitWeights::open(ctx, &a.vit, a.vit_heads)?;
    let cfg = w.config;
    if cfg.image_size != SIZE {
        return Err(lasvk_graph::Error::invalid(format!(
            "{}: the ViT takes {1}x{1} px images; sketches are preprocessed to {SIZE}",
            a.vit.display(),
            cfg.image_size
        )));
    }
    let fwd = VitForward::record(ctx, &w, 1)?;
    let load_s = t0.elapsed().as_secs_f64();
    let t0 = Instant::now();
    let out = fwd.run(ctx, x)?;
    let run_s = t0.elapsed().as_secs_f64();
    Ok((cfg, out, load_s, run_s))
}
