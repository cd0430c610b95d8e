//! The sparse SDF stage at the official configuration (Rb = 64, base 32, leaves at 128^3) on
//! the sphere shell of docs/spec-notes.md section 5 (13,816 cells, 110,528 leaves, 39.8 GFLOP
//! of valid taps): structure build time, one full U-Net forward (GPU time, valid-tap GFLOP/s,
//! % of the measured FMA peak, a per-kernel-family table), and ocnn's forward of the same
//! U-Net on the same input and CPU (`tools/bench/ocnn_sdf_unet.py`, torch threads = cores),
//! with the ratio; then the same forward on a generated chair (the bundled model's, each 32^3
//! cell split into 8 at 64^3) against ocnn on the same cells. `--sweep` also times each main conv shape under several tilings;
//! `--no-reference` skips ocnn; `--layers` lists every dispatch; `--only-sweep [--filter S]` times only the sweep rows whose
//! name contains S; `--f16` also times the forward with f16 conv weights; `--tap-waste` prints executed / valid taps per level under row orders sorted by neighbour mask; `MORTON=1` sorts the shell's cells by Morton code first (a row-order experiment, docs/PERFORMANCE.md fourth pass).

use std::collections::BTreeMap;
use std::time::Instant;

use lasvk_engine::ops::sparse_conv::{sparse_conv_tiled, SparseConv, SparseInput, SparseTiling};
use lasvk_engine::sparse::{CoarseCells, MapKind, SparseStructure, TAPS};
use lasvk_engine::{Context, DType, Result, Tensor};
use lasvk_graph::sdf_unet::{SdfUnetConfig, SdfUnetForward, SdfUnetWeights, LEVELS};

/// The sphere shell (docs/spec-notes.md section 5): 64^3 voxel centres c in [-1, 1] with | |c| - 0.6 | < 1.5 / 32.
fn shell_cells() -> CoarseCells {
    let r0 = 64u32;
    let mut cells = Vec::new();
    for x in 0..r0 {
        for y in 0..r0 {
            for z in 0..r0 {
                let c = [x, y, z].map(|i| (2 * i + 1) as f64 / f64::from(r0) - 1.0);
                let r = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
                if (r - 0.6).abs() < 1.5 / 32.0 {
                    cells.push([0, x, y, z]);
                }
            }
        }
    }
    if std::env::var("MORTON").is_ok() {
        cells.sort_by_key(|c| lasvk_tests::reference::sparse::morton([c[1], c[2], c[3]], 6));
    }
    CoarseCells::new(64, 1, cells).expect("valid cells")
}

/// One official-size SDF forward on `cells`: structure build (best of 3), forward GPU and
/// wall time (best of `runs`), valid-tap FLOPs. `reference` runs between two rounds of wall
/// timings (the machine's speed drifts, so las-vk is timed before and after it and the best
/// of both is kept, as for the shell) and its result is passed through.
struct ForwardRun {
    build_ms: f64,
    gpu_ms: f64,
    wall_before_ms: f64,
    wall_after_ms: f64,
    flops: u64,
    leaves: usize,
    reference_ms: Option<f64>,
}

fn forward_on(
    ctx: &Context,
    cells: &CoarseCells,
    runs: usize,
    reference: impl FnOnce() -> Option<f64>,
) -> Result<ForwardRun> {
    let mut build_ms = f64::INFINITY;
    let mut structure = None;
    for _ in 0..3 {
        let t0 = Instant::now();
        let s = SparseStructure::from_cells(ctx, cells, LEVELS)?;
        build_ms = build_ms.min(t0.elapsed().as_secs_f64() * 1e3);
        structure = Some(s);
    }
    let s = structure.expect("built");
    let w = SdfUnetWeights::random(ctx, SdfUnetConfig::OFFICIAL, 1)?;
    let f = SdfUnetForward::record(ctx, &w, &s)?;
    let x: Vec<f32> = (0..s.levels[0].count).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
    ctx.write(&f.input, &x)?;
    ctx.write(&f.log_snr, &[-3.1])?;
    let gpu_ms = lasvk_benches::best_gpu_ms(&f.graph, runs)?;
    let wall_before_ms = best_wall_ms(&f, runs)?;
    let reference_ms = reference();
    let wall_after_ms = if reference_ms.is_some() { best_wall_ms(&f, runs)? } else { wall_before_ms };
    let flops = f.graph.timings()?.iter().map(|t| t.flops).sum();
    Ok(ForwardRun { build_ms, gpu_ms, wall_before_ms, wall_after_ms, flops, leaves: s.levels[0].count, reference_ms })
}

