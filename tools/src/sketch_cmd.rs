//! `las-vk sketch`: line drawings of meshes like the official training sketches (224 px,
//! 60 degree field of view, camera 2.5 from the origin, white background, flat grey shading,
//! Canny(20, 180) edges widened by a 3x3 dilation, black on white), for test sketches and
//! sketch datasets.

use std::path::{Path, PathBuf};

use clap::Args;
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::mesh::import::read_mesh;
use lasvk_graph::render::{render_with_camera, sketch_camera_block, MeshView, RenderOptions, View};
use lasvk_graph::sketch::edges::sketch_lines;
use lasvk_graph::sketch::view::{SketchView, DEFAULT_ELEVATION};

use crate::error::{CliError, Result};
use crate::output::write_atomic;

/// Side of the official sketches.
const SIZE: u32 = 224;

#[derive(Args)]
pub struct SketchArgs {
    /// The mesh (.glb, .gltf, .obj, .ply), in the data's pose (y up, front +x), not rescaled.
    mesh: PathBuf,
    /// Camera: left, side-left, front, side-right, right (or 0-4; elevation 20), or
    /// AZIMUTH,ELEVATION in degrees (azimuth about +y, 0 = the camera on +z).
    #[arg(long, default_value = "side-left")]
    view: SketchView,
    /// Output PNG (one 8-bit gray channel), or with --dataset a folder.
    #[arg(short, long, value_name = "OUT.png")]
    out: PathBuf,
    /// Write the official training set instead: 5 views x 10 sketches jittered by up to
    /// +-22.5 degrees azimuth and +-5 degrees elevation, `<out>/<view>_<j>.png`, and
    /// `cameras.tsv` with each sketch's angles.
    #[arg(long)]
    dataset: bool,
    /// Seed of the jitter.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Renders the mesh from (azimuth, elevation) and draws its lines: 224 x 224 gray.
pub fn draw(ctx: &Context, mesh: &lasvk_graph::mesh::Mesh, azimuth: f64, elevation: f64) -> Result<Vec<u8>> {
    let block = sketch_camera_block(azimuth as f32, elevation as f32, SIZE);
    // Zero normals: the shader uses each face's own normal (flat shading, as the official renders).
    let flat = vec![[0f32; 3]; mesh.positions.len()];
    let view = MeshView { positions: &mesh.positions, normals: &flat, indices: &mesh.indices };
    let opts = RenderOptions { width: SIZE, height: SIZE, supersample: 1, view: View::Front };
    let image = render_with_camera(ctx, &view, &block, &opts)?;
    let rgb: Vec<u8> = image.rgba.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    Ok(sketch_lines(&rgb, SIZE as usize, SIZE as usize))
}

fn png(gray: &[u8], path: &Path) -> Result<()> {
    let img = image::GrayImage::from_raw(SIZE, SIZE, gray.to_vec()).ok_or("sketch: bad image size")?;
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|source| CliError::Image { path: path.to_path_buf(), source })?;
    Ok(write_atomic(path, &bytes)?)
}

