//! Every dense kernel of the official 64^3 occupancy U-Net (b = 32, channels 32..256) at its
//! exact shapes, batch 1 and 2: GPU time, GFLOP/s, GB/s and % of the measured FMA peak and
//! copy bandwidth. `--quick` times batch 1 only; `--filter S` keeps rows whose name contains S;
//! `--winograd` times each stride-1 k3 conv also with the Winograd kernel (channel tiles 8 and
//! 16), alternating with the direct kernel for two rounds (A/B in one run), and reports the
//! error of both against an f64 direct convolution on random inputs and weights (at 4096
//! sampled outputs). `--winograd-gemm` times each stride-1 k3 conv with the direct kernel and
//! the three-stage Winograd conv (`conv3d_winograd_gemm`, channel tiles `--gemm-tm` list,
//! default 16; scratch slabs `--slab-kib` list; `--f4` also F(4x4x4, 3x3x3), `--f4-only` that alone), alternating for `--rounds N` rounds (default 3), and reports the error of the
//! three-stage one against f64 as `--winograd` does. `--per-kernel` prints each row's GPU time
//! per kernel (the stages of multi-dispatch ops).

use lasvk_engine::ops::attention::{multi_head_attention, qkv_attention, MhaScratch, MhaWeights};
use lasvk_engine::ops::conv3d::pad_weight_rows;
use lasvk_engine::ops::conv3d::{
    conv3d_fused, conv3d_upsample_folded, folded_shape, padded_shape, Conv3d, ConvInput, ConvKernel,
};
use lasvk_engine::ops::conv3d_winograd::{
    conv3d_winograd, transform_weights_of, transformed_shape, transformed_shape_of, WinogradTile, WinogradTiling,
};
use lasvk_engine::ops::conv3d_winograd_gemm::{conv3d_winograd_gemm, GemmTiling};
use lasvk_engine::ops::embedding::{position_encoding, time_embedding};
use lasvk_engine::ops::group_norm::{group_norm_fused, GroupNorm, Modulation, NormInput};
use lasvk_engine::ops::linear::{linear, Linear};
use lasvk_graph::ops::view_mask::view_mask;

use lasvk_engine::ops::peak::Peak;
use lasvk_engine::{Context, DType, Recorder, Result, Tensor};

struct Bench<'c> {
    ctx: &'c Context,
    peak: Peak,
    runs: usize,
    filter: Option<String>,
    /// `--per-kernel`: print each timed graph's GPU time per kernel.
    per_kernel: bool,
    rows: Vec<lasvk_benches::SummaryRow>,
}

impl Bench<'_> {
    /// A device tensor filled with small values (0.01): no denormals, no overflow.
    fn tensor(&self, shape: &[usize], label: &str) -> Result<Tensor> {
        let t = self.ctx.tensor(shape, DType::F32, label)?;
        let mut init = self.ctx.recorder("init");
        init.fill(&t.view, 0x3c23_d70a)?;
        init.finish()?.run()?;
        Ok(t)
    }

    /// Times what `record` records; prints one row.
    fn time(&mut self, name: &str, record: impl FnOnce(&mut Recorder) -> Result<()>) -> Result<()> {
        if self.filter.as_ref().is_some_and(|f| !name.contains(f.as_str())) {
            return Ok(());
        }
        let mut rec = self.ctx.recorder(name);
        record(&mut rec)?;
        let graph = rec.finish()?;
        let ms = lasvk_benches::best_gpu_ms(&graph, self.runs)?;
        let timings = graph.timings()?;
        let (flops, bytes): (u64, u64) = timings.iter().fold((0, 0), |(f, b), t| (f + t.flops, b + t.bytes));
        if self.per_kernel {
            // GPU time of the last run per kernel (a multi-dispatch op's stages).
            let mut by_kernel: Vec<(String, f64)> = Vec::new();
            for t in &timings {
                let k = format!("{:?}", t.kernel);
                match by_kernel.iter_mut().find(|(n, _)| *n == k) {
                    Some((_, ns)) => *ns += t.ns,
                    None => by_kernel.push((k, t.ns)),
                }
            }
            let parts: Vec<String> = by_kernel.iter().map(|(k, ns)| format!("{k} {:.1} ms", ns / 1e6)).collect();
            println!("  last run by kernel: {}", parts.join(", "));
        }
        let gflops = flops as f64 / (ms * 1e6);
        let gbs = bytes as f64 / (ms * 1e6);
        println!(
            "{name:<46} {ms:>9.3} {gflops:>9.2} {:>6.1}% {gbs:>8.2} {:>6.1}%",
            100.0 * gflops / self.peak.fma_gflops,
            100.0 * gbs / self.peak.bandwidth_gbs
        );
        self.rows.push(lasvk_benches::SummaryRow {
            name: format!("dense {name}"),
            las_vk_ms: ms,
            reference_ms: None,
            device: self.ctx.info().name.clone(),
            gflops: Some(gflops),
        });
        Ok(())
    }
}