/// Best wall time of `runs` forwards (submit to fence), in ms.
fn best_wall_ms(f: &SdfUnetForward, runs: usize) -> Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..runs {
        let t0 = Instant::now();
        f.graph.run()?;
        best = best.min(t0.elapsed().as_secs_f64() * 1e3);
    }
    Ok(best)
}

fn main() {
    lasvk_benches::main_with(run);
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let sweep = args.iter().any(|a| a == "--sweep");
    let reference = !args.iter().any(|a| a == "--no-reference");
    let only_sweep = args.iter().any(|a| a == "--only-sweep");
    let filter = args.iter().position(|a| a == "--filter").and_then(|i| args.get(i + 1)).cloned();
    let ctx = lasvk_benches::context();
    let info = ctx.info().clone();
    let cpu = info.kind == lasvk_engine::DeviceKind::Cpu;
    let runs = lasvk_benches::env_var("BENCH_RUNS").and_then(|v| v.parse().ok()).unwrap_or(if cpu { 3 } else { 20 });
    let peak = lasvk_engine::ops::peak::measure(&ctx)?;
    println!("device: {} ({}), driver {}", info.name, info.kind.name(), info.driver_info);
    println!("measured FMA peak {:.1} GFLOP/s, copy {:.1} GB/s", peak.fma_gflops, peak.bandwidth_gbs);

    let cells = shell_cells();
    assert_eq!(cells.cells.len(), 13_816, "spec shell");
    let mut build_ms = f64::INFINITY;
    let mut structure = None;
    for _ in 0..3 {
        let t0 = Instant::now();
        let s = SparseStructure::from_cells(&ctx, &cells, LEVELS)?;
        build_ms = build_ms.min(t0.elapsed().as_secs_f64() * 1e3);
        structure = Some(s);
    }
    let s = structure.expect("built");
    println!("\nstructure build (upload + GPU build + count readback, best of 3): {build_ms:.1} ms");
    println!("nodes per depth: {:?}", s.levels.iter().map(|l| (l.depth, l.count)).collect::<Vec<_>>());
    assert_eq!(s.counts(), vec![110_528, 13_816, 2_624, 488, 152], "node counts of docs/spec-notes.md section 5");

    if args.iter().any(|a| a == "--tap-waste") {
        tap_waste(&ctx, &s, "sphere shell")?;
        drop(s);
        let (chair, _) = lasvk_benches::chair_cells(&ctx)?;
        return tap_waste(&ctx, &SparseStructure::from_cells(&ctx, &chair, LEVELS)?, "generated chair");
    }
    if args.iter().any(|a| a == "--overhead") {
        return dispatch_overhead(&ctx, &s, runs);
    }
    if only_sweep {
        return sweep_tilings(&ctx, &s, peak.fma_gflops, runs, filter.as_deref());
    }
    let cfg = SdfUnetConfig::OFFICIAL;
    let w = SdfUnetWeights::random(&ctx, cfg, 1)?;
    let f = SdfUnetForward::record(&ctx, &w, &s)?;
    println!(
        "activation memory: {:.1} MB planned arena (one buffer per activation: {:.1} MB)",
        f.arena_bytes as f64 / 1e6,
        f.unplanned_bytes as f64 / 1e6
    );
    let x: Vec<f32> = (0..s.levels[0].count).map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0).collect();
    ctx.write(&f.input, &x)?;
    ctx.write(&f.log_snr, &[-3.1])?;
    let gpu_ms = lasvk_benches::best_gpu_ms(&f.graph, runs)?;
    let wall = |f: &SdfUnetForward| best_wall_ms(f, runs);
    let mut wall_ms = wall(&f)?;
    let timings = f.graph.timings()?;
    let flops: u64 = timings.iter().map(|t| t.flops).sum();
    let conv_flops: u64 = timings.iter().filter(|t| t.label.starts_with("sparse_conv")).map(|t| t.flops).sum();
    let gflops = flops as f64 / (gpu_ms * 1e6);
    println!(
        "\nSDF U-Net forward (base 32, {} dispatches): {gpu_ms:.1} ms GPU (wall {wall_ms:.1} ms), \
         {:.2} GFLOP of valid taps ({:.2} in convs), {gflops:.1} GFLOP/s = {:.1}% of the FMA peak",
        timings.len(),
        flops as f64 / 1e9,
        conv_flops as f64 / 1e9,
        100.0 * gflops / peak.fma_gflops
    );
    family_table(&timings);
    if args.iter().any(|a| a == "--layers") {
        println!("\n{:<60} {:>9} {:>9}", "dispatch", "ms", "GFLOP/s");
        for t in &timings {
            println!("{:<60} {:>9.2} {:>9.2}", t.label, t.ns / 1e6, t.flops as f64 / t.ns);
        }
    }

    // `--f16`: the same forward with f16 conv weights (`--precision f16`).
    let f16_wall_ms = if args.iter().any(|a| a == "--f16") {
        let w16 = SdfUnetWeights::random_with(&ctx, cfg, 1, lasvk_graph::weights::Precision::F16)?;
        let f16 = SdfUnetForward::record(&ctx, &w16, &s)?;
        ctx.write(&f16.input, &x)?;
        ctx.write(&f16.log_snr, &[-3.1])?;
        let gpu16 = lasvk_benches::best_gpu_ms(&f16.graph, runs)?;
        let (wall16, wall32) = (wall(&f16)?, wall(&f)?);
        println!(
            "f16 conv weights: {gpu16:.1} ms GPU (wall {wall16:.1} ms) against f32 {gpu_ms:.1} ms GPU (wall now {wall32:.1} ms)"
        );
        Some(wall16)
    } else {
        None
    };
    let mut rows = vec![];
    if let Some(ms) = f16_wall_ms {
        rows.push(lasvk_benches::SummaryRow {
            name: "sdf forward shell f16 weights (Rb=64, b=32)".into(),
            las_vk_ms: ms,
            reference_ms: None,
            device: info.name.clone(),
            gflops: Some(flops as f64 / (ms * 1e6)),
        });
    }
    let mut reference_ms = None;
    if reference {
        reference_ms = ocnn_forward_ms();
        // This machine's speed drifts by up to 2x within minutes: time las-vk again after
        // ocnn and compare the best of each.
        let after = wall(&f)?;
        println!("las-vk forward wall time, best of {runs} before / after the reference: {wall_ms:.1} / {after:.1} ms");
        wall_ms = wall_ms.min(after);
        if let Some(r) = reference_ms {
            println!(
                "\nocnn 2.3.3 forward on this CPU: {r:.1} ms; las-vk: {wall_ms:.1} ms; speed-up {:.2}x",
                r / wall_ms
            );
        }
    }
    rows.push(lasvk_benches::SummaryRow {
        name: "sdf forward shell (Rb=64, b=32)".into(),
        las_vk_ms: wall_ms,
        reference_ms,
        device: info.name.clone(),
        gflops: Some(flops as f64 / (wall_ms * 1e6)),
    });
    rows.push(lasvk_benches::SummaryRow {
        name: "sdf structure build shell".into(),
        las_vk_ms: build_ms,
        reference_ms: None,
        device: info.name.clone(),
        gflops: None,
    });
    if sweep {
        sweep_tilings(&ctx, &s, peak.fma_gflops, runs, filter.as_deref())?;
    }
    drop((f, w, s));

    // The same forward on a generated chair.
    let (chair, chair_path) = lasvk_benches::chair_cells(&ctx)?;
    let c = forward_on(&ctx, &chair, runs, || {
        let path = chair_path.to_string_lossy().into_owned();
        reference
            .then(|| {
                lasvk_benches::python_reference_ms(
                    "tools/bench/ocnn_sdf_unet.py",
                    &["--cells", &path],
                    "torch numpy ocnn==2.3.3",
                )
            })
            .flatten()
    })?;
    let chair_wall_ms = c.wall_before_ms.min(c.wall_after_ms);
    println!(
        "
generated chair ({} cells at 64^3, {} leaves): structure build {:.1} ms; forward {:.1} ms GPU (wall {:.1} ms), {:.2} GFLOP of valid taps, {:.1} GFLOP/s",
        chair.cells.len(),
        c.leaves,
        c.build_ms,
        c.gpu_ms,
        chair_wall_ms,
        c.flops as f64 / 1e9,
        c.flops as f64 / (c.gpu_ms * 1e6)
    );
    let chair_reference = c.reference_ms;
    if let Some(r) = chair_reference {
        println!(
            "las-vk chair forward wall time, best of {runs} before / after the reference: {:.1} / {:.1} ms",
            c.wall_before_ms, c.wall_after_ms
        );
        println!("ocnn on the chair: {r:.1} ms; las-vk: {chair_wall_ms:.1} ms; speed-up {:.2}x", r / chair_wall_ms);
    }
    rows.push(lasvk_benches::SummaryRow {
        name: "sdf forward generated chair (Rb=64, b=32)".into(),
        las_vk_ms: chair_wall_ms,
        reference_ms: chair_reference,
        device: info.name.clone(),
        gflops: Some(c.flops as f64 / (chair_wall_ms * 1e6)),
    });
    lasvk_benches::write_summary(&rows);
    drop(ctx);
    Ok(())
}

