//! Shaded mesh previews on the GPU: a compute rasteriser (`glsl/render/raster.comp`: nearest
//! depth, then the triangle id per sample) and a shading pass that averages `supersample`^2
//! samples per pixel (`glsl/render/shade.comp`), recorded through the engine's public API.
//! It lives beside the meshes because its cameras are the project's: the catalogue views and
//! the official sketch renders' camera ([`camera`]). CPU reference: the tests crate's
//! `reference::raster`.

pub mod camera;

pub use camera::{bounding_sphere, camera_block, sketch_camera_block, vertex_normals, View, CAMERA_FLOATS};

use lasvk_engine::kernels::slots;
use lasvk_engine::ops::{grid_stride_groups, spec_u32};
use lasvk_engine::{Context, DType, DeviceInfo, Dispatch, KernelId, Recorder, Result, Tensor};

use crate::ops::invalid;

/// Image size, antialiasing and view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel along each axis (1..=4).
    pub supersample: u32,
    pub view: View,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions { width: 512, height: 512, supersample: 3, view: View::ThreeQuarter }
    }
}

/// An 8-bit RGBA image, rows top to bottom.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
}

/// A triangle mesh to render; vertex normals are computed when `normals` is empty.
#[derive(Clone, Copy, Debug)]
pub struct MeshView<'a> {
    pub positions: &'a [[f32; 3]],
    pub normals: &'a [[f32; 3]],
    pub indices: &'a [[u32; 3]],
}

/// The largest image side accepted.
pub const MAX_SIDE: u32 = 8192;

impl RenderOptions {
    /// Checks the image size and supersampling.
    pub fn check(&self) -> Result<()> {
        if !(1..=MAX_SIDE).contains(&self.width) || !(1..=MAX_SIDE).contains(&self.height) {
            return Err(invalid!(
                "render: image size {}x{} (each side must be 1..={MAX_SIDE})",
                self.width,
                self.height
            ));
        }
        if !(1..=4).contains(&self.supersample) {
            return Err(invalid!("render: supersample {} (use 1..=4)", self.supersample));
        }
        Ok(())
    }
}

/// The largest square side the device can render at `supersample`: the per-sample depth and
/// id buffers (4 bytes a sample) must fit one storage buffer.
pub fn max_side_on(info: &DeviceInfo, supersample: u32) -> u32 {
    let samples_per_side = (f64::from(info.max_storage_buffer_range) / 4.0).sqrt() as u32;
    (samples_per_side / supersample.max(1)).min(MAX_SIDE)
}

/// Fails (naming the bound) when the image's sample buffers exceed the device's limit.
fn check_device_fits(ctx: &Context, opts: &RenderOptions) -> Result<()> {
    let bytes = 4 * u64::from(opts.width * opts.supersample) * u64::from(opts.height * opts.supersample);
    if bytes > u64::from(ctx.info().max_storage_buffer_range) {
        let max = max_side_on(ctx.info(), opts.supersample);
        return Err(invalid!(
            "render: size {}x{} at supersample {} needs {bytes}-byte sample buffers, more than {}'s storage-buffer limit of {} bytes (largest size at supersample {}: {max}; at supersample 1: {})",
            opts.width,
            opts.height,
            opts.supersample,
            ctx.info().name,
            ctx.info().max_storage_buffer_range,
            opts.supersample,
            max_side_on(ctx.info(), 1)
        ));
    }
    Ok(())
}

/// Checks the options and the mesh's indices.
pub fn check(mesh: &MeshView<'_>, opts: &RenderOptions) -> Result<()> {
    opts.check()?;
    if !mesh.normals.is_empty() && mesh.normals.len() != mesh.positions.len() {
        return Err(invalid!("render: {} normals for {} vertices", mesh.normals.len(), mesh.positions.len()));
    }
    let n = mesh.positions.len();
    if let Some((t, _)) = mesh.indices.iter().enumerate().find(|(_, t)| t.iter().any(|&v| v as usize >= n)) {
        return Err(invalid!("render: triangle {t} refers to a vertex beyond the {n} vertices"));
    }
    if let Some(v) = mesh.positions.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
        return Err(invalid!("render: vertex {v} has a non-finite coordinate"));
    }
    Ok(())
}

/// Renders `mesh` framed by its bounding sphere.
pub fn render(ctx: &Context, mesh: &MeshView<'_>, opts: &RenderOptions) -> Result<Image> {
    check(mesh, opts)?;
    let (centre, radius) = bounding_sphere(mesh.positions);
    let block = camera_block(opts.view, centre, radius, opts.width, opts.height);
    render_with_camera(ctx, mesh, &block, opts)
}

