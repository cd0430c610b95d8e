//! `las-vk eval`: the paper's metrics between generated shapes and references: COV, MMD and
//! 1-NNA with Chamfer distance on surface points, per category, plus nearest-reference
//! category accuracy. Table on stdout, JSON on request.

mod chamfer;
mod metrics;
mod shapes;

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use lasvk_graph::conditioning::CATEGORIES;
use serde::Serialize;

use chamfer::chamfer;
use metrics::{nearest, set_metrics, Distances, SetMetrics};
use shapes::Shape;

use crate::args::Split;
use crate::error::Result;

#[derive(Args)]
pub struct EvalArgs {
    /// Generated shapes: a folder of meshes (`<category>_*.glb`, or `<category>/` sub-folders),
    /// or a procedural dataset folder (then --generated-split is used; for baselines).
    generated: PathBuf,
    /// Reference shapes: a procedural dataset folder (its --reference-split) or a mesh folder.
    reference: PathBuf,
    /// Split of a dataset folder given as the generated set.
    #[arg(long, value_enum, default_value_t = Split::Train)]
    generated_split: Split,
    /// Split of a dataset folder given as the reference set.
    #[arg(long, value_enum, default_value_t = Split::Heldout)]
    reference_split: Split,
    /// At most this many generated shapes per category (first in name order).
    #[arg(long)]
    max_generated: Option<usize>,
    /// At most this many reference shapes per category.
    #[arg(long)]
    max_reference: Option<usize>,
    /// Surface points per shape.
    #[arg(long, default_value_t = 2048, value_parser = crate::bounds::count(1, crate::bounds::MAX_POINTS))]
    points: usize,
    /// Seed of the surface sampling.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Also write the results as JSON to this file (through a temporary file).
    #[arg(short, long, value_name = "FILE.json")]
    out: Option<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long, value_parser = crate::bounds::count(1, crate::bounds::MAX_THREADS))]
    threads: Option<usize>,
}

fn bar(len: usize, what: &str) -> ProgressBar {
    let style = ProgressStyle::with_template("{prefix:>12} [{bar:30}] {pos}/{len} {elapsed} (eta {eta})")
        .unwrap()
        .progress_chars("=> ");
    crate::ui::bar(len as u64, style).with_prefix(what.to_string())
}

/// Runs `f(i)` for i in 0..n on `threads` workers, in order of results.
fn parallel<T: Send>(n: usize, threads: usize, pb: &ProgressBar, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<T>> = (0..n).map(|_| None).collect();
    let chunks: Vec<Vec<(usize, T)>> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads.max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            break mine;
                        }
                        mine.push((i, f(i)));
                        pb.inc(1);
                    }
                })
            })
            .collect();
        workers.into_iter().map(|w| w.join().expect("eval worker")).collect()
    });
    for (i, v) in chunks.into_iter().flatten() {
        out[i] = Some(v);
    }
    out.into_iter().map(|v| v.expect("every item computed")).collect()
}

fn load(sources: &[shapes::Source], points: usize, seed: u64, threads: usize, what: &str) -> Result<Vec<Shape>> {
    let pb = bar(sources.len(), what);
    let shapes = parallel(sources.len(), threads, &pb, |i| sources[i].load(points, seed.wrapping_add(i as u64)));
    pb.finish();
    shapes.into_iter().collect()
}

/// Per-category results.
struct CategoryResult {
    generated: usize,
    reference: usize,
    metrics: SetMetrics,
    accuracy: f64,
    confusion: BTreeMap<String, usize>,
}

pub fn run(a: &EvalArgs) -> Result<()> {
    if a.points == 0 {
        return Err("--points must be at least 1".into());
    }
    if a.max_generated == Some(0) || a.max_reference == Some(0) {
        return Err("--max-generated / --max-reference must be at least 1".into());
    }
    let threads = a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).max(1);
    let gen_src = shapes::list(&a.generated, a.generated_split.name(), a.max_generated)?;
    let ref_src = shapes::list(&a.reference, a.reference_split.name(), a.max_reference)?;
    let gen = load(&gen_src, a.points, a.seed, threads, "generated")?;
    let refs = load(&ref_src, a.points, a.seed.wrapping_add(1 << 32), threads, "reference")?;
    for g in &gen {
        if !refs.iter().any(|r| r.category == g.category) {
            return Err(format!("{}: no reference shapes of category `{}`", g.name, g.category).into());
        }
    }
    let by_cat = |set: &[Shape], c: &str| -> Vec<usize> { (0..set.len()).filter(|&i| set[i].category == c).collect() };
    let cats: Vec<&str> = CATEGORIES.iter().copied().filter(|c| gen.iter().any(|g| g.category == *c)).collect();
    // Every distance needed: generated x all references, and within each category's sets.
    let within: usize = cats
        .iter()
        .map(|c| {
            let (g, r) = (by_cat(&gen, c).len(), by_cat(&refs, c).len());
            g * (g - 1) / 2 + r * (r - 1) / 2
        })
        .sum();
    let pb = bar(gen.len() * refs.len() + within, "chamfer");
    let gen_ref: Vec<Vec<f32>> = parallel(gen.len(), threads, &pb, |i| {
        let row = refs.iter().map(|r| chamfer(&gen[i].cloud, &r.cloud)).collect();
        pb.inc(refs.len() as u64 - 1);
        row
    });
    let square = |set: &[Shape], idx: &[usize]| -> Vec<Vec<f32>> {
        let n = idx.len();
        let upper = parallel(n, threads, &pb, |i| {
            let row: Vec<f32> = (i + 1..n).map(|k| chamfer(&set[idx[i]].cloud, &set[idx[k]].cloud)).collect();
            pb.inc(row.len().saturating_sub(1) as u64);
            row
        });
        let mut m = vec![vec![0f32; n]; n];
        for (i, row) in upper.iter().enumerate() {
            for (off, &d) in row.iter().enumerate() {
                m[i][i + 1 + off] = d;
                m[i + 1 + off][i] = d;
            }
        }
        m
    };
    let nearest_all = nearest(&gen_ref);
    let mut results = BTreeMap::new();
    for &c in &cats {
        let (gi, ri) = (by_cat(&gen, c), by_cat(&refs, c));
        let gr: Vec<Vec<f32>> = gi.iter().map(|&i| ri.iter().map(|&j| gen_ref[i][j]).collect()).collect();
        let (gg, rr) = (square(&gen, &gi), square(&refs, &ri));
        let metrics = set_metrics(&Distances { gen_ref: &gr, gen_gen: &gg, ref_ref: &rr });
        let mut confusion = BTreeMap::new();
        for &i in &gi {
            *confusion.entry(refs[nearest_all[i]].category.clone()).or_insert(0) += 1;
        }
        let accuracy = confusion.get(c).copied().unwrap_or(0) as f64 / gi.len() as f64;
        results.insert(
            c.to_string(),
            CategoryResult { generated: gi.len(), reference: ri.len(), metrics, accuracy, confusion },
        );
    }
    pb.finish();
    print!("{}", table(&results, a.points));
    if let Some(path) = &a.out {
        crate::output::write_atomic(path, json(&results, a)?.as_bytes())?;
        crate::say!("{}: results as JSON", path.display());
    }
    Ok(())
}