/// (label, C_in, C_in of the skip, C_out, grid of the conv input, geometry, upsample).
const CONVS: &[(&str, usize, usize, usize, usize, Conv3d, bool)] = &[
    ("input_emb 64^3 2->32", 2, 0, 32, 64, Conv3d::K3, false),
    ("input_emb 64^3 1+1->32 (x, self_cond)", 1, 1, 32, 64, Conv3d::K3, false),
    ("conv 64^3 32->32", 32, 0, 32, 64, Conv3d::K3, false),
    ("down 64^3->32^3 32", 32, 0, 32, 64, Conv3d::K3S2, false),
    ("down 32^3->16^3 64", 64, 0, 64, 32, Conv3d::K3S2, false),
    ("conv 32^3 32->64", 32, 0, 64, 32, Conv3d::K3, false),
    ("conv 32^3 64->64", 64, 0, 64, 32, Conv3d::K3, false),
    ("res_conv 32^3 32->64", 32, 0, 64, 32, Conv3d::K1, false),
    ("conv 16^3 128->128", 128, 0, 128, 16, Conv3d::K3, false),
    ("conv 8^3 256->256", 256, 0, 256, 8, Conv3d::K3, false),
    ("conv 4^3 256->256", 256, 0, 256, 4, Conv3d::K3, false),
    ("up-block conv 8^3 256+256->256", 256, 256, 256, 8, Conv3d::K3, false),
    ("res_conv 16^3 256+128->128 (1x1)", 256, 128, 128, 16, Conv3d::K1, false),
    ("upsample conv 32^3->64^3 64", 64, 0, 64, 32, Conv3d::K3, true),
    ("upsample conv 32^3->64^3 32", 32, 0, 32, 32, Conv3d::K3, true),
    ("upsample conv 16^3->32^3 64", 64, 0, 64, 16, Conv3d::K3, true),
    ("out 64^3 32->1", 32, 0, 1, 64, Conv3d::K3, false),
    // The other stride-1 k3 shapes of the official U-Net: each level's first conv, and the up
    // levels' second convs.
    ("conv 16^3 64->128 (block1)", 64, 0, 128, 16, Conv3d::K3, false),
    ("conv 8^3 128->256 (block1)", 128, 0, 256, 8, Conv3d::K3, false),
    ("up-block conv 4^3 256+256->256 (block1)", 256, 256, 256, 4, Conv3d::K3, false),
    ("up-block conv 8^3 256+256->128 (block1)", 256, 256, 128, 8, Conv3d::K3, false),
    ("up-block conv 16^3 128+128->64 (block1)", 128, 128, 64, 16, Conv3d::K3, false),
    ("up-block conv 32^3 64+64->32 (block1)", 64, 64, 32, 32, Conv3d::K3, false),
    ("conv 8^3 128->128 (up)", 128, 0, 128, 8, Conv3d::K3, false),
    ("conv 16^3 64->64 (up)", 64, 0, 64, 16, Conv3d::K3, false),
    ("conv 32^3 32->32 (up)", 32, 0, 32, 32, Conv3d::K3, false),
];

