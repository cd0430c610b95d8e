//! A sketch (or two stitched halves) made into the sketch model's condition: the ViT's patch
//! features of the preprocessed image, the white image's for guidance, and the camera.

use std::path::Path;

use lasvk_engine::Context;

use super::error::SketchError;
use super::preprocess::{self, SketchImage, SIZE};
use super::view::SketchView;
use crate::error::Result;
use crate::pipeline::{Models, SketchRequest};
use crate::vit::{VitForward, VitWeights};

/// Patches per side of the ViT grid the sketch models attend to.
pub const GRID: usize = 16;

/// Which halves of the patch grid the second sketch of a mix gives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Rows 8-15 (the bottom half) from the second sketch.
    TopBottom,
    /// Columns 8-15 (the right half) from the second sketch.
    LeftRight,
}

/// One sketch: a PNG or JPEG file, or pixels already decoded (`preprocess::from_pixels`).
#[derive(Clone, Copy)]
pub enum SketchInput<'a> {
    File(&'a Path),
    Image(&'a SketchImage),
}

/// The sketch images of a condition: one, or two with the halves each gives.
pub enum SketchImages<'a> {
    One(SketchInput<'a>),
    Mix(SketchInput<'a>, SketchInput<'a>, Split),
}

/// Where the sketch model's ViT comes from.
#[derive(Clone, Copy, Debug)]
pub enum VitSource<'a> {
    /// A ViT file (any layout `VitWeights::open` reads).
    File(&'a Path),
    /// The bytes of such a file in memory (the bundled sketch model's ViT), named for errors.
    Bytes(&'a [u8], &'a Path),
}

impl VitSource<'_> {
    pub fn name(&self) -> &Path {
        match self {
            VitSource::File(p) | VitSource::Bytes(_, p) => p,
        }
    }

    pub fn open(&self, ctx: &Context, heads: Option<usize>) -> Result<VitWeights> {
        match *self {
            VitSource::File(p) => VitWeights::open(ctx, p, heads),
            VitSource::Bytes(b, name) => VitWeights::open_bytes(ctx, b, name, heads),
        }
    }
}

/// Runs the ViT on the sketch(es) and a white image; returns the request and the
/// preprocessing warnings.
pub fn sketch_request(
    ctx: &Context,
    models: &Models,
    vit: VitSource<'_>,
    vit_heads: Option<usize>,
    images: SketchImages<'_>,
    view: SketchView,
    kernel_size: f32,
) -> Result<(SketchRequest, Vec<String>)> {
    if !models.occupancy.config.sketch {
        return Err(SketchError::NotSketchModel.into());
    }
    let w = vit.open(ctx, vit_heads)?;
    sketch_request_with(ctx, models, &w, vit.name(), images, view, kernel_size)
}

/// `sketch_request` with a ViT already on the device (`vit_name` labels errors).
pub fn sketch_request_with(
    ctx: &Context,
    models: &Models,
    w: &VitWeights,
    vit_name: &Path,
    images: SketchImages<'_>,
    view: SketchView,
    kernel_size: f32,
) -> Result<(SketchRequest, Vec<String>)> {
    if !models.occupancy.config.sketch {
        return Err(SketchError::NotSketchModel.into());
    }
    let (cfg, want) = (w.config, models.occupancy.config.sketch_dim);
    let vit = vit_name.to_path_buf();
    if cfg.tokens() != 1 + GRID * GRID || cfg.image_size != SIZE {
        return Err(SketchError::VitGrid { vit, tokens: cfg.tokens() }.into());
    }
    if cfg.width != want {
        return Err(SketchError::VitWidth { vit, width: cfg.width, want }.into());
    }
    let fwd = VitForward::record(ctx, w, 1)?;
    let mut warnings = Vec::new();
    let mut features = |image: Option<SketchInput<'_>>| -> Result<Vec<f32>> {
        let x = match image {
            Some(SketchInput::File(path)) => {
                let (x, w) = preprocess::preprocess(path)?;
                warnings.extend(w);
                x
            }
            Some(SketchInput::Image(img)) => {
                warnings.extend(img.warnings.iter().cloned());
                preprocess::normalize(&preprocess::resize_and_crop(img))
            }
            None => preprocess::normalize(&vec![255u8; SIZE * SIZE * 3]),
        };
        let out = fwd.run(ctx, &x)?;
        // The class token is dropped: the local sketch model attends to the patches only.
        Ok(out[cfg.width..].to_vec())
    };
    let cond = match images {
        SketchImages::One(p) => features(Some(p))?,
        SketchImages::Mix(a, b, split) => {
            let (mut fa, fb) = (features(Some(a))?, features(Some(b))?);
            let c = cfg.width;
            for p in 0..GRID * GRID {
                let second = match split {
                    Split::TopBottom => p / GRID >= GRID / 2,
                    Split::LeftRight => p % GRID >= GRID / 2,
                };
                if second {
                    fa[p * c..(p + 1) * c].copy_from_slice(&fb[p * c..(p + 1) * c]);
                }
            }
            fa
        }
    };
    let white = features(None)?;
    let request =
        SketchRequest { features: cond, white, projection: view.projection(models.elevation_zero), kernel_size };
    Ok((request, warnings))
}
