//! `las-vk forward`: one denoiser forward on .npy inputs (debugging and parity checks).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use lasvk_engine::sparse::{CoarseCells, SparseStructure};
use lasvk_engine::{CommandGraph, Context, EngineConfig};
use lasvk_graph::conditioning::text_feature;
use lasvk_graph::model_file::{ModelFile, Stage};
use lasvk_graph::npy;
use lasvk_graph::occupancy_unet::{OccupancyConfig, OccupancyForward, OccupancyWeights, SketchSetup, TEXT_DIM};
use lasvk_graph::sdf_unet::{SdfUnetForward, SdfUnetWeights, LEVELS};
use lasvk_graph::weights::Precision;

use crate::error::Result;
use crate::forward_sketch::{SketchCondition, SketchForwardArgs};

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
    #[arg(long, value_enum, conflicts_with = "text_feature")]
    category: Option<crate::args::Category>,
    /// Occupancy, text models: text features (768,) or (B, 768).
    #[arg(long)]
    text_feature: Option<PathBuf>,
    /// SDF: leaf coordinates (N, 4) int rows (batch, x, y, z).
    #[arg(long)]
    coords: Option<PathBuf>,
    /// Output .npy (same shape as x).
    #[arg(short, long)]
    out: PathBuf,
    #[command(flatten)]
    sketch: SketchForwardArgs,
    /// After the forward (whose output is written as usual), run the same graph N more times,
    /// timed: wall time (submit to fence) and GPU time (sum of the dispatches' timestamps).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=10_000))]
    repeat: u32,
    /// Where the timed runs go: {"forward_ms": [...], "gpu_ms": [...]} (needs --repeat).
    #[arg(long, value_name = "FILE.json", requires = "repeat")]
    timing: Option<PathBuf>,
}

/// `--repeat` timed runs of `graph`: wall and GPU milliseconds of each.
fn timed_runs(graph: &CommandGraph, n: u32) -> Result<(Vec<f64>, Vec<f64>)> {
    let (mut wall, mut gpu) = (Vec::new(), Vec::new());
    for _ in 0..n {
        let t0 = Instant::now();
        graph.run()?;
        wall.push(t0.elapsed().as_secs_f64() * 1e3);
        gpu.push(graph.timings()?.iter().map(|t| t.ns).sum::<f64>() / 1e6);
    }
    Ok((wall, gpu))
}

/// The forward's output and, with `--repeat`, its timed runs.
struct Forwarded {
    shape: Vec<usize>,
    values: Vec<f32>,
    runs: (Vec<f64>, Vec<f64>),
}

/// A float .npy input of flag `flag`; non-finite values fail, naming the first.
pub(crate) fn finite_floats(path: &Path, flag: &str) -> Result<(Vec<usize>, Vec<f32>)> {
    let (shape, v) = npy::read(path)?.into_floats(&format!("{flag} {}", path.display()))?;
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(format!("{flag} {}: element {i} is {}, not a finite number", path.display(), v[i]).into());
    }
    Ok((shape, v))
}

fn log_snr(text: &str, batch: usize) -> Result<Vec<f32>> {
    if let Ok(v) = text.parse::<f32>() {
        if !v.is_finite() {
            return Err(format!("--log-snr {text}: not a finite number").into());
        }
        return Ok(vec![v; batch]);
    }
    let (shape, v) = finite_floats(Path::new(text), "--log-snr")?;
    if shape != [batch] {
        return Err(format!("--log-snr {text}: shape {shape:?}, expected ({batch},)").into());
    }
    Ok(v)
}

pub fn run(config: &EngineConfig, a: &ForwardArgs) -> Result<()> {
    let model = ModelFile::open(&a.model)?;
    let (xs, x) = finite_floats(&a.x, "--x")?;
    let ctx = Context::new(config)?;
    let result = match model.stage {
        Stage::Occupancy => occupancy(&ctx, &model, a, &xs, &x),
        Stage::Sdf => sdf(&ctx, &model, a, &xs, &x),
    };
    let Forwarded { shape, values, runs: (wall, gpu) } = result?;
    npy::write_f32(&a.out, &shape, &values)?;
    crate::say!("{}: {:?} float32", a.out.display(), shape);
    if a.repeat > 0 {
        let median = |v: &[f64]| {
            let mut s = v.to_vec();
            s.sort_by(f64::total_cmp);
            s[s.len() / 2]
        };
        crate::say!("{} timed runs: median {:.2} ms wall, {:.2} ms GPU", a.repeat, median(&wall), median(&gpu));
        if let Some(path) = &a.timing {
            let doc = serde_json::json!({ "forward_ms": wall, "gpu_ms": gpu });
            crate::output::write_atomic(path, doc.to_string().as_bytes())?;
            crate::say!("{}: timings", path.display());
        }
    }
    Ok(ctx.shutdown()?)
}