/// Time and FLOPs per kernel family and depth.
fn family_table(timings: &[lasvk_engine::DispatchTiming]) {
    let mut fam: BTreeMap<String, (usize, f64, u64)> = BTreeMap::new();
    for t in timings {
        let words: Vec<&str> = t.label.split_whitespace().collect();
        let rows = words.iter().find(|w| w.starts_with("n=")).copied().unwrap_or("");
        let key = match words.first().copied() {
            Some("sparse_conv") if words.get(1) == Some(&"1x1") => format!("conv1x1 {rows}"),
            Some("sparse_conv") => format!("conv3 {rows}"),
            Some(k) => format!("{k} {rows}"),
            None => "?".into(),
        };
        let e = fam.entry(key).or_default();
        e.0 += 1;
        e.1 += t.ns / 1e6;
        e.2 += t.flops;
    }
    let total: f64 = fam.values().map(|v| v.1).sum();
    println!("\n{:<34} {:>6} {:>10} {:>7} {:>9}", "family (output rows)", "calls", "ms", "%", "GFLOP/s");
    for (k, (calls, ms, flops)) in &fam {
        println!("{k:<34} {calls:>6} {ms:>10.2} {:>6.1}% {:>9.2}", 100.0 * ms / total, *flops as f64 / (ms * 1e6));
    }
}

