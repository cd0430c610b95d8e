//! `sample --sketch` / `--mix`: a sketch (or two stitched halves) through the ViT into the
//! sketch model's condition, with its camera (`--view`) and the white-image feature for
//! guidance.

use std::path::PathBuf;

use clap::Args;
use lasvk_engine::Context;
use lasvk_graph::pipeline::{Models, SketchRequest};
use lasvk_graph::sketch::condition::{sketch_request, SketchImages, SketchInput, Split, VitSource};
use lasvk_graph::sketch::view::SketchView;

use crate::error::{CliError, Result};

#[derive(Args, Clone, Default)]
pub struct SketchArgs {
    /// Sketch image (PNG or JPEG) for sketch-conditioned models.
    #[arg(long, value_name = "PNG", conflicts_with = "category")]
    sketch: Option<PathBuf>,
    /// The sketch's view: left, side-left, front, side-right, right (or 0-4), none
    /// (view-agnostic attention), or AZIMUTH,ELEVATION in degrees.
    #[arg(long)]
    view: Option<SketchView>,
    /// Stitch two sketches' patch features: top:A.png,bottom:B.png or left:A.png,right:B.png
    /// (instead of --sketch).
    #[arg(long, value_name = "SPEC", conflicts_with_all = ["sketch", "category"])]
    mix: Option<String>,
    /// The ViT file the sketch model was trained with (`las-vk convert-vit` output); needed
    /// with --model, not with the bundled sketch model (which carries its own).
    #[arg(long, value_name = "VIT")]
    vit: Option<PathBuf>,
    /// ViT attention heads (default: the file's, else width / 80; as `convert-vit --vit-heads`).
    #[arg(long, value_parser = crate::bounds::count(1, crate::bounds::MAX_HEADS))]
    vit_heads: Option<usize>,
    /// The view mask's radius in ViT patches (the official default).
    #[arg(long, default_value_t = 4.0)]
    kernel_size: f32,
}

/// `--mix`'s halves, checked when the command runs (so the error is the command's one line).
fn parse_mix(spec: &str) -> Result<(Split, PathBuf, PathBuf)> {
    let parts: Vec<(&str, &str)> = spec.split(',').filter_map(|p| p.split_once(':')).collect();
    let find = |k: &str| parts.iter().find(|(n, _)| n.trim() == k).map(|(_, p)| PathBuf::from(p.trim()));
    match (find("top"), find("bottom"), find("left"), find("right")) {
        (Some(a), Some(b), None, None) if parts.len() == 2 => Ok((Split::TopBottom, a, b)),
        (None, None, Some(a), Some(b)) if parts.len() == 2 => Ok((Split::LeftRight, a, b)),
        _ => Err(CliError::usage(format!("--mix `{spec}`: give top:A.png,bottom:B.png or left:A.png,right:B.png"))),
    }
}

impl SketchArgs {
    /// Whether a sketch condition is asked for (--sketch or --mix).
    pub fn given(&self) -> bool {
        self.sketch.is_some() || self.mix.is_some()
    }

    /// The `--vit` file, if given.
    pub fn vit_file(&self) -> Option<&std::path::Path> {
        self.vit.as_deref()
    }

    /// The sketch condition as the settings record states it, or None without one.
    pub fn record(&self) -> Option<crate::sample::record::SketchRecord> {
        self.given().then(|| crate::sample::record::SketchRecord {
            file: self.sketch.as_ref().map(|p| p.display().to_string()),
            mix: self.mix.clone(),
            view: self.view.map(|v| v.to_string()),
            kernel_size: self.kernel_size,
            vit_heads: self.vit_heads,
        })
    }

    /// The output name stem: `sketch_<file stem>` (or `mix_...`).
    pub fn name(&self) -> Option<String> {
        let stem = |p: &PathBuf| p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        if let Some(p) = &self.sketch {
            return Some(format!("sketch_{}", stem(p)));
        }
        let (_, a, b) = parse_mix(self.mix.as_deref()?).ok()?;
        Some(format!("mix_{}_{}", stem(&a), stem(&b)))
    }
}

/// The sketch condition of `a`, or None when no sketch is given. `bundled`: the models are
/// the bundled sketch model, whose ViT is bundled too.
pub fn request(ctx: &Context, a: &SketchArgs, models: &Models, bundled: bool) -> Result<Option<SketchRequest>> {
    let mix = a.mix.as_deref().map(parse_mix).transpose()?;
    let images = match (&a.sketch, &mix) {
        (None, None) => {
            if a.view.is_some() || a.vit.is_some() {
                return Err("--view and --vit need --sketch or --mix".into());
            }
            return Ok(None);
        }
        (Some(p), None) => SketchImages::One(SketchInput::File(p)),
        (_, Some((split, x, y))) => SketchImages::Mix(SketchInput::File(x), SketchInput::File(y), *split),
    };
    let view = a
        .view
        .ok_or("give the sketch's --view (left, side-left, front, side-right, right, none or AZIMUTH,ELEVATION)")?;
    let vit = match (&a.vit, bundled) {
        (Some(path), false) => VitSource::File(path),
        (None, true) => lasvk_graph::bundled::sketch_vit(),
        (Some(_), true) => return Err("--vit needs --model: the bundled sketch model comes with its own ViT".into()),
        (None, false) => {
            return Err(
                "--vit is needed with --model: the ViT the sketch model was trained with (`las-vk convert-vit`)".into(),
            )
        }
    };
    let min = lasvk_graph::ops::view_mask::MIN_KERNEL_SIZE;
    if !(a.kernel_size.is_finite() && a.kernel_size > min) {
        return Err(CliError::usage(format!(
            "--kernel-size {}: must be a number above {min} (at or below it a voxel can see no patch)",
            a.kernel_size
        )));
    }
    let (request, warnings) = sketch_request(ctx, models, vit, a.vit_heads, images, view, a.kernel_size)?;
    for w in warnings {
        eprintln!("warning: {w}");
    }
    Ok(Some(request))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mix_specs() {
        assert_eq!(parse_mix("top:a.png,bottom:b.png").unwrap(), (Split::TopBottom, "a.png".into(), "b.png".into()));
        assert_eq!(parse_mix("right: b.png, left: a.png").unwrap(), (Split::LeftRight, "a.png".into(), "b.png".into()));
        assert!(parse_mix("top:a.png,left:b.png").unwrap_err().to_string().contains("top:A.png"));
        assert!(parse_mix("top:a.png").is_err());
    }
}