fn main() {
    lasvk_benches::main_with(run);
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let quick = args.iter().any(|a| a == "--quick");
    let sweep = args.iter().any(|a| a == "--sweep");
    let winograd = args.iter().any(|a| a == "--winograd");
    let gemm = args.iter().any(|a| a == "--winograd-gemm");
    // `--f4-only`: time the F(4) three-stage conv alone (no direct or F(2) runs; for profiling).
    let f4_only = args.iter().any(|a| a == "--f4-only");
    let f4 = f4_only || args.iter().any(|a| a == "--f4");
    let value = |flag: &str| args.iter().position(|a| a == flag).and_then(|i| args.get(i + 1)).cloned();
    let rounds: usize = match value("--rounds") {
        Some(v) => v
            .parse()
            .ok()
            .filter(|&n| (1..=20).contains(&n))
            .ok_or_else(|| lasvk_engine::Error::Invalid(format!("--rounds {v}: expected an integer in 1..=20")))?,
        None => 3,
    };
    let gemm_tms: Vec<u32> = match value("--gemm-tm") {
        Some(v) => v
            .split(',')
            .map(|t| t.parse().ok().filter(|&n| (1..=32).contains(&n)))
            .collect::<Option<Vec<u32>>>()
            .ok_or_else(|| lasvk_engine::Error::Invalid(format!("--gemm-tm {v}: expected integers in 1..=32")))?,
        None => vec![16],
    };
    // Scratch slab sizes of the three-stage conv to time (KiB); default: the built-in one.
    let slab_kibs: Vec<usize> = match value("--slab-kib") {
        Some(v) => v
            .split(',')
            .map(|t| t.parse().ok().filter(|&n| (64..=131072).contains(&n)))
            .collect::<Option<Vec<usize>>>()
            .ok_or_else(|| lasvk_engine::Error::Invalid(format!("--slab-kib {v}: expected integers in 64..=131072")))?,
        None => vec![lasvk_engine::ops::conv3d_winograd_gemm::SLAB_BYTES >> 10],
    };
    let filter = args.iter().position(|a| a == "--filter").and_then(|i| args.get(i + 1)).cloned();
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    let cpu = info.kind == lasvk_engine::DeviceKind::Cpu;
    let peak = lasvk_engine::ops::peak::measure(&ctx)?;
    println!("device: {} ({}), driver {}", info.name, info.kind.name(), info.driver_info);
    println!(
        "measured peaks: FMA {:.1} GFLOP/s, copy {:.1} GB/s (percentages below are against these)",
        peak.fma_gflops, peak.bandwidth_gbs
    );
    let per_kernel = args.iter().any(|a| a == "--per-kernel");
    let mut bench = Bench { ctx: &ctx, peak, runs: if cpu { 3 } else { 20 }, filter, per_kernel, rows: Vec::new() };
    println!("\n{:<46} {:>9} {:>9} {:>7} {:>8} {:>7}", "kernel", "ms", "GFLOP/s", "%FMA", "GB/s", "%BW");
    let batches: &[usize] = if quick { &[1] } else { &[1, 2] };
    for &b in batches {
        for &(label, c1, c2, cout, r, geom, up) in CONVS {
            let x = bench.tensor(&[b, c1, r, r, r], "x")?;
            let x2 = if c2 > 0 { Some(bench.tensor(&[b, c2, r, r, r], "skip")?) } else { None };
            // As the U-Nets store them: k3 rows padded to 4 taps, upsample convs folded too.
            let w = if geom.kernel == 3 {
                bench.tensor(&padded_shape(cout, c1 + c2), "weight")?
            } else {
                bench.tensor(&[cout, c1 + c2, geom.kernel, geom.kernel, geom.kernel], "weight")?
            };
            let folded = if up { Some(bench.tensor(&folded_shape(cout, c1 + c2), "folded weight")?) } else { None };
            let bias = bench.tensor(&[cout], "bias")?;
            let lr = if up { 2 * r } else { r };
            let o = geom.out_size(lr);
            let out = bench.tensor(&[b, cout, o, o, o], "out")?;
            let mut kernels = vec![ConvKernel::for_shape(&info, cout)];
            if sweep && b == 1 && label.contains("32->32") {
                let sg = info.subgroup_size;
                for (wg, tm, tj) in [(8, 32, 1), (8, 32, 2), (8, 16, 4), (8, 8, 4), (4, 16, 2), (16, 16, 2), (8, 16, 3)]
                {
                    kernels.push(ConvKernel::Igemm { wg: wg * sg, tm, tj });
                }
            }
            if b == 1 && kernels[0] != ConvKernel::Direct && (label.contains("32->32") || label.contains("->1")) {
                kernels.push(ConvKernel::Direct);
            }
            let sg = info.subgroup_size;
            if gemm && geom == Conv3d::K3 && !up && info.has_shuffle_kernels() {
                let u = bench.tensor(&transformed_shape(cout, c1 + c2), "transformed weight")?;
                let u4 = bench.tensor(&transformed_shape_of(WinogradTile::F4, cout, c1 + c2), "F(4) weight")?;
                for round in 0..rounds {
                    if !f4_only {
                        bench.time(&format!("{label} b{b} [direct r{round}]"), |rec| {
                            let input = ConvInput { x: &x, x2: x2.as_ref(), upsample: false };
                            conv3d_fused(rec, geom, input, &w, Some(&bias), None, &out, kernels[0])
                        })?;
                    }
                    for (&tm, &kib) in gemm_tms.iter().flat_map(|tm| slab_kibs.iter().map(move |k| (tm, k))) {
                        let tiling = GemmTiling {
                            tm: tm.min(cout.next_power_of_two() as u32),
                            slab_bytes: kib << 10,
                            ..GemmTiling::for_shape(sg, cout)
                        };
                        for (tile, u) in [(WinogradTile::F2, &u), (WinogradTile::F4, &u4)] {
                            if (tile == WinogradTile::F4 && !f4) || (tile == WinogradTile::F2 && f4_only) {
                                continue;
                            }
                            let t = if tile == WinogradTile::F4 { " f4" } else { "" };
                            bench.time(
                                &format!("{label} b{b} [wino-gemm{t} tm{} slab{kib}K r{round}]", tiling.tm),
                                |rec| {
                                    let input = ConvInput { x: &x, x2: x2.as_ref(), upsample: false };
                                    conv3d_winograd_gemm(rec, input, u, Some(&bias), None, &out, tiling)
                                },
                            )?;
                        }
                    }
                }
                if bench.filter.as_ref().is_none_or(|f| label.contains(f.as_str())) {
                    let tiles: &[WinogradTile] =
                        if f4 { &[WinogradTile::F2, WinogradTile::F4] } else { &[WinogradTile::F2] };
                    for &tile in tiles {
                        let variant = Variant::Gemm(GemmTiling::for_shape(sg, cout), tile);
                        winograd_error(&ctx, label, [b, c1, c2, cout, r], kernels[0], variant)?;
                    }
                }
                continue;
            }
            if winograd && geom == Conv3d::K3 && !up && info.has_shuffle_kernels() {
                let u = bench.tensor(&transformed_shape(cout, c1 + c2), "transformed weight")?;
                for round in 0..2 {
                    bench.time(&format!("{label} b{b} [direct r{round}]"), |rec| {
                        let input = ConvInput { x: &x, x2: x2.as_ref(), upsample: false };
                        conv3d_fused(rec, geom, input, &w, Some(&bias), None, &out, kernels[0])
                    })?;
                    for tm in [8u32, 16, 32].map(|t| t.min(cout.next_power_of_two() as u32)) {
                        let tiling = WinogradTiling { wg: 8 * sg, tm };
                        bench.time(&format!("{label} b{b} [winograd tm{tm} r{round}]"), |rec| {
                            let input = ConvInput { x: &x, x2: x2.as_ref(), upsample: false };
                            conv3d_winograd(rec, input, &u, Some(&bias), None, &out, tiling)
                        })?;
                    }
                }
                if bench.filter.as_ref().is_none_or(|f| label.contains(f.as_str())) {
                    winograd_error(
                        &ctx,
                        label,
                        [b, c1, c2, cout, r],
                        kernels[0],
                        Variant::Fused(WinogradTiling { wg: 8 * sg, tm: 8 }),
                    )?;
                }
                continue;
            }
            for kernel in kernels {
                let name = match kernel {
                    ConvKernel::Direct => format!("{label} b{b} [direct]"),
                    ConvKernel::Igemm { wg, tm, tj } if sweep => format!("{label} b{b} [wg{wg} tm{tm} tj{tj}]"),
                    _ => format!("{label} b{b}"),
                };
                bench.time(&name, |rec| {
                    let input = ConvInput { x: &x, x2: x2.as_ref(), upsample: up };
                    match &folded {
                        Some(f) => conv3d_upsample_folded(rec, input, &w, f, Some(&bias), None, &out, kernel),
                        None => conv3d_fused(rec, geom, input, &w, Some(&bias), None, &out, kernel),
                    }
                })?;
            }
        }
    }
    for &b in batches {
        others(&mut bench, b)?;
    }
    lasvk_benches::write_summary(&bench.rows);
    drop(bench);
    drop(ctx);
    Ok(())
}

