//! Benchmark (a): one occupancy denoiser forward at the official category configuration
//! (R = 64, b = 32, attention at 16^3 and 8^3, 4 heads, text), batch 2, random weights: GPU
//! time (best of N, sum of dispatch timestamps), host wall time, GFLOP/s against the measured
//! FMA peak, the kernel families, and PyTorch's forward of the same network on the same CPU
//! (`tools/bench/occupancy_unet.py`, torch threads = cores) with the ratio. `--no-reference`
//! skips PyTorch; `--batch N` changes the batch; `--f16` also times the forward with f16 conv
//! weights (`--precision f16`); `--layers N` lists the N slowest dispatches. `--winograd-ab`
//! also records the forward with the built-in Winograd choices off (direct kernels only) and
//! times the two alternately (`--rounds N`, default 3) before the reference, and prints how far
//! apart their outputs are. `--interleave N` alternates las-vk and PyTorch for N rounds instead
//! of one PyTorch run at the end.

use std::collections::BTreeMap;
use std::time::Instant;

use lasvk_engine::Result;
use lasvk_graph::occupancy_unet::{OccupancyConfig, OccupancyForward};
use lasvk_graph::weights::Precision;

fn main() {
    lasvk_benches::main_with(run);
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let reference = !args.iter().any(|a| a == "--no-reference");
    // The value of a round-count flag, when given and in 1..=20.
    let count = |flag: &str| -> Option<usize> {
        let value = args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1))?;
        value.parse().ok().filter(|n| (1..=20).contains(n))
    };
    let batch: usize = args
        .iter()
        .position(|a| a == "--batch")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(2);
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    let runs = lasvk_benches::env_var("BENCH_RUNS").and_then(|v| v.parse().ok()).unwrap_or(3);
    let peak = lasvk_engine::ops::peak::measure(&ctx)?;
    println!("device: {} ({}), driver {}", info.name, info.kind.name(), info.driver_info);
    println!("measured FMA peak {:.1} GFLOP/s, copy {:.1} GB/s", peak.fma_gflops, peak.bandwidth_gbs);
    let cfg = OccupancyConfig::official_category();
    let weights = lasvk_benches::random_occupancy_weights(&ctx, &cfg, Precision::F32)?;
    let fwd = OccupancyForward::record(&ctx, &weights, batch)?;
    let r = cfg.image_size;
    ctx.write(&fwd.x, &vec![0.1; batch * r * r * r])?;
    ctx.write(&fwd.self_cond, &vec![-0.2; batch * r * r * r])?;
    ctx.write(&fwd.log_snr, &vec![1.5; batch])?;
    if let Some(t) = &fwd.text {
        ctx.write(t, &vec![0.01; batch * 768])?;
    }
    if args.iter().any(|a| a == "--winograd-ab") {
        let rounds = count("--rounds").unwrap_or(3);
        lasvk_engine::ops::conv3d_tune::set_winograd_builtin(false);
        let direct_w = lasvk_benches::random_occupancy_weights(&ctx, &cfg, Precision::F32)?;
        let direct = OccupancyForward::record(&ctx, &direct_w, batch)?;
        lasvk_engine::ops::conv3d_tune::set_winograd_builtin(true);
        ctx.write(&direct.x, &vec![0.1; batch * r * r * r])?;
        ctx.write(&direct.self_cond, &vec![-0.2; batch * r * r * r])?;
        ctx.write(&direct.log_snr, &vec![1.5; batch])?;
        if let Some(t) = &direct.text {
            ctx.write(t, &vec![0.01; batch * 768])?;
        }
        for round in 0..rounds {
            let d = lasvk_benches::best_gpu_ms(&direct.graph, runs)?;
            let w = lasvk_benches::best_gpu_ms(&fwd.graph, runs)?;
            println!(
                "winograd A/B round {round}: direct kernels {d:.1} ms, built-in Winograd choices {w:.1} ms ({:.3}x)",
                w / d
            );
        }
        // The two weight sets hold the same (seeded) values, so the forwards must agree.
        let (a, b) = (ctx.read(&direct.output)?, ctx.read(&fwd.output)?);
        let max_ref = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let max_diff = a.iter().zip(&b).fold(0.0f32, |m, (x, y)| m.max((x - y).abs()));
        println!("winograd A/B: max |Winograd - direct| / max |direct| = {:.2e}", max_diff / max_ref);
        drop((direct, direct_w));
    }
    let gpu_ms = lasvk_benches::best_gpu_ms(&fwd.graph, runs)?;
    let t0 = Instant::now();
    fwd.graph.run()?;
    let wall_ms = t0.elapsed().as_secs_f64() * 1e3;
    let timings = fwd.graph.timings()?;
    let flops: u64 = timings.iter().map(|t| t.flops).sum();
    let gflops = flops as f64 / (gpu_ms * 1e6);
    println!(
        "occupancy U-Net forward R={r} b={} batch {batch}: {} dispatches, {:.1} GFLOP, best GPU {gpu_ms:.1} ms, wall {wall_ms:.1} ms, {gflops:.1} GFLOP/s = {:.1}% of FMA peak",
        cfg.base_channels,
        timings.len(),
        flops as f64 / 1e9,
        100.0 * gflops / peak.fma_gflops
    );
    let mut fam: BTreeMap<&str, (usize, f64, u64)> = BTreeMap::new();
    for t in &timings {
        let src = t.kernel.info().source;
        let e = fam.entry(src).or_default();
        e.0 += 1;
        e.1 += t.ns / 1e6;
        e.2 += t.flops;
    }
    let total: f64 = fam.values().map(|v| v.1).sum();
    println!("\n{:<34} {:>6} {:>10} {:>7} {:>9} {:>6}", "kernel", "calls", "ms", "%", "GFLOP/s", "%FMA");
    for (k, (calls, ms, fl)) in &fam {
        let rate = *fl as f64 / (ms * 1e6);
        println!(
            "{k:<34} {calls:>6} {ms:>10.2} {:>6.1}% {rate:>9.2} {:>5.1}%",
            100.0 * ms / total,
            100.0 * rate / peak.fma_gflops
        );
    }
    if let Some(n) =
        args.iter().position(|a| a == "--layers").and_then(|i| args.get(i + 1)).and_then(|v| v.parse::<usize>().ok())
    {
        let mut slow: Vec<_> = timings.iter().collect();
        slow.sort_by(|a, b| b.ns.total_cmp(&a.ns));
        println!("\n{:<48} {:<22} {:>9} {:>8} {:>9}", "dispatch", "kernel", "ms", "GFLOP", "GFLOP/s");
        for t in slow.iter().take(n) {
            println!(
                "{:<48} {:<22} {:>9.2} {:>8.2} {:>9.2}",
                t.label,
                t.kernel.info().source,
                t.ns / 1e6,
                t.flops as f64 / 1e9,
                t.flops as f64 / t.ns
            );
        }
    }
    if args.iter().any(|a| a == "--f16") {
        let w16 = lasvk_benches::random_occupancy_weights(&ctx, &cfg, Precision::F16)?;
        let f16 = OccupancyForward::record(&ctx, &w16, batch)?;
        ctx.write(&f16.x, &vec![0.1; batch * r * r * r])?;
        ctx.write(&f16.self_cond, &vec![-0.2; batch * r * r * r])?;
        ctx.write(&f16.log_snr, &vec![1.5; batch])?;
        if let Some(t) = &f16.text {
            ctx.write(t, &vec![0.01; batch * 768])?;
        }
        let gpu16 = lasvk_benches::best_gpu_ms(&f16.graph, runs)?;
        let gpu32 = lasvk_benches::best_gpu_ms(&fwd.graph, runs)?;
        println!("f16 conv weights: best GPU {gpu16:.1} ms against f32 {gpu32:.1} ms (measured again after f16)");
        drop((f16, w16));
    }
    // `--interleave N`: N rounds of las-vk (best of the runs) then PyTorch (a fresh process,
    // best of 3), so that both see the same stretch of a machine whose speed drifts; the
    // per-round ratios and their median.
    let interleave = count("--interleave").unwrap_or(0);
    let mut ratios = Vec::new();
    for round in 0..interleave {
        let ms = lasvk_benches::best_gpu_ms(&fwd.graph, runs)?;
        let b = batch.to_string();
        let Some(rm) =
            lasvk_benches::python_reference_ms("tools/bench/occupancy_unet.py", &["--batch", &b], "torch numpy")
        else {
            break;
        };
        println!(
            "interleaved round {round}: las-vk {ms:.1} ms GPU, PyTorch {rm:.1} ms: PyTorch / las-vk {:.2}x",
            rm / ms
        );
        ratios.push(rm / ms);
    }
    if !ratios.is_empty() {
        ratios.sort_by(f64::total_cmp);
        println!("interleaved: median PyTorch / las-vk {:.2}x over {} rounds", ratios[ratios.len() / 2], ratios.len());
    }
    let reference_ms = if reference && interleave == 0 {
        let b = batch.to_string();
        lasvk_benches::python_reference_ms("tools/bench/occupancy_unet.py", &["--batch", &b], "torch numpy")
    } else {
        None
    };
    if let Some(rm) = reference_ms {
        println!("PyTorch / las-vk (GPU time): {:.2}x; against las-vk wall time: {:.2}x", rm / gpu_ms, rm / wall_ms);
    }
    lasvk_benches::write_summary(&[lasvk_benches::SummaryRow {
        name: format!("occupancy_forward_r64_b32_batch{batch}"),
        las_vk_ms: gpu_ms,
        reference_ms,
        device: info.name.clone(),
        gflops: Some(gflops),
    }]);
    drop((fwd, weights));
    ctx.shutdown()
}