/// ocnn's forward of the same U-Net on the same shell, or None (with the reason printed).
fn ocnn_forward_ms() -> Option<f64> {
    lasvk_benches::python_reference_ms("tools/bench/ocnn_sdf_unet.py", &[], "torch numpy ocnn==2.3.3")
}

/// Each main conv shape of the U-Net under several tilings.
fn sweep_tilings(ctx: &Context, s: &SparseStructure, peak: f64, runs: usize, filter: Option<&str>) -> Result<()> {
    let sg = ctx.info().subgroup_size;
    let fill = |t: &Tensor| -> Result<()> {
        let mut r = ctx.recorder("init");
        r.fill(&t.view, 0x3c23_d70a)?;
        r.finish()?.run()
    };
    println!("\n{:<30} {:>14} {:>9} {:>9} {:>6}", "conv (depth, map, C_in->C_out)", "tiling", "ms", "GFLOP/s", "%FMA");
    for (depth, kind, cin, cout) in [
        (7, MapKind::Same, 32, 32),
        (6, MapKind::Down, 32, 32),
        (6, MapKind::Same, 64, 64),
        (5, MapKind::Same, 128, 128),
        (4, MapKind::Same, 256, 256),
        (3, MapKind::Same, 512, 256),
        (7, MapKind::Same, 32, 1),
        (7, MapKind::Same, 8, 8),
        (6, MapKind::Same, 16, 16),
    ] {
        let level = s.level(depth)?;
        let src = match kind {
            MapKind::Same => level,
            MapKind::Down => s.level(depth + 1)?,
            MapKind::Up => s.level(depth - 1)?,
        };
        let x = ctx.tensor(&[src.count, cin], DType::F32, "x")?;
        let wt = ctx.tensor(&[TAPS, cin, cout], DType::F32, "w")?;
        let out = ctx.tensor(&[level.count, cout], DType::F32, "out")?;
        fill(&x)?;
        fill(&wt)?;
        let conv = SparseConv {
            map: Some(level.map(kind)?),
            valid_taps: Some(level.valid_taps[kind as usize]),
            ..Default::default()
        };
        for (wgs, tm, tj) in [
            (8, 16, 1),
            (8, 16, 2),
            (8, 16, 4),
            (8, 32, 1),
            (8, 32, 2),
            (8, 32, 4),
            (8, 64, 1),
            (8, 64, 2),
            (4, 32, 4),
            (4, 8, 4),
            (4, 8, 2),
            (8, 8, 4),
            (8, 8, 8),
            (4, 8, 8),
            (8, 16, 8),
        ] {
            let tm = tm.min((cout as u32).next_power_of_two());
            let tiling = SparseTiling { wg: wgs * sg, tm, tj };
            let name = format!("d{depth} {kind:?} {cin}->{cout} wg{} tm{tm} tj{tj}", wgs * sg);
            if filter.is_some_and(|f| !name.contains(f)) {
                continue;
            }
            let mut rec = ctx.recorder("sweep");
            sparse_conv_tiled(&mut rec, &conv, SparseInput::plain(&x), &wt, &out, tiling)?;
            let g = rec.finish()?;
            let ms = lasvk_benches::best_gpu_ms(&g, runs)?;
            let flops: u64 = g.timings()?.iter().map(|t| t.flops).sum();
            let gf = flops as f64 / (ms * 1e6);
            println!(
                "{:<30} {:>14} {ms:>9.2} {gf:>9.2} {:>5.1}%",
                format!("d{depth} {kind:?} {cin}->{cout}"),
                format!("wg{} tm{tm} tj{tj}", wgs * sg),
                100.0 * gf / peak
            );
        }
    }
    Ok(())
}

