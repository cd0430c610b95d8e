//! Benchmark (c): a full sample with the bundled default model (chair, seed 0, 50 + 20 steps,
//! guidance 1): las-vk's `generate` (wall time per stage, best of N after a warm-up that
//! compiles the pipelines) against PyTorch's sampler on the same weights
//! (`tools/bench/full_sample.py`, torch threads = cores) with the ratio. `--no-reference`
//! skips PyTorch; `--steps N --sdf-steps M` change the step counts.

use std::time::Instant;

use lasvk_engine::{Error, Result};
use lasvk_graph::pipeline::{generate, Models, Request, Timings};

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
    let runs = std::env::var("LASVK_BENCH_RUNS").ok().and_then(|v| v.parse().ok()).unwrap_or(3);
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    println!("device: {} ({}), driver {}", info.name, info.kind.name(), info.driver_info);
    let files = lasvk_graph::bundled::models().map_err(Error::Invalid)?;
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
    let reference_ms = if reference {
        let (s, m) = (steps.to_string(), sdf_steps.to_string());
        lasvk_benches::python_reference_ms(
            "tools/bench/full_sample.py",
            &["--steps", &s, "--sdf-steps", &m, "--category", "chair"],
            "torch numpy safetensors ocnn==2.3.3",
        )
    } else {
        None
    };
    if let Some(rm) = reference_ms {
        println!("PyTorch / las-vk (wall time): {:.2}x", rm / ms);
    }
    lasvk_benches::write_summary(&[lasvk_benches::SummaryRow {
        name: format!("full_sample_bundled_chair_{steps}_{sdf_steps}"),
        las_vk_ms: ms,
        reference_ms,
        device: info.name.clone(),
        gflops: None,
    }]);
    drop(models);
    ctx.shutdown()
}
