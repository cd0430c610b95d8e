//! SGEMM GFLOP/s (GPU timestamps) for 1024^3 and for the implicit-GEMM shapes of the official
//! 64^3 occupancy U-Net's 3x3x3 convolutions (M = output voxels, N = C_out, K = 27 * C_in),
//! next to the device's measured FMA peak. `--sweep` times every tiling candidate at 1024^3.

use lasvk_engine::ops::gemm::{gemm, GemmKernel};
use lasvk_engine::{Context, DType, Result};

/// (label, M, N, K): official R = 64, b = 32 U-Net (channels 32, 64, 128, 256, 256).
const UNET_SHAPES: &[(&str, usize, usize, usize)] = &[
    ("input_emb 64^3 2->32", 262_144, 32, 54),
    ("level0 64^3 32->32", 262_144, 32, 864),
    ("down0 ->32^3 32->32", 32_768, 32, 864),
    ("level1 32^3 32->64", 32_768, 64, 864),
    ("level1 32^3 64->64", 32_768, 64, 1_728),
    ("level2 16^3 64->128", 4_096, 128, 1_728),
    ("level2 16^3 128->128", 4_096, 128, 3_456),
    ("level3 8^3 128->256", 512, 256, 3_456),
    ("level3 8^3 256->256", 512, 256, 6_912),
    ("level4 4^3 256->256", 64, 256, 6_912),
    ("up 64^3 64->32", 262_144, 32, 1_728),
];

fn time_gemm(ctx: &Context, m: usize, n: usize, k: usize, kernel: GemmKernel, runs: usize) -> Result<f64> {
    let a = ctx.tensor(&[m, k], DType::F32, "A")?;
    let b = ctx.tensor(&[k, n], DType::F32, "B")?;
    let bias = ctx.tensor(&[n], DType::F32, "bias")?;
    let c = ctx.tensor(&[m, n], DType::F32, "C")?;
    let mut init = ctx.recorder("init");
    for t in [&a, &b, &bias] {
        init.fill(&t.view, 0x3c23_d70a)?; // 0.01
    }
    init.finish()?.run()?;
    let mut rec = ctx.recorder("gemm bench");
    gemm(&mut rec, &a, &b, Some(&bias), &c, kernel)?;
    let graph = rec.finish()?;
    lasvk_benches::best_gpu_ms(&graph, runs)
}

fn main() {
    lasvk_benches::main_with(run);
}

fn run() -> Result<()> {
    let sweep = std::env::args().any(|a| a == "--sweep");
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    let cpu = info.kind == lasvk_engine::DeviceKind::Cpu;
    let peak = lasvk_engine::ops::peak::fma(&ctx, if cpu { 300.0 } else { 20.0 })?;
    let chosen = GemmKernel::for_device(&info);
    println!("device: {} ({}), driver {}", info.name, info.kind.name(), info.driver_info);
    println!("measured FMA peak: {peak:.1} GFLOP/s (best of 3 runs; GEMM % below is against it)");
    println!("chosen variant: {}", chosen.describe());
    let runs = if cpu { 5 } else { 20 };
    let mut rows = Vec::new();

    let mut candidates = vec![chosen];
    if sweep {
        for (tm, tn) in [(4, 8), (8, 8), (4, 16)] {
            candidates.push(GemmKernel::RegTile { wg: 64, tm, tn });
        }
        let sg = info.subgroup_size;
        for (wg, tm, tj) in
            [(8, 8, 1), (8, 16, 1), (8, 8, 2), (8, 16, 2), (8, 16, 3), (8, 16, 4), (8, 32, 2), (16, 16, 2), (4, 16, 2)]
        {
            candidates.push(GemmKernel::Subgroup { wg: wg * sg, tm, tj });
        }
        for (tm, tn) in [(4, 4), (8, 8)] {
            candidates.push(GemmKernel::Tiled { wg_x: 16, wg_y: 16, tm, tn, bk: 16 });
        }
    }
    println!("\n{:<44} {:>10} {:>10} {:>8}", "1024^3 variant", "ms", "GFLOP/s", "% peak");
    for &kernel in &candidates {
        let ms = time_gemm(&ctx, 1024, 1024, 1024, kernel, runs)?;
        let gflops = 2.0 * 1024f64.powi(3) / (ms * 1e6);
        println!("{:<44} {ms:>10.2} {gflops:>10.1} {:>7.1}%", kernel.describe(), 100.0 * gflops / peak);
        if kernel == chosen {
            rows.push(lasvk_benches::SummaryRow {
                name: "gemm 1024^3".into(),
                las_vk_ms: ms,
                reference_ms: None,
                device: info.name.clone(),
                gflops: Some(gflops),
            });
        }
    }
    println!("\nU-Net 3x3x3 convs as GEMMs, variant per shape (GemmKernel::for_shape)");
    println!("{:<34} {:>8} {:>5} {:>6} {:>10} {:>10} {:>8}", "layer", "M", "N", "K", "ms", "GFLOP/s", "% peak");
    for &(label, m_full, n, k) in UNET_SHAPES {
        // A materialised im2col of the largest layers exceeds maxStorageBufferRange on some
        // drivers (128 MiB on lavapipe); the rate is measured on as many rows as fit. The real
        // convolution reads its input in place (implicit GEMM) and has no such limit.
        let max_rows = (info.max_storage_buffer_range as usize / 4 / k).min(m_full);
        let m = if max_rows < m_full { max_rows / 256 * 256 } else { m_full };
        let kernel = GemmKernel::for_shape(&info, n);
        let ms = time_gemm(&ctx, m, n, k, kernel, runs)?;
        let label = if m < m_full { format!("{label} (M capped)") } else { label.to_string() };
        let gflops = 2.0 * (m * n * k) as f64 / (ms * 1e6);
        println!("{label:<34} {m:>8} {n:>5} {k:>6} {ms:>10.2} {gflops:>10.1} {:>7.1}%", 100.0 * gflops / peak);
        rows.push(lasvk_benches::SummaryRow {
            name: format!("gemm {label}"),
            las_vk_ms: ms,
            reference_ms: None,
            device: info.name.clone(),
            gflops: Some(gflops),
        });
    }
    lasvk_benches::write_summary(&rows);
    drop(ctx);
    Ok(())
}
