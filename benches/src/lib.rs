//! Shared benchmark helpers: context creation from the environment (benchmarks are
//! executables, so they parse it here and pass a config down), best-of-N GPU timing, and the
//! JSON summary in `target/perf/`.

use std::process::Command;

use std::collections::BTreeMap;

use lasvk_engine::sparse::CoarseCells;
use lasvk_engine::tuning::{TuneMode, TuningConfig};
use lasvk_engine::{CommandGraph, Context, DeviceSelector, EngineConfig, Result};
use lasvk_graph::occupancy_unet::{OccupancyConfig, OccupancyWeights};
use lasvk_graph::weights::Precision;

pub use lasvk_engine::config::env_var;

/// A benchmark's `main`: runs it and turns an error into one line and exit status 1.
pub fn main_with(run: fn() -> Result<()>) {
    if let Err(e) = run() {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

/// Context for a benchmark: `LAS_VK_DEVICE` picks the device; validation off (it costs time).
pub fn context() -> Context {
    let device = env_var("DEVICE").map(|s| s.parse::<DeviceSelector>().unwrap());
    // `LAS_VK_BENCH_TUNING=FILE`: tune every new (op, shape, precision) at its first use and
    // keep the choices in FILE (reused by later runs), as `las-vk tune` does for a request.
    let tuning = match env_var("BENCH_TUNING") {
        Some(path) => TuningConfig { mode: Some(TuneMode::Tune), path: Some(path.into()) },
        None => TuningConfig::default(),
    };
    let config = EngineConfig { validation: false, device, pipeline_cache: None, tuning };
    match Context::new(&config) {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}

/// Warms the graph up (CPU drivers compile pipelines at the first dispatch), then
/// `runs` times; returns the smallest total GPU time in ms (sum over its dispatches).
pub fn best_gpu_ms(graph: &CommandGraph, runs: usize) -> Result<f64> {
    // Two warm-up runs: the first compiles, the second touches every page of the buffers.
    graph.run()?;
    graph.run()?;
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        graph.run()?;
        let ns: f64 = graph.timings()?.iter().map(|t| t.ns).sum();
        best = best.min(ns);
    }
    Ok(best / 1e6)
}

/// A line of `target/perf/summary.json`.
pub struct SummaryRow {
    pub name: String,
    pub las_vk_ms: f64,
    pub reference_ms: Option<f64>,
    pub device: String,
    pub gflops: Option<f64>,
}

/// The repository the benches were built in, or the working directory when a bench binary runs
/// elsewhere (a copied checkout on another machine, with the binaries carried there).
pub fn repo_root() -> std::path::PathBuf {
    let built_in = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    if built_in.join("tools/bench").is_dir() {
        built_in
    } else {
        std::path::PathBuf::from(".")
    }
}

/// Merges rows into `target/perf/summary.json`, a JSON array with one object per line (rows
/// with the same name are replaced; a file that does not parse is started afresh).
pub fn write_summary(rows: &[SummaryRow]) {
    let dir = repo_root().join("target/perf");
    let _ = std::fs::create_dir_all(&dir);
    merge_summary(&dir.join("summary.json"), rows);
}

fn merge_summary(path: &std::path::Path, rows: &[SummaryRow]) {
    use serde_json::{json, Value};
    let mut entries: Vec<Value> =
        std::fs::read_to_string(&path).ok().and_then(|s| serde_json::from_str(&s).ok()).unwrap_or_default();
    // Four decimals, as the numbers are printed.
    let num = |v: Option<f64>| v.filter(|v| v.is_finite()).map(|v| (v * 1e4).round() / 1e4);
    for r in rows {
        entries.retain(|e| e["name"] != r.name.as_str());
        entries.push(json!({
            "name": r.name,
            "las_vk_ms": num(Some(r.las_vk_ms)),
            "reference_ms": num(r.reference_ms),
            "ratio": num(r.reference_ms.map(|rm| rm / r.las_vk_ms)),
            "gflops": num(r.gflops),
            "device": r.device,
        }));
    }
    let lines: Vec<String> = entries.iter().map(Value::to_string).collect();
    let body = format!("[\n  {}\n]\n", lines.join(",\n  "));
    let tmp = path.with_extension("json.tmp");
    if std::fs::write(&tmp, body).is_ok() {
        let _ = std::fs::rename(&tmp, path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_rows_merge_by_name() {
        let dir = std::env::temp_dir().join(format!("lasvk-summary-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        let row = |name: &str, ms: f64, reference: Option<f64>| SummaryRow {
            name: name.into(),
            las_vk_ms: ms,
            reference_ms: reference,
            device: "llvmpipe \"quoted\"".into(),
            gflops: None,
        };
        merge_summary(&path, &[row("a", 1.0, Some(2.0)), row("b \\ c", 3.123456, None)]);
        merge_summary(&path, &[row("a", 4.0, None)]);
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 4, "{text}");
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v[0]["name"], "b \\ c");
        assert_eq!(v[0]["las_vk_ms"], 3.1235);
        assert_eq!(v[0]["reference_ms"], serde_json::Value::Null);
        assert_eq!((v[1]["name"].as_str(), v[1]["las_vk_ms"].as_f64()), (Some("a"), Some(4.0)));
        assert_eq!(v[1]["device"], "llvmpipe \"quoted\"");
        let _ = std::fs::remove_dir_all(&dir);
    }
}

/// Runs a PyTorch reference script (repository-relative) with `--threads <cores> --repeat 3
/// --device <LAS_VK_REFERENCE_DEVICE, default cpu> --json` plus `args`; echoes its summary and
/// returns the `ms_best` of its last JSON line, or None with the reason printed (no python3, no
/// torch: `pip` names the packages to install).
pub fn python_reference_ms(script: &str, args: &[&str], pip: &str) -> Option<f64> {
    let path = repo_root().join(script);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let device = env_var("REFERENCE_DEVICE").unwrap_or_else(|| "cpu".into());
    println!("\nrunning the PyTorch reference {script} (--device {device}, {threads} torch threads)...");
    let out = Command::new("python3")
        .arg(&path)
        .args(["--threads", &threads.to_string(), "--repeat", "3", "--device", &device, "--json"])
        .args(args)
        .output();
    let out = match out {
        Ok(o) if o.status.success() => o,
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            println!("reference skipped: {}", err.lines().last().unwrap_or("failed"));
            println!("(pip install {pip} to compare)");
            return None;
        }
        Err(e) => {
            println!("reference skipped: python3: {e}");
            return None;
        }
    };
    let text = String::from_utf8_lossy(&out.stdout);
    for line in text.lines() {
        if !line.starts_with('{') {
            println!("  {line}");
        }
    }
    let json = text.lines().rev().find(|l| l.starts_with('{'))?;
    let v = serde_json::from_str::<serde_json::Value>(json).ok().and_then(|j| j["ms_best"].as_f64());
    if v.is_none() {
        println!("reference: cannot parse {json}");
    }
    v
}

/// Deterministic small occupancy weights, 1 / sqrt(fan-in) uniform (the timing does not depend
/// on the values).
pub fn random_occupancy_weights(
    ctx: &Context,
    cfg: &OccupancyConfig,
    precision: Precision,
) -> Result<OccupancyWeights> {
    let mut state = 0x1234_5678u32;
    let shapes: BTreeMap<String, Vec<usize>> = cfg.parameters()?.into_iter().collect();
    Ok(OccupancyWeights::load_with(ctx, cfg.clone(), precision, |name| {
        let shape = shapes.get(name)?;
        let n: usize = shape.iter().product();
        let scale = 1.0 / (shape.iter().skip(1).product::<usize>().max(1) as f32).sqrt();
        let v = (0..n)
            .map(|_| {
                state = state.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                ((state >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * scale
            })
            .collect();
        Some((v, shape.clone()))
    })?)
}

/// A generated chair: the bundled occupancy model's chair (seed 0, 50 steps) at 32^3, each
/// occupied cell split into its 8 children, so the official Rb = 64 U-Net sees a real shape.
/// Also written to `target/perf/chair_cells_64.npy` for the ocnn reference.
pub fn chair_cells(ctx: &Context) -> Result<(CoarseCells, std::path::PathBuf)> {
    use lasvk_graph::pipeline::Models;
    use lasvk_graph::sampler::{OccupancySampler, SampleOptions};
    let files = lasvk_graph::bundled::models()?;
    let models = Models::load_occupancy(ctx, &files)?;
    let r = models.occupancy.config.image_size;
    let sampler = OccupancySampler::new(ctx, &models.occupancy, 1, 1.0)?;
    let chair = lasvk_graph::conditioning::text_feature("chair")?;
    let opts = SampleOptions { steps: 50, schedule: models.occ_schedule, seed: 0 };
    sampler.run(ctx, &opts, Some(&chair), None, |_| Ok(()))?;
    let x = sampler.final_x(ctx)?;
    let mut cells = Vec::new();
    for (i, _) in x.iter().enumerate().filter(|(_, &v)| v > 0.0) {
        let (cx, cy, cz) = ((i / (r * r)) as u32, ((i / r) % r) as u32, (i % r) as u32);
        for child in 0..8u32 {
            cells.push([0, 2 * cx + (child >> 2), 2 * cy + ((child >> 1) & 1), 2 * cz + (child & 1)]);
        }
    }
    cells.sort_unstable();
    let dir = repo_root().join("target/perf");
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("chair_cells_64.npy");
    let flat: Vec<i32> = cells.iter().flatten().map(|&v| v as i32).collect();
    lasvk_graph::npy::write_i32(&path, &[cells.len(), 4], &flat).map_err(lasvk_graph::Error::from)?;
    Ok((CoarseCells::new(2 * r, 1, cells)?, path))
}