/// A uniform number in [-1, 1) from (seed, i) (splitmix64).
fn jitter(seed: u64, i: u64) -> f64 {
    let mut x = seed.wrapping_add(1).wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(i);
    x ^= x >> 30;
    x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x ^= x >> 27;
    x = x.wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    (x >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
}

pub fn run(config: &EngineConfig, a: &SketchArgs) -> Result<()> {
    let mesh = read_mesh(&a.mesh)?;
    if mesh.indices.is_empty() {
        return Err(CliError::bad_file(&a.mesh, "the mesh has no triangles"));
    }
    let ctx = Context::new(config)?;
    if a.dataset {
        std::fs::create_dir_all(&a.out).map_err(|e| CliError::io(&a.out, e))?;
        let mut cameras = String::from("file\tview\tazimuth\televation\n");
        for view in 0..5 {
            for j in 0..10 {
                let k = (view * 10 + j) as u64;
                let az = 45.0 * view as f64 + 22.5 * jitter(a.seed, 2 * k);
                let el = DEFAULT_ELEVATION + 5.0 * jitter(a.seed, 2 * k + 1);
                let name = format!("{view}_{j}.png");
                png(&draw(&ctx, &mesh, az, el)?, &a.out.join(&name))?;
                cameras.push_str(&format!("{name}\t{view}\t{az:.4}\t{el:.4}\n"));
            }
        }
        write_atomic(&a.out.join("cameras.tsv"), cameras.as_bytes())?;
        crate::say!("{}: 50 sketches (5 views x 10 jittered) and cameras.tsv", a.out.display());
    } else {
        let (az, el) = match a.view {
            SketchView::Predefined(i) => (45.0 * i as f64, DEFAULT_ELEVATION),
            SketchView::Custom { azimuth, elevation } => (azimuth, elevation),
            SketchView::None => return Err("--view none has no camera: give a view to draw from".into()),
        };
        png(&draw(&ctx, &mesh, az, el)?, &a.out)?;
        crate::say!("{}: sketch from {} (azimuth {az}, elevation {el})", a.out.display(), a.view);
    }
    crate::finish(ctx)
}

#[derive(Args)]
pub struct EvalSketchArgs {
    /// The input sketch (PNG or JPEG; preprocessed to 224 x 224 as for the ViT).
    #[arg(long, value_name = "PNG")]
    sketch: PathBuf,
    /// The sketch's view (as `sketch --view`).
    #[arg(long)]
    view: SketchView,
    /// Generated meshes to score against the sketch.
    #[arg(required = true)]
    meshes: Vec<PathBuf>,
    /// Also write the scores as JSON to this file (through a temporary file).
    #[arg(short, long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    /// Also write the masks the IoU compares, as PNGs in DIR: `sketch_mask.png` and
    /// `<mesh stem>_silhouette.png` (black: inside).
    #[arg(long, value_name = "DIR")]
    masks: Option<PathBuf>,
}

fn mask_png(mask: &[bool], path: &Path) -> Result<()> {
    png(&mask.iter().map(|&m| if m { 0 } else { 255 }).collect::<Vec<u8>>(), path)
}

/// Pixels the mesh covers from the sketch camera.
fn silhouette(ctx: &Context, mesh: &lasvk_graph::mesh::Mesh, azimuth: f64, elevation: f64) -> Result<Vec<bool>> {
    let block = sketch_camera_block(azimuth as f32, elevation as f32, SIZE);
    let flat = vec![[0f32; 3]; mesh.positions.len()];
    let view = MeshView { positions: &mesh.positions, normals: &flat, indices: &mesh.indices };
    let opts = RenderOptions { width: SIZE, height: SIZE, supersample: 1, view: View::Front };
    let image = render_with_camera(ctx, &view, &block, &opts)?;
    // The background is pure white; the flat 0.3 grey shading never reaches it.
    Ok(image.rgba.chunks_exact(4).map(|p| p[..3] != [255, 255, 255]).collect())
}

/// One mesh's scores against the sketch.
struct Score {
    mesh: String,
    /// The sketch's shape mask against the mesh's own sketch's shape mask.
    iou: f64,
    /// The sketch's shape mask against the mesh's raw silhouette (thin parts score low: the
    /// sketch's lines are wider than they are).
    silhouette_iou: f64,
    sketch_cd: f64,
}

/// Silhouette IoU and Sketch-CD of each mesh against the sketch.
pub fn eval(config: &EngineConfig, a: &EvalSketchArgs) -> Result<()> {
    use lasvk_graph::sketch::metrics::{chamfer_2d, iou, line_points, shape_mask};
    let (az, el) = match a.view {
        SketchView::Predefined(i) => (45.0 * i as f64, DEFAULT_ELEVATION),
        SketchView::Custom { azimuth, elevation } => (azimuth, elevation),
        SketchView::None => return Err("--view none has no camera: give the sketch's view".into()),
    };
    let img = lasvk_graph::sketch::preprocess::load(&a.sketch).map_err(lasvk_graph::Error::from)?;
    let rgb = lasvk_graph::sketch::preprocess::resize_and_crop(&img);
    let gray: Vec<u8> =
        rgb.chunks_exact(3).map(|p| ((u16::from(p[0]) + u16::from(p[1]) + u16::from(p[2])) / 3) as u8).collect();
    let n = SIZE as usize;
    let mask = shape_mask(&gray, n, n);
    let lines = line_points(&gray, n, n);
    if let Some(dir) = &a.masks {
        std::fs::create_dir_all(dir).map_err(|e| CliError::io(dir, e))?;
        mask_png(&mask, &dir.join("sketch_mask.png"))?;
    }
    let ctx = Context::new(config)?;
    let mut rows = Vec::new();
    println!("{:<48} {:>8} {:>15} {:>10}", "mesh", "IoU", "silhouette IoU", "Sketch-CD");
    for path in &a.meshes {
        let mesh = read_mesh(path)?;
        if mesh.indices.is_empty() {
            return Err(CliError::bad_file(path, "the mesh has no triangles"));
        }
        // The mesh's own sketch, masked the same way: both sides of the IoU then go through the
        // same lines and fill (a held-out shape scores 1 against its own sketch).
        let drawn = draw(&ctx, &mesh, az, el)?;
        let (shape, raw) = (shape_mask(&drawn, n, n), silhouette(&ctx, &mesh, az, el)?);
        if let Some(dir) = &a.masks {
            let stem = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
            mask_png(&shape, &dir.join(format!("{stem}_mask.png")))?;
            mask_png(&raw, &dir.join(format!("{stem}_silhouette.png")))?;
        }
        let row = Score {
            mesh: path.display().to_string(),
            iou: iou(&mask, &shape),
            silhouette_iou: iou(&mask, &raw),
            sketch_cd: chamfer_2d(&lines, &line_points(&drawn, n, n)),
        };
        println!("{:<48} {:>8.3} {:>15.3} {:>10.4}", row.mesh, row.iou, row.silhouette_iou, row.sketch_cd);
        rows.push(row);
    }
    let mean = |f: fn(&Score) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
    let (mi, ms, mc) = (mean(|r| r.iou), mean(|r| r.silhouette_iou), mean(|r| r.sketch_cd));
    println!("{:<48} {mi:>8.3} {ms:>15.3} {mc:>10.4}", format!("mean of {}", rows.len()));
    if let Some(path) = &a.out {
        // serde_json writes a non-finite number as null, so the file is always valid JSON.
        let meshes: Vec<serde_json::Value> = rows
            .iter()
            .map(|r| {
                serde_json::json!({
                    "mesh": r.mesh, "iou": r.iou, "silhouette_iou": r.silhouette_iou, "sketch_cd": r.sketch_cd,
                })
            })
            .collect();
        let doc = serde_json::json!({
            "sketch": a.sketch.display().to_string(),
            "view": a.view.to_string(),
            "mean_iou": mi,
            "mean_silhouette_iou": ms,
            "mean_sketch_cd": mc,
            "meshes": meshes,
        });
        let body = serde_json::to_string_pretty(&doc)? + "\n";
        write_atomic(path, body.as_bytes())?;
    }
    crate::finish(ctx)
}
