//! `las-vk forward`: one denoiser forward on .npy inputs (debugging and parity checks).

use std::collections::HashMap;
use std::path::PathBuf;

use clap::Args;
use lasvk_engine::sparse::{CoarseCells, SparseStructure};
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::conditioning::text_feature;
use lasvk_graph::model_file::{ModelFile, Stage};
use lasvk_graph::npy;
use lasvk_graph::occupancy_unet::{OccupancyForward, OccupancyWeights, TEXT_DIM};
use lasvk_graph::sdf_unet::{SdfUnetForward, SdfUnetWeights, LEVELS};
use lasvk_graph::weights::Precision;

#[derive(Args)]
pub struct ForwardArgs {
    /// The model file (occupancy or SDF; its metadata says which).
    #[arg(long)]
    model: PathBuf,
    /// Input x_t: (B, 1, R, R, R) for occupancy, (N, 1) for SDF, float32.
    #[arg(long)]
    x: PathBuf,
    /// Occupancy: the self-conditioning input, shaped like x (default zeros).
    #[arg(long)]
    self_cond: Option<PathBuf>,
    /// The log-SNR time input: one number for every sample, or a .npy of shape (B,).
    #[arg(long, allow_hyphen_values = true)]
    log_snr: String,
    /// Occupancy, text models: the category whose shipped feature conditions every sample.
    #[arg(long, conflicts_with = "text_feature")]
    category: Option<String>,
    /// Occupancy, text models: text features (768,) or (B, 768).
    #[arg(long)]
    text_feature: Option<PathBuf>,
    /// SDF: leaf coordinates (N, 4) int rows (batch, x, y, z).
    #[arg(long)]
    coords: Option<PathBuf>,
    /// Output .npy (same shape as x).
    #[arg(long)]
    out: PathBuf,
}

fn log_snr(text: &str, batch: usize) -> Result<Vec<f32>, String> {
    if let Ok(v) = text.parse::<f32>() {
        if !v.is_finite() {
            return Err(format!("--log-snr {text}: must be a finite number"));
        }
        return Ok(vec![v; batch]);
    }
    let (shape, v) = npy::read(std::path::Path::new(text))?.into_floats(&format!("--log-snr {text}"))?;
    if shape != [batch] {
        return Err(format!("--log-snr {text}: shape {shape:?}, expected ({batch},)"));
    }
    Ok(v)
}

pub fn run(config: &EngineConfig, a: &ForwardArgs) -> Result<(), String> {
    let model = ModelFile::open(&a.model).map_err(|e| e.to_string())?;
    let (xs, x) = npy::read(&a.x)?.into_floats(&format!("--x {}", a.x.display()))?;
    let ctx = Context::new(config).map_err(|e| e.to_string())?;
    let result = match model.stage {
        Stage::Occupancy => occupancy(&ctx, &model, a, &xs, &x),
        Stage::Sdf => sdf(&ctx, &model, a, &xs, &x),
    };
    let (shape, y) = result?;
    npy::write_f32(&a.out, &shape, &y)?;
    println!("{}: {:?} float32", a.out.display(), shape);
    ctx.shutdown().map_err(|e| e.to_string())
}

fn occupancy(
    ctx: &Context,
    model: &ModelFile,
    a: &ForwardArgs,
    xs: &[usize],
    x: &[f32],
) -> Result<(Vec<usize>, Vec<f32>), String> {
    let w = OccupancyWeights::from_model(ctx, model, Precision::F32).map_err(|e| e.to_string())?;
    let r = w.config.image_size;
    let [b, 1, d, h, wd] = xs[..] else {
        return Err(format!("--x {}: shape {xs:?}, expected (B, 1, {r}, {r}, {r})", a.x.display()));
    };
    if [d, h, wd] != [r, r, r] || b == 0 {
        return Err(format!("--x {}: shape {xs:?}, expected (B, 1, {r}, {r}, {r})", a.x.display()));
    }
    let sc = match &a.self_cond {
        Some(p) => {
            let (s, v) = npy::read(p)?.into_floats(&format!("--self-cond {}", p.display()))?;
            if s != xs {
                return Err(format!("--self-cond {}: shape {s:?}, expected {xs:?}", p.display()));
            }
            v
        }
        None => vec![0.0; x.len()],
    };
    let text = match (w.config.text, &a.category, &a.text_feature) {
        (false, None, None) => None,
        (false, _, _) => return Err("this occupancy model is unconditional: no --category or --text-feature".into()),
        (true, Some(c), None) => Some(text_feature(c)?.repeat(b)),
        (true, None, Some(p)) => {
            let (s, v) = npy::read(p)?.into_floats(&format!("--text-feature {}", p.display()))?;
            match s[..] {
                [TEXT_DIM] => Some(v.repeat(b)),
                [bb, TEXT_DIM] if bb == b => Some(v),
                _ => return Err(format!("--text-feature {}: shape {s:?}, expected (768,) or ({b}, 768)", p.display())),
            }
        }
        (true, _, _) => {
            return Err("this occupancy model is text-conditioned: give --category or --text-feature".into())
        }
    };
    let ls = log_snr(&a.log_snr, b)?;
    let f = OccupancyForward::record(ctx, &w, b).map_err(|e| e.to_string())?;
    let y = f.run(ctx, x, &sc, &ls, text.as_deref()).map_err(|e| e.to_string())?;
    Ok((xs.to_vec(), y))
}

