//! `las-vk render`: shaded PNG previews of mesh files, one image or a contact sheet.

use std::path::PathBuf;

use clap::Args;
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::mesh::import::read_mesh;
use lasvk_graph::render::{RenderOptions, View};

use crate::error::Result;
use crate::preview::{contact_sheet, render_mesh, sheet_columns, write_png};

/// Image options shared by `render` and `sample --preview` (the camera is `--camera` for
/// `render`, `--preview-camera` for `sample`; `--view` is always a sketch's camera).
#[derive(Args, Clone)]
pub struct ImageArgs {
    /// Image side in pixels (per shape).
    #[arg(long, default_value_t = 512, value_parser = crate::bounds::count32(1, u64::from(lasvk_graph::render::MAX_SIDE)))]
    pub size: u32,
    /// Antialiasing: samples per pixel along each axis (1-4).
    #[arg(long, default_value_t = 3, value_parser = crate::bounds::count32(1, 4))]
    pub supersample: u32,
}

impl ImageArgs {
    pub fn options(&self, view: View) -> RenderOptions {
        RenderOptions { width: self.size, height: self.size, supersample: self.supersample, view }
    }

    /// Fails, naming both flags and the bound, when the device cannot render this size (its
    /// sample buffers must fit one storage buffer).
    pub fn check_device(&self, ctx: &Context) -> Result<()> {
        let max = lasvk_graph::render::max_side_on(ctx.info(), self.supersample);
        if self.size > max {
            return Err(format!(
                "--size {} with --supersample {}: {} renders at most --size {max} at this supersampling (at --supersample 1: {})",
                self.size,
                self.supersample,
                ctx.info().name,
                lasvk_graph::render::max_side_on(ctx.info(), 1)
            ).into());
        }
        Ok(())
    }
}

#[derive(Args)]
pub struct RenderArgs {
    /// Mesh files (.glb, .gltf, .obj, .ply); several make a contact sheet.
    #[arg(required = true)]
    meshes: Vec<PathBuf>,
    /// Output PNG.
    #[arg(short, long, value_name = "OUT.png")]
    out: PathBuf,
    /// Contact-sheet columns (default: about the square root of the count).
    #[arg(long, value_parser = crate::bounds::count(1, crate::bounds::MAX_COLUMNS))]
    columns: Option<usize>,
    /// Camera: three-quarter, front, back, side, top, or AZIMUTH,ELEVATION in degrees (azimuth
    /// from +x, the front, toward +z).
    #[arg(long, default_value = "three-quarter")]
    camera: View,
    #[command(flatten)]
    image: ImageArgs,
}

pub fn run(config: &EngineConfig, a: &RenderArgs) -> Result<()> {
    if a.out.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase).as_deref() != Some("png") {
        return Err(format!("{}: the output must be a .png file", a.out.display()).into());
    }
    if a.columns == Some(0) {
        return Err("--columns must be at least 1".into());
    }
    let meshes: Vec<_> = a.meshes.iter().map(|p| read_mesh(p)).collect::<Result<_, _>>()?;
    let ctx = Context::new(config)?;
    a.image.check_device(&ctx)?;
    let opts = a.image.options(a.camera);
    let images: Vec<_> = meshes.iter().map(|m| render_mesh(&ctx, m, &opts)).collect::<Result<_, _>>()?;
    let image = if images.len() == 1 {
        images.into_iter().next().unwrap()
    } else {
        contact_sheet(&images, a.columns.unwrap_or_else(|| sheet_columns(meshes.len())), 8)
    };
    write_png(&image, &a.out)?;
    crate::say!(
        "{}: {}x{} ({} mesh{})",
        a.out.display(),
        image.width,
        image.height,
        meshes.len(),
        if meshes.len() == 1 { "" } else { "es" }
    );
    crate::finish(ctx)
}