fn mean(results: &BTreeMap<String, CategoryResult>, f: impl Fn(&CategoryResult) -> f64) -> f64 {
    results.values().map(f).sum::<f64>() / results.len() as f64
}

fn table(results: &BTreeMap<String, CategoryResult>, points: usize) -> String {
    let mut s = format!(
        "Chamfer distance on {points} points per shape (squared L2, both directions summed), shapes normalised to the unit sphere\n{:<10} {:>5} {:>5} {:>12} {:>8} {:>8} {:>10}\n",
        "category", "gen", "ref", "MMD-CD x1e3", "COV-CD", "1-NNA", "category"
    );
    let row = |s: &mut String, name: &str, g: String, r: String, m: SetMetrics, acc: f64| {
        let _ = writeln!(
            s,
            "{name:<10} {g:>5} {r:>5} {:>12.3} {:>7.1}% {:>7.1}% {:>9.1}%",
            m.mmd * 1e3,
            m.cov * 100.0,
            m.nna * 100.0,
            acc * 100.0
        );
    };
    for (c, r) in results {
        row(&mut s, c, r.generated.to_string(), r.reference.to_string(), r.metrics, r.accuracy);
    }
    let m = SetMetrics {
        mmd: mean(results, |r| r.metrics.mmd),
        cov: mean(results, |r| r.metrics.cov),
        nna: mean(results, |r| r.metrics.nna),
    };
    row(&mut s, "mean", String::new(), String::new(), m, mean(results, |r| r.accuracy));
    s
}

/// A metric for JSON: non-finite (an empty set) as null.
fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

#[derive(Serialize)]
struct MetricsJson {
    mmd_cd: Option<f64>,
    cov_cd: Option<f64>,
    nna_cd: Option<f64>,
    category_accuracy: Option<f64>,
}

impl MetricsJson {
    fn new(m: SetMetrics, accuracy: f64) -> Self {
        MetricsJson {
            mmd_cd: finite(m.mmd),
            cov_cd: finite(m.cov),
            nna_cd: finite(m.nna),
            category_accuracy: finite(accuracy),
        }
    }
}

#[derive(Serialize)]
struct CategoryJson<'a> {
    generated: usize,
    reference: usize,
    #[serde(flatten)]
    metrics: MetricsJson,
    nearest_reference_categories: &'a BTreeMap<String, usize>,
}

#[derive(Serialize)]
struct EvalJson<'a> {
    generated: String,
    reference: String,
    points: usize,
    distance: &'static str,
    categories: BTreeMap<&'a str, CategoryJson<'a>>,
    mean: MetricsJson,
}

fn json(results: &BTreeMap<String, CategoryResult>, a: &EvalArgs) -> Result<String> {
    let m = SetMetrics {
        mmd: mean(results, |r| r.metrics.mmd),
        cov: mean(results, |r| r.metrics.cov),
        nna: mean(results, |r| r.metrics.nna),
    };
    let doc = EvalJson {
        generated: a.generated.display().to_string(),
        reference: a.reference.display().to_string(),
        points: a.points,
        distance: "chamfer: squared L2, mean nearest distance both ways, summed; unit-sphere normalisation",
        categories: results
            .iter()
            .map(|(c, r)| {
                let j = CategoryJson {
                    generated: r.generated,
                    reference: r.reference,
                    metrics: MetricsJson::new(r.metrics, r.accuracy),
                    nearest_reference_categories: &r.confusion,
                };
                (c.as_str(), j)
            })
            .collect(),
        mean: MetricsJson::new(m, mean(results, |r| r.accuracy)),
    };
    Ok(serde_json::to_string_pretty(&doc)? + "\n")
}