/// Deterministic values in [-1, 1).
fn random(seed: u64, n: usize) -> Vec<f32> {
    let mut x = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    (0..n)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 40) as f32 / (1u64 << 23) as f32 - 1.0
        })
        .collect()
}

/// A Winograd conv variant.
#[derive(Clone, Copy)]
enum Variant {
    Fused(WinogradTiling),
    Gemm(GemmTiling, WinogradTile),
}

/// max |out - ref| / max |ref| of the direct and the Winograd kernel against an f64 direct
/// convolution at 4096 sampled outputs, random inputs in [-1, 1) and weights scaled as
/// PyTorch's default init (1 / sqrt(27 C_in)).
fn winograd_error(
    ctx: &Context,
    label: &str,
    [b, c1, c2, cout, r]: [usize; 5],
    direct: ConvKernel,
    variant: Variant,
) -> Result<()> {
    let cin = c1 + c2;
    let s = r * r * r;
    let x = random(1, b * c1 * s);
    let x2 = random(2, b * c2 * s);
    let scale = 1.0 / ((27 * cin) as f32).sqrt();
    let wt: Vec<f32> = random(3, cout * cin * 27).iter().map(|v| v * scale).collect();
    let bias = random(4, cout);
    let tx = ctx.upload(&x, &[b, c1, r, r, r], "x")?;
    let tx2 = if c2 > 0 { Some(ctx.upload(&x2, &[b, c2, r, r, r], "skip")?) } else { None };
    let tw = ctx.upload(&pad_weight_rows(&wt, cout, cin)?, &padded_shape(cout, cin), "w")?;
    let tile = match variant {
        Variant::Fused(_) => WinogradTile::F2,
        Variant::Gemm(_, tile) => tile,
    };
    let tu = ctx.upload(&transform_weights_of(tile, &wt, cout, cin)?, &transformed_shape_of(tile, cout, cin), "u")?;
    let tb = ctx.upload(&bias, &[cout], "bias")?;
    let out = ctx.tensor(&[b, cout, r, r, r], DType::F32, "out")?;
    let input = ConvInput { x: &tx, x2: tx2.as_ref(), upsample: false };
    let mut got = Vec::new();
    for winograd in [false, true] {
        let mut rec = ctx.recorder("error");
        if winograd {
            match variant {
                Variant::Fused(tiling) => conv3d_winograd(&mut rec, input, &tu, Some(&tb), None, &out, tiling)?,
                Variant::Gemm(tiling, _) => conv3d_winograd_gemm(&mut rec, input, &tu, Some(&tb), None, &out, tiling)?,
            }
        } else {
            conv3d_fused(&mut rec, Conv3d::K3, input, &tw, Some(&tb), None, &out, direct)?;
        }
        rec.finish()?.run()?;
        got.push(ctx.read(&out)?);
    }
    let at = |n: usize, c: usize, z: isize, y: isize, xx: isize| -> f64 {
        let ri = r as isize;
        if z < 0 || y < 0 || xx < 0 || z >= ri || y >= ri || xx >= ri {
            return 0.0;
        }
        let i = ((z * ri + y) * ri + xx) as usize;
        f64::from(if c < c1 { x[(n * c1 + c) * s + i] } else { x2[(n * c2 + c - c1) * s + i] })
    };
    let (mut max_ref, mut err) = (0.0f64, [0.0f64; 2]);
    let picks = random(5, 3 * 4096);
    for p in picks.chunks_exact(3) {
        let pick = |v: f32, n: usize| (((v + 1.0) * 0.5 * n as f32) as usize).min(n - 1);
        let (n, co, o) = (pick(p[0], b), pick(p[1], cout), pick(p[2], s));
        let (z, y, xx) = ((o / (r * r)) as isize, ((o / r) % r) as isize, (o % r) as isize);
        let mut acc = f64::from(bias[co]);
        for ci in 0..cin {
            for t in 0..27 {
                let (kd, kh, kw) = ((t / 9) as isize, ((t / 3) % 3) as isize, (t % 3) as isize);
                acc += f64::from(wt[(co * cin + ci) * 27 + t]) * at(n, ci, z + kd - 1, y + kh - 1, xx + kw - 1);
            }
        }
        let idx = (n * cout + co) * s + o;
        max_ref = max_ref.max(acc.abs());
        for (e, g) in err.iter_mut().zip(&got) {
            *e = e.max((f64::from(g[idx]) - acc).abs());
        }
    }
    println!(
        "{label} b{b}: max |err| / max |ref| against f64: direct {:.2e}, winograd {} {} {:.2e}",
        err[0] / max_ref,
        if tile == WinogradTile::F4 { "F(4)" } else { "F(2)" },
        match variant {
            Variant::Fused(_) => "fused",
            Variant::Gemm(..) => "three-stage",
        },
        err[1] / max_ref
    );
    Ok(())
}