/// Wall time per dispatch of a chain of tiny dependent dispatches (the fixed cost a graph pays
/// per kernel, outside the GPU timestamps).
fn dispatch_overhead(ctx: &Context, s: &SparseStructure, runs: usize) -> Result<()> {
    let level = s.level(4)?;
    let coarse = s.level(3)?;
    let x = ctx.tensor(&[coarse.count, 4], DType::F32, "x")?;
    let y = ctx.tensor(&[level.count, 4], DType::F32, "y")?;
    for count in [1usize, 100] {
        let mut rec = ctx.recorder("overhead");
        for _ in 0..count {
            lasvk_engine::ops::sparse_norm::sparse_upsample(&mut rec, level.parent.as_ref().unwrap(), &x, &y)?;
        }
        let g = rec.finish()?;
        let gpu = lasvk_benches::best_gpu_ms(&g, runs)?;
        let mut plain = ctx.recorder("overhead, no timestamps").timestamps(false);
        for _ in 0..count {
            lasvk_engine::ops::sparse_norm::sparse_upsample(&mut plain, level.parent.as_ref().unwrap(), &x, &y)?;
        }
        let plain = plain.finish()?;
        let best_wall = |g: &lasvk_engine::CommandGraph| -> Result<f64> {
            let mut wall = f64::INFINITY;
            for _ in 0..runs {
                let t0 = Instant::now();
                g.run()?;
                wall = wall.min(t0.elapsed().as_secs_f64() * 1e3);
            }
            Ok(wall)
        };
        let (wall, wall_plain) = (best_wall(&g)?, best_wall(&plain)?);
        println!(
            "{count:>4} dispatches: wall {wall:.2} ms, GPU {gpu:.2} ms, wall per dispatch {:.3} ms; \
             without timestamps: wall {wall_plain:.2} ms, {:.3} ms per dispatch",
            wall / count as f64,
            wall_plain / count as f64
        );
    }
    Ok(())
}

/// Executed / valid taps of the 3x3x3 convs per level for 32-row tiles (a tile runs a tap for
/// all its rows when any row has it), in the structure's row order and with rows sorted by
/// neighbour mask within windows of W rows (stable, so spatial order survives inside a mask).
fn tap_waste(ctx: &Context, s: &SparseStructure, input: &str) -> Result<()> {
    const TILE: usize = 32;
    let ratio = |masks: &[u32], order: &[usize]| -> f64 {
        let valid: u64 = masks.iter().map(|m| u64::from(m.count_ones())).sum();
        let executed: u64 = order
            .chunks(TILE)
            .map(|t| u64::from(t.iter().fold(0u32, |a, &r| a | masks[r]).count_ones()) * TILE as u64)
            .sum();
        executed as f64 / valid.max(1) as f64
    };
    println!("\n{input}: executed / valid taps, {TILE}-row tiles (Same maps)");
    println!(
        "{:<6} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "depth", "rows", "natural", "W=256", "W=1024", "W=8192", "global"
    );
    for level in &s.levels {
        let map = ctx.read_u32(&level.neighbors)?;
        let masks: Vec<u32> = map
            .chunks_exact(TAPS)
            .map(|row| row.iter().enumerate().fold(0u32, |m, (k, &v)| if v as i32 >= 0 { m | 1 << k } else { m }))
            .collect();
        let natural: Vec<usize> = (0..masks.len()).collect();
        let windowed = |w: usize| -> Vec<usize> {
            let mut o = natural.clone();
            for chunk in o.chunks_mut(w) {
                chunk.sort_by_key(|&r| masks[r]);
            }
            o
        };
        println!(
            "{:<6} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
            level.depth,
            masks.len(),
            ratio(&masks, &natural),
            ratio(&masks, &windowed(256)),
            ratio(&masks, &windowed(1024)),
            ratio(&masks, &windowed(8192)),
            ratio(&masks, &windowed(usize::MAX))
        );
    }
    Ok(())
}