/// The condition of an occupancy forward.
enum Condition {
    None,
    /// (B, 768) text features.
    Text(Vec<f32>),
    Sketch(SketchCondition),
}

/// The condition flags checked against the model's kind: the wrong kind's flags are named.
fn condition(model: &ModelFile, cfg: &OccupancyConfig, a: &ForwardArgs, b: usize) -> Result<Condition> {
    let text_flags = [(a.category.is_some(), "--category"), (a.text_feature.is_some(), "--text-feature")];
    let text_given: Vec<&str> = text_flags.iter().filter_map(|&(on, f)| on.then_some(f)).collect();
    let sketch_given = a.sketch.given();
    let (kind, wrong) = match (cfg.sketch, cfg.text) {
        (true, _) => ("sketch-conditioned (give --sketch-feature and a camera)", text_given),
        (false, true) => ("text-conditioned", sketch_given),
        (false, false) => ("unconditional", [text_given, sketch_given].concat()),
    };
    if !wrong.is_empty() {
        return Err(format!("this occupancy model is {kind}: {} cannot be used", wrong.join(", ")).into());
    }
    if cfg.sketch {
        let elevation_zero = lasvk_graph::pipeline::elevation_zero(model);
        return a.sketch.condition(b, cfg.sketch_dim, elevation_zero).map(Condition::Sketch);
    }
    if !cfg.text {
        return Ok(Condition::None);
    }
    match (&a.category, &a.text_feature) {
        (Some(c), None) => Ok(Condition::Text(text_feature(c.name())?.repeat(b))),
        (None, Some(p)) => {
            let (s, v) = finite_floats(p, "--text-feature")?;
            match s[..] {
                [TEXT_DIM] => Ok(Condition::Text(v.repeat(b))),
                [bb, TEXT_DIM] if bb == b => Ok(Condition::Text(v)),
                _ => Err(format!("--text-feature {}: shape {s:?}, expected (768,) or ({b}, 768)", p.display()).into()),
            }
        }
        _ => Err("this occupancy model is text-conditioned: give --category or --text-feature".into()),
    }
}

fn occupancy(ctx: &Context, model: &ModelFile, a: &ForwardArgs, xs: &[usize], x: &[f32]) -> Result<Forwarded> {
    if a.coords.is_some() {
        return Err("this is an occupancy model: --coords cannot be used (it is for SDF models)".into());
    }
    let cfg = OccupancyConfig::from_model(model)?;
    let r = cfg.image_size;
    let [b, 1, d, h, wd] = xs[..] else {
        return Err(format!("--x {}: shape {xs:?}, expected (B, 1, {r}, {r}, {r})", a.x.display()).into());
    };
    if [d, h, wd] != [r, r, r] || b == 0 {
        return Err(format!("--x {}: shape {xs:?}, expected (B, 1, {r}, {r}, {r})", a.x.display()).into());
    }
    let sc = match &a.self_cond {
        Some(p) => {
            let (s, v) = finite_floats(p, "--self-cond")?;
            if s != xs {
                return Err(format!("--self-cond {}: shape {s:?}, expected {xs:?}", p.display()).into());
            }
            v
        }
        None => vec![0.0; x.len()],
    };
    let cond = condition(model, &cfg, a, b)?;
    let ls = log_snr(&a.log_snr, b)?;
    let w = OccupancyWeights::from_model(ctx, model, Precision::F32)?;
    let setup = match &cond {
        Condition::Sketch(s) => s.setup,
        _ => SketchSetup::default(),
    };
    let f = OccupancyForward::record_with(ctx, &w, b, setup)?;
    let gpu = |e: lasvk_engine::Error| e.to_string();
    if let (Condition::Sketch(s), Some(inputs)) = (&cond, &f.sketch) {
        ctx.write(&inputs.features, &s.features).map_err(gpu)?;
        if let (Some(p), Some(t)) = (&s.projections, &inputs.projection) {
            ctx.write(t, p).map_err(gpu)?;
        }
    }
    ctx.poison(&f.output).map_err(gpu)?;
    let text = match &cond {
        Condition::Text(t) => Some(&t[..]),
        _ => None,
    };
    let y = f.run(ctx, x, &sc, &ls, text)?;
    Ok(Forwarded { shape: xs.to_vec(), values: y, runs: timed_runs(&f.graph, a.repeat)? })
}