/// `render` through an explicit camera block (e.g. `sketch_camera_block`); `opts.view` is
/// ignored. Zero normals shade flat (the face normal).
pub fn render_with_camera(
    ctx: &Context,
    mesh: &MeshView<'_>,
    block: &[f32; CAMERA_FLOATS],
    opts: &RenderOptions,
) -> Result<Image> {
    check(mesh, opts)?;
    check_device_fits(ctx, opts)?;
    let computed;
    let normals = if mesh.normals.is_empty() {
        computed = vertex_normals(mesh.positions, mesh.indices);
        &computed[..]
    } else {
        mesh.normals
    };
    let flat = |v: &[[f32; 3]]| if v.is_empty() { vec![0f32; 3] } else { v.iter().flatten().copied().collect() };
    let indices: Vec<u32> =
        if mesh.indices.is_empty() { vec![0; 3] } else { mesh.indices.iter().flatten().copied().collect() };
    let (ss, w, h) = (opts.supersample, opts.width, opts.height);
    let samples = (w as usize * ss as usize) * (h as usize * ss as usize);
    let camera = ctx.upload(block, &[CAMERA_FLOATS], "render camera")?;
    let positions = ctx.upload(&flat(mesh.positions), &[mesh.positions.len().max(1), 3], "render positions")?;
    let normals = ctx.upload(&flat(normals), &[mesh.positions.len().max(1), 3], "render normals")?;
    let index_tensor = ctx.upload_u32(&indices, &[indices.len()], "render indices")?;
    let depth = ctx.tensor(&[samples], DType::U32, "render depth")?;
    let ids = ctx.tensor(&[samples], DType::U32, "render ids")?;
    let image = ctx.tensor(&[w as usize * h as usize], DType::U32, "render image")?;
    let mut rec = ctx.recorder("render").timestamps(false);
    rec.fill(&depth.view, u32::MAX)?;
    rec.fill(&ids.view, u32::MAX)?;
    if !mesh.indices.is_empty() {
        record_raster(
            &mut rec,
            mesh.indices.len(),
            [&camera, &positions, &index_tensor, &depth, &ids],
            w * ss,
            h * ss,
        )?;
    }
    {
        use slots::shade as s;
        rec.dispatch(
            Dispatch::new(KernelId::Shade)
                .spec(s::WG, 64)
                .spec(s::WIDTH, w)
                .spec(s::HEIGHT, h)
                .spec(s::SS, ss)
                .bind(s::CAMERA, &camera.view)
                .bind(s::POSITIONS, &positions.view)
                .bind(s::NORMALS, &normals.view)
                .bind(s::INDICES, &index_tensor.view)
                .bind(s::IDS, &ids.view)
                .bind(s::IMAGE, &image.view)
                .groups(grid_stride_groups(w as usize * h as usize, 64), 1, 1)
                .label(format!("shade {w}x{h} ss{ss}")),
        )?;
    }
    rec.finish()?.run()?;
    let pixels = ctx.read_u32(&image)?;
    Ok(Image { width: w, height: h, rgba: pixels.iter().flat_map(|p| p.to_le_bytes()).collect() })
}

/// Records the depth and id passes over a `w` x `h` sample grid; `t` = camera, positions,
/// indices, depth and ids (the last two cleared to all ones).
fn record_raster(rec: &mut Recorder, triangles: usize, t: [&Tensor; 5], w: u32, h: u32) -> Result<()> {
    use slots::raster as s;
    for write_ids in [false, true] {
        rec.dispatch(
            Dispatch::new(KernelId::Raster)
                .spec(s::WRITE_IDS, u32::from(write_ids))
                .spec(s::WG, 64)
                .spec(s::TRIANGLES, spec_u32(triangles, "triangles")?)
                .spec(s::WIDTH, w)
                .spec(s::HEIGHT, h)
                .bind(s::CAMERA, &t[0].view)
                .bind(s::POSITIONS, &t[1].view)
                .bind(s::INDICES, &t[2].view)
                .bind(s::DEPTH, &t[3].view)
                .bind(s::IDS, &t[4].view)
                .groups(grid_stride_groups(triangles, 64), 1, 1)
                .label(format!("raster {} {triangles} triangles {w}x{h}", if write_ids { "ids" } else { "depth" }))
                .cost(0, 12 * triangles as u64 + 8 * u64::from(w) * u64::from(h)),
        )?;
    }
    Ok(())
}

/// The ids buffer alone (supersampled size), for tests against the CPU reference.
pub fn render_ids(
    ctx: &Context,
    mesh: &MeshView<'_>,
    block: &[f32; CAMERA_FLOATS],
    w: u32,
    h: u32,
) -> Result<Vec<u32>> {
    let triangles = mesh.indices.len();
    if triangles == 0 {
        return Err(invalid!("render_ids: no triangles"));
    }
    let flat: Vec<f32> = mesh.positions.iter().flatten().copied().collect();
    let indices: Vec<u32> = mesh.indices.iter().flatten().copied().collect();
    let camera = ctx.upload(block, &[CAMERA_FLOATS], "render camera")?;
    let positions = ctx.upload(&flat, &[mesh.positions.len(), 3], "render positions")?;
    let index_tensor = ctx.upload_u32(&indices, &[indices.len()], "render indices")?;
    let depth = ctx.tensor(&[w as usize * h as usize], DType::U32, "render depth")?;
    let ids = ctx.tensor(&[w as usize * h as usize], DType::U32, "render ids")?;
    let mut rec = ctx.recorder("render ids").timestamps(false);
    rec.fill(&depth.view, u32::MAX)?;
    rec.fill(&ids.view, u32::MAX)?;
    record_raster(&mut rec, triangles, [&camera, &positions, &index_tensor, &depth, &ids], w, h)?;
    rec.finish()?.run()?;
    ctx.read_u32(&ids)
}