/// GroupNorm, Linear, embeddings, attention and the view mask at the official shapes.
fn others(bench: &mut Bench<'_>, b: usize) -> Result<()> {
    for (r, c) in [(64, 32), (32, 64), (16, 128), (8, 256), (4, 256)] {
        let x = bench.tensor(&[b, c, r, r, r], "x")?;
        let out = bench.tensor(&[b, c, r, r, r], "out")?;
        let (gamma, beta) = (bench.tensor(&[c], "gamma")?, bench.tensor(&[c], "beta")?);
        let (scale, shift) = (bench.tensor(&[b, c], "scale")?, bench.tensor(&[b, c], "shift")?);
        bench.time(&format!("group_norm+silu {r}^3x{c} b{b}"), |rec| {
            group_norm_fused(rec, GroupNorm::official(c, true), NormInput::plain(&x), &gamma, &beta, &out)
        })?;
        if r == 64 {
            let input = NormInput {
                x: &x,
                x2: None,
                modulation: Some(Modulation::ScaleShift { scale: (&scale).into(), shift: (&shift).into() }),
            };
            bench.time(&format!("group_norm+scale_shift+silu {r}^3x{c} b{b}"), |rec| {
                group_norm_fused(rec, GroupNorm::official(c, true), input, &gamma, &beta, &out)
            })?;
        }
    }
    {
        let (x, skip) = (bench.tensor(&[b, 256, 8, 8, 8], "x")?, bench.tensor(&[b, 256, 8, 8, 8], "skip")?);
        let out = bench.tensor(&[b, 512, 8, 8, 8], "out")?;
        let (gamma, beta) = (bench.tensor(&[512], "gamma")?, bench.tensor(&[512], "beta")?);
        let input = NormInput { x: &x, x2: Some(&skip), modulation: None };
        bench.time(&format!("group_norm+silu concat 8^3x(256+256) b{b}"), |rec| {
            group_norm_fused(rec, GroupNorm::official(512, true), input, &gamma, &beta, &out)
        })?;
    }
    // (label, rows, in, out, activation): time_emb.0/.2, text_emb.0, a ResnetBlock time_mlp,
    // the sketch k projection of 256 ViT patches (1280 -> 256).
    let linears: [(&str, usize, usize, usize, Linear); 5] = [
        ("time_emb.0 33->128 +silu", b, 33, 128, Linear { silu_in: false, silu_out: true }),
        ("time_emb.2 128->128", b, 128, 128, Linear::default()),
        ("text_emb.0 768->128 +silu", b, 768, 128, Linear { silu_in: false, silu_out: true }),
        ("time_mlp silu+128->256", b, 128, 256, Linear { silu_in: true, silu_out: false }),
        ("sketch k 256x1280->256", b * 256, 1280, 256, Linear::default()),
    ];
    for (label, m, fin, fout, act) in linears {
        let (x, w, bias, y) = (
            bench.tensor(&[m, fin], "x")?,
            bench.tensor(&[fout, fin], "w")?,
            bench.tensor(&[fout], "b")?,
            bench.tensor(&[m, fout], "y")?,
        );
        bench.time(&format!("linear {label} b{b}"), |rec| linear(rec, act, &x, &w, Some(&bias), &y))?;
    }
    {
        let (s, w, out) = (bench.tensor(&[b], "log_snr")?, bench.tensor(&[16], "w")?, bench.tensor(&[b, 33], "emb")?);
        bench.time(&format!("time_embedding 33 b{b}"), |rec| time_embedding(rec, &s, &w, &out))?;
        let pe = bench.tensor(&[512, 256], "pe")?;
        bench.time(&format!("position_encoding 512x256 b{b}"), |rec| position_encoding(rec, &pe))?;
    }
    for (r, c) in [(16, 128), (8, 256)] {
        let qkv = bench.tensor(&[b, 3 * c, r, r, r], "qkv")?;
        let out = bench.tensor(&[b, c, r, r, r], "out")?;
        bench.time(&format!("self_attention T={} C={c} 4 heads b{b}", r * r * r), |rec| {
            qkv_attention(rec, 4, &qkv, &out)
        })?;
    }
    for (r, c) in [(8, 256), (8, 128), (4, 256)] {
        let n = r * r * r;
        let (q, k, v) =
            (bench.tensor(&[b, n, c], "q")?, bench.tensor(&[b, 256, c], "k")?, bench.tensor(&[b, 256, c], "v")?);
        let (wi, bi) = (bench.tensor(&[3 * c, c], "in_w")?, bench.tensor(&[3 * c], "in_b")?);
        let (wo, bo) = (bench.tensor(&[c, c], "out_w")?, bench.tensor(&[c], "out_b")?);
        let (sq, sk, sv, sh) = (
            bench.tensor(&[b, n, c], "q'")?,
            bench.tensor(&[b, 256, c], "k'")?,
            bench.tensor(&[b, 256, c], "v'")?,
            bench.tensor(&[b, n, c], "h")?,
        );
        let out = bench.tensor(&[b, n, c], "out")?;
        let mask = bench.ctx.tensor(&[b, n, 8], DType::U32, "mask")?;
        let proj = bench.tensor(&[b, 3, 4], "projection")?;
        if c == 256 {
            bench.time(&format!("view_mask r={r} b{b}"), |rec| view_mask(rec, &proj, r, 4.0, &mask))?;
        }
        let w = MhaWeights { in_proj_weight: &wi, in_proj_bias: &bi, out_proj_weight: &wo, out_proj_bias: &bo };
        let scratch = MhaScratch { q: &sq, k: &sk, v: &sv, heads: &sh };
        bench.time(&format!("cross_attention (MHA+mask) N={n} C={c} b{b}"), |rec| {
            multi_head_attention(rec, 4, &q, &k, &v, &w, Some(&mask), &scratch, &out)
        })?;
    }
    Ok(())
}