fn sdf(ctx: &Context, model: &ModelFile, a: &ForwardArgs, xs: &[usize], x: &[f32]) -> Result<Forwarded> {
    let occupancy_flags = [
        (a.self_cond.is_some(), "--self-cond"),
        (a.category.is_some(), "--category"),
        (a.text_feature.is_some(), "--text-feature"),
    ];
    let extra: Vec<&str> =
        occupancy_flags.iter().filter_map(|&(on, f)| on.then_some(f)).chain(a.sketch.given()).collect();
    if !extra.is_empty() {
        return Err(format!("this is an SDF model: {} cannot be used (occupancy-model flags)", extra.join(", ")).into());
    }
    let w = SdfUnetWeights::from_model(ctx, model, Precision::F32)?;
    let r0 = model.config_usize("base_size")?;
    let res = 2 * r0 as i64;
    let path = a.coords.as_ref().ok_or("an SDF model needs --coords (N, 4) leaf rows")?;
    let c = npy::read(path)?;
    let (cs, ints) =
        (c.shape.clone(), c.ints.ok_or_else(|| format!("--coords {}: must be an integer array", path.display()))?);
    let [n, 4] = cs[..] else {
        return Err(format!("--coords {}: shape {cs:?}, expected (N, 4)", path.display()).into());
    };
    if xs != [n, 1] {
        return Err(format!("--x {}: shape {xs:?}, expected ({n}, 1)", a.x.display()).into());
    }
    let mut leaves = Vec::with_capacity(n);
    let mut seen = HashMap::with_capacity(n);
    for (i, row) in ints.chunks_exact(4).enumerate() {
        if row[0] < 0 || row[0] > 1023 || row[1..].iter().any(|&v| v < 0 || v >= res) {
            return Err(format!("--coords row {i} {row:?}: outside batch 0..1024 or grid 0..{res}").into());
        }
        let leaf = [row[0] as u32, row[1] as u32, row[2] as u32, row[3] as u32];
        if seen.insert(leaf, i).is_some() {
            return Err(format!("--coords row {i} {row:?}: duplicate leaf").into());
        }
        leaves.push(leaf);
    }
    let batch = leaves.iter().map(|l| l[0] as usize).max().unwrap_or(0) + 1;
    let cells: Vec<[u32; 4]> = leaves.iter().map(|l| [l[0], l[1] >> 1, l[2] >> 1, l[3] >> 1]).collect();
    let cells = CoarseCells::sorted(r0, batch, cells)?;
    let s = SparseStructure::from_cells(ctx, &cells, LEVELS)?;
    let rows: Vec<[u32; 4]> =
        ctx.read_u32(&s.levels[0].coords)?.chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    if rows.len() != n || rows.iter().any(|r| !seen.contains_key(r)) {
        return Err(format!(
            "--coords: the {n} leaves are not a union of complete 2x2x2 blocks after ocnn's boundary clipping (their cells have {} leaves)",
            rows.len()
        ).into());
    }
    let x_rows: Vec<f32> = rows.iter().map(|r| x[seen[r]]).collect();
    let ls = log_snr(&a.log_snr, batch)?;
    let f = SdfUnetForward::record(ctx, &w, &s)?;
    let y_rows = f.run(ctx, &x_rows, &ls)?;
    let mut y = vec![0f32; n];
    for (r, v) in rows.iter().zip(y_rows) {
        y[seen[r]] = v;
    }
    Ok(Forwarded { shape: vec![n, 1], values: y, runs: timed_runs(&f.graph, a.repeat)? })
}