fn sdf(
    ctx: &Context,
    model: &ModelFile,
    a: &ForwardArgs,
    xs: &[usize],
    x: &[f32],
) -> Result<(Vec<usize>, Vec<f32>), String> {
    let w = SdfUnetWeights::from_model(ctx, model, Precision::F32).map_err(|e| e.to_string())?;
    let r0 = model.config_usize("base_size").map_err(|e| e.to_string())?;
    let res = 2 * r0 as i64;
    let path = a.coords.as_ref().ok_or("an SDF model needs --coords (N, 4) leaf rows")?;
    let c = npy::read(path)?;
    let (cs, ints) =
        (c.shape.clone(), c.ints.ok_or_else(|| format!("--coords {}: must be an integer array", path.display()))?);
    let [n, 4] = cs[..] else { return Err(format!("--coords {}: shape {cs:?}, expected (N, 4)", path.display())) };
    if xs != [n, 1] {
        return Err(format!("--x {}: shape {xs:?}, expected ({n}, 1)", a.x.display()));
    }
    let mut leaves = Vec::with_capacity(n);
    let mut seen = HashMap::with_capacity(n);
    for (i, row) in ints.chunks_exact(4).enumerate() {
        if row[0] < 0 || row[0] > 1023 || row[1..].iter().any(|&v| v < 0 || v >= res) {
            return Err(format!("--coords row {i} {row:?}: outside batch 0..1024 or grid 0..{res}"));
        }
        let leaf = [row[0] as u32, row[1] as u32, row[2] as u32, row[3] as u32];
        if seen.insert(leaf, i).is_some() {
            return Err(format!("--coords row {i} {row:?}: duplicate leaf"));
        }
        leaves.push(leaf);
    }
    let batch = leaves.iter().map(|l| l[0] as usize).max().unwrap_or(0) + 1;
    let cells: Vec<[u32; 4]> = leaves.iter().map(|l| [l[0], l[1] >> 1, l[2] >> 1, l[3] >> 1]).collect();
    let cells = CoarseCells::sorted(r0, batch, cells).map_err(|e| e.to_string())?;
    let s = SparseStructure::from_cells(ctx, &cells, LEVELS).map_err(|e| e.to_string())?;
    let rows: Vec<[u32; 4]> = ctx
        .read_u32(&s.levels[0].coords)
        .map_err(|e| e.to_string())?
        .chunks_exact(4)
        .map(|c| [c[0], c[1], c[2], c[3]])
        .collect();
    if rows.len() != n || rows.iter().any(|r| !seen.contains_key(r)) {
        return Err(format!(
            "--coords: the {n} leaves are not a union of complete 2x2x2 blocks after ocnn's boundary clipping (their cells have {} leaves)",
            rows.len()
        ));
    }
    let x_rows: Vec<f32> = rows.iter().map(|r| x[seen[r]]).collect();
    let ls = log_snr(&a.log_snr, batch)?;
    let f = SdfUnetForward::record(ctx, &w, &s).map_err(|e| e.to_string())?;
    let y_rows = f.run(ctx, &x_rows, &ls).map_err(|e| e.to_string())?;
    let mut y = vec![0f32; n];
    for (r, v) in rows.iter().zip(y_rows) {
        y[seen[r]] = v;
    }
    Ok((vec![n, 1], y))
}
