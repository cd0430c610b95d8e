//! Benchmark (c): a full sample with the bundled default model (chair, seed 0, 50 + 20 steps,
//! guidance 1): las-vk's `generate` (wall time per stage, best of N after a warm-up that
//! compiles the pipelines) against PyTorch's sampler on the same weights
//! (`tools/bench/full_sample.py`, torch threads = cores) with the ratio. `--no-reference`
//! skips PyTorch; `--steps N --sdf-steps M` change the step counts.
//!
//! `--official`: the official-size workload instead, with random weights (a workload, not a
//! shape): the category occupancy U-Net (R = 64, b = 32, attention at 16^3 and 8^3, text
//! "chair", guidance 1) for N steps, then the SDF U-Net (Rb = 64, b = 32) for M steps on the
//! generated chair's cells split to 64^3 (11,280 cells, 90,240 leaves; random occupancy
//! weights give noise, so the second stage takes real cells); PyTorch runs the same networks
//! (default init) on the same cells: `full_sample.py --official --cells`.

use std::time::Instant;

use lasvk_engine::sparse::SparseStructure;
use lasvk_engine::{Context, Result};
use lasvk_graph::occupancy_unet::OccupancyConfig;
use lasvk_graph::pipeline::{generate, Models, Request, Timings};
use lasvk_graph::sampler::{OccupancySampler, SampleOptions, SdfSampler};
use lasvk_graph::schedule::Schedule;
use lasvk_graph::sdf_unet::{SdfUnetConfig, SdfUnetWeights, LEVELS};
use lasvk_graph::weights::Precision;

fn main() {
    lasvk_benches::main_with(run);
}

fn arg(args: &[String], name: &str, default: usize) -> usize {
    args.iter().position(|a| a == name).and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok()).unwrap_or(default)
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let reference = !args.iter().any(|a| a == "--no-reference");
    let (steps, sdf_steps) = (arg(&args, "--steps", 50), arg(&args, "--sdf-steps", 20));
    let runs = lasvk_benches::env_var("BENCH_RUNS").and_then(|v| v.parse().ok()).unwrap_or(3);
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    println!("device: {} ({}), driver {}", info.name, info.kind.name(), info.driver_info);
    if args.iter().any(|a| a == "--official") {
        return official(ctx, steps, sdf_steps, reference);
    }
    let files = lasvk_graph::bundled::models()?;
    let models = Models::load(&ctx, &files)?;
    let req = Request { category: Some("chair".into()), steps, sdf_steps, ..Request::default() };
    let mut quiet = |_: &str, _: usize, _: usize| Ok(());
    let mut sample = || -> Result<(f64, Timings, usize, usize)> {
        let t0 = Instant::now();
        let (shapes, t) = generate(&ctx, &models, &req, &mut quiet)?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok((ms, t, shapes[0].cells, shapes[0].leaves))
    };
    let (warm_ms, ..) = sample()?;
    println!("warm-up sample (pipeline compiles included): {warm_ms:.0} ms");
    let mut best: Option<(f64, Timings, usize, usize)> = None;
    for _ in 0..runs {
        let s = sample()?;
        if best.as_ref().is_none_or(|b| s.0 < b.0) {
            best = Some(s);
        }
    }
    let (ms, t, cells, leaves) = best.expect("at least one run");
    println!(
        "full sample (bundled model, chair, {steps} + {sdf_steps} steps): {cells} cells, {leaves} leaves; best of {runs}: {ms:.0} ms (occupancy {:.0}, handoff {:.0}, sdf {:.0}, mesh {:.0} ms)",
        t.occupancy_s * 1e3,
        t.handoff_s * 1e3,
        t.sdf_s * 1e3,
        t.mesh_s * 1e3
    );
    let (s, m) = (steps.to_string(), sdf_steps.to_string());
    let args = ["--steps", &s, "--sdf-steps", &m, "--category", "chair"];
    record(format!("full_sample_bundled_chair_{steps}_{sdf_steps}"), ms, &info.name, reference.then_some(&args[..]));
    drop(models);
    ctx.shutdown()
}

/// The official-size random-weight workload (see the module doc); one timed run after a
/// one-step warm-up of each stage (pipeline compiles).
fn official(ctx: Context, steps: usize, sdf_steps: usize, reference: bool) -> Result<()> {
    let info = ctx.info().clone();
    let (cells, cells_path) = lasvk_benches::chair_cells(&ctx)?;
    let cfg = OccupancyConfig::official_category();
    let occ_w = lasvk_benches::random_occupancy_weights(&ctx, &cfg, Precision::F32)?;
    let sampler = OccupancySampler::new(&ctx, &occ_w, 1, 1.0)?;
    let chair = lasvk_graph::conditioning::text_feature("chair")?;
    let opts = |steps| SampleOptions { steps, schedule: Schedule::Linear, seed: 0 };
    sampler.run(&ctx, &opts(1), Some(&chair), None, |_| Ok(()))?;
    let t0 = Instant::now();
    sampler.run(&ctx, &opts(steps), Some(&chair), None, |_| Ok(()))?;
    let occ_ms = t0.elapsed().as_secs_f64() * 1e3;
    drop((sampler, occ_w));

    let t0 = Instant::now();
    let s = SparseStructure::from_cells(&ctx, &cells, LEVELS)?;
    let handoff_ms = t0.elapsed().as_secs_f64() * 1e3;
    let sdf_w = SdfUnetWeights::random(&ctx, SdfUnetConfig { base_channels: 32, time_freqs: 16 }, 7)?;
    let sdf = SdfSampler::new(&ctx, &sdf_w, &s)?;
    sdf.run(&ctx, &opts(1), false, |_| Ok(()))?;
    let t0 = Instant::now();
    sdf.run(&ctx, &opts(sdf_steps), false, |_| Ok(()))?;
    let sdf_ms = t0.elapsed().as_secs_f64() * 1e3;
    let leaves = s.levels[0].count;
    drop((sdf, sdf_w, s));

    let ms = occ_ms + handoff_ms + sdf_ms;
    println!(
        "official-size sample (random weights, chair cells): {steps} + {sdf_steps} steps, {leaves} leaves: {ms:.0} ms (occupancy {occ_ms:.0} = {:.0} per step, handoff {handoff_ms:.0}, sdf {sdf_ms:.0} = {:.0} per step)",
        occ_ms / steps.max(1) as f64,
        sdf_ms / sdf_steps.max(1) as f64
    );
    let (st, m) = (steps.to_string(), sdf_steps.to_string());
    let path = cells_path.to_string_lossy().into_owned();
    let args = ["--official", "--cells", &path, "--steps", &st, "--sdf-steps", &m, "--category", "chair"];
    let name = format!("full_sample_official_random_chair_{steps}_{sdf_steps}");
    record(name, ms, &info.name, reference.then_some(&args[..]));
    ctx.shutdown()
}

/// Runs `tools/bench/full_sample.py` with `reference_args` (None: no reference), prints the
/// ratio and writes the summary row.
fn record(name: String, ms: f64, device: &str, reference_args: Option<&[&str]>) {
    let reference_ms = reference_args.and_then(|args| {
        lasvk_benches::python_reference_ms("tools/bench/full_sample.py", args, "torch numpy safetensors ocnn==2.3.3")
    });
    if let Some(rm) = reference_ms {
        println!("PyTorch / las-vk (wall time): {:.2}x", rm / ms);
    }
    lasvk_benches::write_summary(&[lasvk_benches::SummaryRow {
        name,
        las_vk_ms: ms,
        reference_ms,
        device: device.to_string(),
        gflops: None,
    }]);
}
