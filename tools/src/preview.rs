//! Preview images: meshes rendered by the engine's rasteriser, contact sheets, PNG files
//! (written through a temporary file, then renamed).

use std::path::Path;

use lasvk_engine::Context;
use lasvk_graph::mesh::Mesh;
use lasvk_graph::render::{render, Image, MeshView, RenderOptions};

use crate::error::{CliError, Result};

/// Renders one mesh.
pub fn render_mesh(ctx: &Context, mesh: &Mesh, opts: &RenderOptions) -> Result<Image> {
    let view = MeshView { positions: &mesh.positions, normals: &mesh.normals, indices: &mesh.indices };
    Ok(render(ctx, &view, opts)?)
}

/// Tiles equally sized images row by row, `columns` wide, with a `gap`-pixel white border.
pub fn contact_sheet(images: &[Image], columns: usize, gap: u32) -> Image {
    let (w, h) = images.first().map_or((1, 1), |i| (i.width, i.height));
    let columns = columns.clamp(1, images.len().max(1));
    let rows = images.len().div_ceil(columns).max(1);
    let width = columns as u32 * (w + gap) + gap;
    let height = rows as u32 * (h + gap) + gap;
    let mut rgba = vec![255u8; (width * height * 4) as usize];
    for (k, img) in images.iter().enumerate() {
        let (x0, y0) = (gap + (k % columns) as u32 * (w + gap), gap + (k / columns) as u32 * (h + gap));
        for y in 0..img.height.min(h) {
            let src = &img.rgba[(y * img.width * 4) as usize..][..(img.width.min(w) * 4) as usize];
            let at = (((y0 + y) * width + x0) * 4) as usize;
            rgba[at..at + src.len()].copy_from_slice(src);
        }
    }
    Image { width, height, rgba }
}

/// Columns of a roughly square sheet of `n` images.
pub fn sheet_columns(n: usize) -> usize {
    (n as f64).sqrt().ceil().max(1.0) as usize
}

/// Writes a PNG (encoded in memory, then written through a temporary file).
pub fn write_png(img: &Image, path: &Path) -> Result<()> {
    let buf = image::RgbaImage::from_raw(img.width, img.height, img.rgba.clone())
        .ok_or_else(|| format!("{}: image buffer has the wrong size", path.display()))?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    buf.write_to(&mut bytes, image::ImageFormat::Png)
        .map_err(|source| CliError::Image { path: path.to_path_buf(), source })?;
    Ok(crate::output::write_atomic(path, bytes.get_ref())?)
}
