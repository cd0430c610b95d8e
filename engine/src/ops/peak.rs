//! Roofline microbenchmarks: FMA throughput (`glsl/bench/peak_fma.comp`) and memory bandwidth
//! (`peak_copy.comp`), timed with GPU timestamps, best of several runs.

use crate::context::Context;
use crate::error::Result;
use crate::kernels::{slots, KernelId};
use crate::memory::{DType, Location};
use crate::ops::grid_stride_groups;
use crate::record::Dispatch;

/// Measured device peaks.
#[derive(Clone, Copy, Debug)]
pub struct Peak {
    /// f32 FMA throughput, GFLOP/s (multiply-add = 2 FLOP).
    pub fma_gflops: f64,
    /// Device-memory copy bandwidth, GB/s (read + write bytes).
    pub bandwidth_gbs: f64,
}

const FMA_WG: u32 = 64;
const FLOP_PER_ITER: u64 = 64; // 8 vec4 FMA chains

fn best_ns(ctx: &Context, d: Dispatch, runs: usize) -> Result<f64> {
    let mut rec = ctx.recorder("peak");
    rec.dispatch(d)?;
    let graph = rec.finish()?;
    graph.run()?; // warm-up: CPU drivers compile at the first dispatch
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        graph.run()?;
        best = best.min(graph.timings()?[0].ns);
    }
    Ok(best)
}

/// FMA throughput. Scales the work until one run takes about `target_ms`.
pub fn fma(ctx: &Context, target_ms: f64) -> Result<f64> {
    let groups: u32 = match ctx.info().kind {
        crate::DeviceKind::Cpu => 64,
        _ => 16384,
    };
    let out = ctx.tensor(&[(groups * FMA_WG) as usize], DType::F32, "peak fma out")?;
    let mut iters: u32 = 256;
    loop {
        let d = Dispatch::new(KernelId::PeakFma)
            .spec(slots::peak_fma::LOCAL_SIZE_X, FMA_WG)
            .spec(slots::peak_fma::ITERS, iters)
            .bind(slots::peak_fma::DST, &out.view)
            .groups(groups, 1, 1);
        let ns = best_ns(ctx, d, 3)?;
        let flops = u64::from(groups) * u64::from(FMA_WG) * u64::from(iters) * FLOP_PER_ITER;
        if ns >= target_ms * 1e6 * 0.5 || iters >= 1 << 20 {
            return Ok(flops as f64 / ns);
        }
        let scale = (target_ms * 1e6 / ns.max(1.0)).clamp(2.0, 64.0);
        iters = ((f64::from(iters) * scale) as u32).min(1 << 20);
    }
}

/// Copy bandwidth over a buffer of `bytes` (rounded to 16).
pub fn bandwidth(ctx: &Context, bytes: u64) -> Result<f64> {
    let bytes = bytes.next_multiple_of(16).max(16);
    let src = ctx.buffer(bytes, Location::Device, "peak copy src")?;
    let dst = ctx.buffer(bytes, Location::Device, "peak copy dst")?;
    let n4 = (bytes / 16) as usize;
    let wg = 256;
    let mut init = ctx.recorder("peak init");
    init.fill(&src.view(), 0x3f80_0000)?;
    init.finish()?.run()?;
    let d = Dispatch::new(KernelId::PeakCopy)
        .spec(slots::peak_copy::WG, wg)
        .spec(slots::peak_copy::N4, n4 as u32)
        .bind(slots::peak_copy::SRC, &src.view())
        .bind(slots::peak_copy::DST, &dst.view())
        .groups(grid_stride_groups(n4, wg), 1, 1);
    let ns = best_ns(ctx, d, 5)?;
    Ok(2.0 * bytes as f64 / ns)
}

/// Both peaks with sizes suited to the device.
pub fn measure(ctx: &Context) -> Result<Peak> {
    let cpu = ctx.info().kind == crate::DeviceKind::Cpu;
    let fma_gflops = fma(ctx, if cpu { 200.0 } else { 20.0 })?;
    let bandwidth_gbs = bandwidth(ctx, if cpu { 64 << 20 } else { 512 << 20 })?;
    Ok(Peak { fma_gflops, bandwidth_gbs })
}
