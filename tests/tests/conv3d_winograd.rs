//! Winograd F(2x2x2, 3x3x3) convs (`conv3d_winograd`, fused, and `conv3d_winograd_gemm`, three
//! stages in z slabs, also with F(4x4x4, 3x3x3) weights): against a plain f64 direct convolution
//! written here and against the direct kernels (`conv3d_fused`, built-in choice), on odd and
//! even extents, batch > 1, the skip concat, bias and residual, every tiling, and every
//! (C_in, C_out) of the occupancy U-Nets' stride-1 k3 convs; outputs NaN-poisoned. The
//! cooperative-matrix products (`conv3d_winograd_coop`) are checked where the device has them
//! and refused with a clear error where it does not (lavapipe).

use lasvk_engine::ops::conv3d::{conv3d_fused, pad_weight_rows, padded_shape, Conv3d, ConvInput, ConvKernel};
use lasvk_engine::ops::conv3d_winograd::{
    conv3d_winograd, transform_weights, transform_weights_of, transformed_shape, transformed_shape_of, WinogradTile,
    WinogradTiling,
};
use lasvk_engine::ops::conv3d_winograd_gemm::{conv3d_winograd_coop, conv3d_winograd_gemm, GemmTiling, COOP_TOLERANCE};
use lasvk_graph::occupancy_unet::OccupancyConfig;
use lasvk_tests::{assert_close_global, Gpu, Rng};

/// max |out - ref| / max |ref|. The transforms add up to 8 inputs (B^T) and 27 weights (G, in
/// f64 at load) before the f32 products, and A^T sums 27 products: measured <= 1.2e-6 here on
/// the cases below, against 1e-5 for the direct kernels.
const TOL: f64 = 1e-5;

/// The same for F(4x4x4, 3x3x3): its transforms multiply by up to 8 (A^T) and 5 (B^T) per axis,
/// so its rounding error is about 10x F(2)'s (measured <= 2e-5 on the official layer shapes with
/// their weight scale, docs/PERFORMANCE.md); the f32 tolerance of the ops.
const TOL_F4: f64 = 1e-4;

/// out = bias + residual + conv3d_k3s1p1(concat(x, x2), w), accumulated in f64.
#[allow(clippy::too_many_arguments)]
fn reference(
    x: &[f32],
    x2: &[f32],
    w: &[f32],
    bias: Option<&[f32]>,
    residual: Option<&[f32]>,
    [b, c1, c2, cout]: [usize; 4],
    [d, h, wd]: [usize; 3],
) -> Vec<f32> {
    let cin = c1 + c2;
    let s = d * h * wd;
    let input = |n: usize, c: usize, z: usize, y: usize, xx: usize| -> f64 {
        let i = (z * h + y) * wd + xx;
        f64::from(if c < c1 { x[(n * c1 + c) * s + i] } else { x2[(n * c2 + c - c1) * s + i] })
    };
    let mut out = Vec::with_capacity(b * cout * s);
    for n in 0..b {
        for co in 0..cout {
            for z in 0..d {
                for y in 0..h {
                    for xx in 0..wd {
                        let mut acc = bias.map_or(0.0, |bv| f64::from(bv[co]));
                        for ci in 0..cin {
                            for kd in 0..3 {
                                let Some(iz) = (z + kd).checked_sub(1).filter(|&v| v < d) else { continue };
                                for kh in 0..3 {
                                    let Some(iy) = (y + kh).checked_sub(1).filter(|&v| v < h) else { continue };
                                    for kw in 0..3 {
                                        let Some(ix) = (xx + kw).checked_sub(1).filter(|&v| v < wd) else { continue };
                                        let wv = f64::from(w[((co * cin + ci) * 3 + kd) * 9 + kh * 3 + kw]);
                                        acc += wv * input(n, ci, iz, iy, ix);
                                    }
                                }
                            }
                        }
                        let o = ((n * cout + co) * d + z) * h * wd + y * wd + xx;
                        out.push((acc + residual.map_or(0.0, |r| f64::from(r[o]))) as f32);
                    }
                }
            }
        }
    }
    out
}

/// One case: (B, C1, C2, C_out, D, H, W, bias, residual), every tiling in `tilings` and
/// `gemm` (the three-stage variant); also the direct kernel on the same inputs.
#[allow(clippy::type_complexity)]
fn check(
    gpu: &Gpu,
    rng: &mut Rng,
    case: (usize, usize, usize, usize, usize, usize, usize, bool, bool),
    tilings: &[WinogradTiling],
    gemm: &[GemmTiling],
) {
    let (b, c1, c2, cout, d, h, w, with_bias, with_res) = case;
    let s = d * h * w;
    let cin = c1 + c2;
    let x = rng.vec(b * c1 * s, 1.0);
    let x2 = rng.vec(b * c2 * s, 1.0);
    let wt = rng.vec(cout * cin * 27, 0.5);
    let bias = rng.vec(cout, 1.0);
    let res = rng.vec(b * cout * s, 1.0);
    let out_shape = [b, cout, d, h, w];
    let want = reference(
        &x,
        &x2,
        &wt,
        with_bias.then_some(&bias[..]),
        with_res.then_some(&res[..]),
        [b, c1, c2, cout],
        [d, h, w],
    );
    let tx = gpu.upload(&x, &[b, c1, d, h, w], "x");
    let tx2 = (c2 > 0).then(|| gpu.upload(&x2, &[b, c2, d, h, w], "skip"));
    let tb = gpu.upload(&bias, &[cout], "bias");
    let tr = gpu.upload(&res, &out_shape, "residual");
    let input = ConvInput { x: &tx, x2: tx2.as_ref(), upsample: false };
    // The transform accepts both weight layouts; they must agree exactly.
    let u = transform_weights(&wt, cout, cin).unwrap();
    assert_eq!(u, transform_weights(&pad_weight_rows(&wt, cout, cin).unwrap(), cout, cin).unwrap());
    let tu = gpu.upload(&u, &transformed_shape(cout, cin), "transformed");
    let what = format!("winograd {out_shape:?} c1={c1} c2={c2} bias={with_bias} res={with_res}");
    for &tiling in tilings {
        let out = gpu.poisoned(&out_shape, "out");
        let mut rec = gpu.ctx().recorder("winograd");
        conv3d_winograd(&mut rec, input, &tu, with_bias.then_some(&tb), with_res.then_some(&tr), &out, tiling).unwrap();
        rec.finish().unwrap().run().unwrap();
        assert_close_global(&format!("{what} {tiling:?}"), &gpu.read(&out), &want, TOL);
    }
    let u4 = transform_weights_of(WinogradTile::F4, &wt, cout, cin).unwrap();
    let padded = pad_weight_rows(&wt, cout, cin).unwrap();
    assert_eq!(u4, transform_weights_of(WinogradTile::F4, &padded, cout, cin).unwrap());
    let tu4 = gpu.upload(&u4, &transformed_shape_of(WinogradTile::F4, cout, cin), "transformed f4");
    for &tiling in gemm {
        for (weights, tol) in [(&tu, TOL), (&tu4, TOL_F4)] {
            let out = gpu.poisoned(&out_shape, "gemm out");
            let mut rec = gpu.ctx().recorder("winograd gemm");
            let (bias_t, res_t) = (with_bias.then_some(&tb), with_res.then_some(&tr));
            conv3d_winograd_gemm(&mut rec, input, weights, bias_t, res_t, &out, tiling).unwrap();
            rec.finish().unwrap().run().unwrap();
            let tile = if tol == TOL { "F(2)" } else { "F(4)" };
            assert_close_global(&format!("gemm {tile} {what} {tiling:?}"), &gpu.read(&out), &want, tol);
        }
    }
    // The direct kernel (built-in choice, padded rows as the U-Nets store them) on the same inputs.
    let tw = gpu.upload(&pad_weight_rows(&wt, cout, cin).unwrap(), &padded_shape(cout, cin), "weight");
    let out = gpu.poisoned(&out_shape, "direct out");
    let mut rec = gpu.ctx().recorder("direct");
    let kernel = ConvKernel::for_shape(gpu.ctx().info(), cout);
    let (bias_t, res_t) = (with_bias.then_some(&tb), with_res.then_some(&tr));
    conv3d_fused(&mut rec, Conv3d::K3, input, &tw, bias_t, res_t, &out, kernel).unwrap();
    rec.finish().unwrap().run().unwrap();
    assert_close_global(&format!("direct {what}"), &gpu.read(&out), &want, TOL);
}

fn default_tiling(gpu: &Gpu, cout: usize) -> WinogradTiling {
    WinogradTiling::for_shape(gpu.ctx().info().subgroup_size, cout)
}

fn default_gemm(gpu: &Gpu, cout: usize) -> GemmTiling {
    GemmTiling::for_shape(gpu.ctx().info().subgroup_size, cout)
}

#[test]
fn winograd_matches_reference_on_odd_shapes() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("winograd_matches_reference_on_odd_shapes");
    let sg = gpu.ctx().info().subgroup_size;
    // Channel tiles 1..32 (partial last tiles), one- to 8-subgroup groups.
    let tilings: Vec<WinogradTiling> = [(8 * sg, 1), (sg, 3), (2 * sg, 8), (8 * sg, 16), (8 * sg, 32)]
        .into_iter()
        .map(|(wg, tm)| WinogradTiling { wg, tm })
        .collect();
    // The three-stage variant: a partial and a whole channel tile, one- and 8-subgroup groups,
    // one slab for the whole volume and one z plane of tiles a slab (1-byte budget: scratch
    // reuse across slabs and batch elements).
    // A 96 KiB budget: slabs of one or two z planes of tiles with a partial last slab (the
    // 36-tile F(4) case), and F(2) slabs of a plane of 80 tiles (two blocks, one partial).
    // A 4 MiB budget: the 32^3 case's slabs hold 512 F(4) and 4096 F(2) tiles (16 tiles a lane
    // in the products, as slabs of 4 subgroups' worth of such lanes take them).
    let gemm: Vec<GemmTiling> = [(8 * sg, 16, 1 << 20), (sg, 3, 1), (2 * sg, 8, 96 << 10), (8 * sg, 32, 4 << 20)]
        .into_iter()
        .map(|(wg, tm, slab_bytes)| GemmTiling { wg, tm, slab_bytes })
        .collect();
    let cases = [
        // Odd extents, batch > 1, bias and residual.
        (2, 3, 0, 5, 5, 7, 9, true, true),
        (3, 4, 0, 3, 1, 1, 1, true, false),
        (1, 2, 0, 7, 2, 3, 1, false, true),
        (2, 9, 0, 6, 4, 6, 8, false, false),
        // The skip concat (partial channel slices on both inputs).
        (2, 5, 11, 6, 3, 5, 4, true, true),
        // Rows of whole tile quads (W % 8 == 0 for F(2), W % 16 == 0 for F(4): the vec4
        // transforms), odd D and H.
        (2, 5, 11, 6, 3, 5, 8, true, true),
        (3, 8, 0, 9, 3, 1, 16, true, true),
        (2, 3, 2, 5, 5, 6, 32, true, true),
        // Slabs of more than one 64-tile block of the scratch layout, not a whole number of
        // blocks: F(4) 3 x 3 x 8 = 72 tiles (quads, then single tiles), 3 x 3 x 4 = 36 (one
        // block); F(2) 400, 450 and 200 tiles.
        (2, 3, 2, 4, 9, 10, 32, true, true),
        (1, 3, 0, 5, 9, 12, 30, false, true),
        (1, 2, 0, 3, 9, 10, 16, true, false),
        // Slabs large enough for 16 tiles a product lane: F(2) 500 tiles (1 MiB), F(4) 512
        // tiles and F(2) 4096 (4 MiB).
        (1, 3, 2, 5, 10, 10, 40, true, true),
        (2, 3, 0, 4, 32, 32, 32, true, false),
        // The input end: (x, self_cond), 1 + 1 channels -> 32.
        (2, 1, 1, 32, 5, 4, 6, true, false),
        // The output end: 32 -> 1.
        (2, 32, 0, 1, 6, 5, 7, true, false),
    ];
    for case in cases {
        check(&gpu, &mut rng, case, &tilings, &gemm);
    }
    gpu.finish();
}

/// Every (C_in, C_out) of the stride-1 k3 convs of the official occupancy U-Nets (category,
/// sketch; the unconditional one has the same convs) and of a bundled-size one (R 32, base 8),
/// batch 2, odd extents; the default tiling of each.
#[test]
fn winograd_matches_reference_for_model_channels() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("winograd_matches_reference_for_model_channels");
    let official = OccupancyConfig::official_category();
    let configs = [
        OccupancyConfig { text: false, sketch: true, ..official.clone() },
        OccupancyConfig { image_size: 32, base_channels: 8, ..official.clone() },
        official,
    ];
    let mut pairs: Vec<(usize, usize)> = configs
        .iter()
        .flat_map(|c| c.parameters().unwrap())
        .filter(|(name, shape)| {
            shape.len() == 5 && shape[2] == 3 && !name.contains(".3.op") && !name.contains(".3.conv")
        })
        .map(|(_, shape)| (shape[1], shape[0]))
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    assert!(pairs.contains(&(2, 32)) && pairs.contains(&(32, 1)) && pairs.contains(&(256, 256)), "{pairs:?}");
    for (cin, cout) in pairs {
        // The input conv reads (x, self_cond) as a concat; wide layers on a small volume.
        let c2 = if cin == 2 { 1 } else { 0 };
        // Wide layers with whole tile quads (W % 8 == 0), the others with partial ones.
        let (d, h, w) = if cin * cout > 4096 { (2, 3, 8) } else { (3, 4, 5) };
        let mut gemm = default_gemm(&gpu, cout);
        gemm.slab_bytes = 1;
        check(
            &gpu,
            &mut rng,
            (2, cin - c2, c2, cout, d, h, w, true, cin == cout),
            &[default_tiling(&gpu, cout)],
            &[gemm],
        );
    }
    gpu.finish();
}

/// Bad inputs: one clear error each, no dispatch.
#[test]
fn winograd_rejects_bad_inputs() {
    let gpu = Gpu::new();
    let x = gpu.upload(&[0.0; 2 * 8], &[1, 2, 2, 2, 2], "x");
    let u = gpu.upload(&vec![0.0; 64 * 3 * 2], &transformed_shape(3, 2), "u");
    let wrong_u = gpu.upload(&vec![0.0; 64 * 3 * 4], &transformed_shape(3, 4), "u4");
    let out = gpu.poisoned(&[1, 3, 2, 2, 2], "out");
    let tiling = default_tiling(&gpu, 3);
    let mut rec = gpu.ctx().recorder("bad");
    let up = ConvInput { x: &x, x2: None, upsample: true };
    let err = conv3d_winograd(&mut rec, up, &u, None, None, &out, tiling).unwrap_err().to_string();
    assert!(err.contains("upsampled"), "{err}");
    let err =
        conv3d_winograd(&mut rec, ConvInput::plain(&x), &wrong_u, None, None, &out, tiling).unwrap_err().to_string();
    assert!(err.contains("u4"), "{err}");
    let bad = WinogradTiling { wg: 3, tm: 4 };
    let err = conv3d_winograd(&mut rec, ConvInput::plain(&x), &u, None, None, &out, bad).unwrap_err().to_string();
    assert!(err.contains("tiling"), "{err}");
    assert!(transform_weights(&[0.0; 5], 1, 1).is_err());
    // The fused kernel has no F(4) variant.
    let u4 = gpu.upload(&vec![0.0; 216 * 3 * 2], &transformed_shape_of(WinogradTile::F4, 3, 2), "u f4");
    let err = conv3d_winograd(&mut rec, ConvInput::plain(&x), &u4, None, None, &out, tiling).unwrap_err().to_string();
    assert!(err.contains("F(2)") && err.contains("u f4"), "{err}");
    drop(rec);
    drop((x, u, u4, wrong_u, out));
    gpu.finish();
}

/// The tuner offers the Winograd kernel when given transformed weights, checks it against the
/// reference variant (so it appears among the timed, not the rejected, variants) and the tuned
/// conv matches the f64 reference whichever variant won.
#[test]
fn winograd_is_a_checked_tuning_candidate() {
    use lasvk_engine::ops::conv3d_tune::conv3d_tuned;
    use lasvk_engine::tuning::{TuneMode, TuningConfig};
    let dir = std::env::temp_dir().join(format!("lasvk-winograd-tuning-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = lasvk_engine::EngineConfig {
        validation: true,
        device: std::env::var("LASVK_TEST_DEVICE").ok().map(|s| s.parse().unwrap()),
        pipeline_cache: None,
        tuning: TuningConfig { mode: Some(TuneMode::Tune), path: Some(dir.join("tuning.json")) },
    };
    let ctx = lasvk_engine::Context::new(&config).unwrap();
    let mut rng = Rng::fresh("winograd_is_a_checked_tuning_candidate");
    let (b, cin, cout, [d, h, w]) = (2, 6, 5, [3, 4, 8]);
    let x = rng.vec(b * cin * d * h * w, 1.0);
    let wt = rng.vec(cout * cin * 27, 0.5);
    let bias = rng.vec(cout, 1.0);
    let res = rng.vec(b * cout * d * h * w, 1.0);
    {
        let tx = ctx.upload(&x, &[b, cin, d, h, w], "x").unwrap();
        let tw = ctx.upload(&pad_weight_rows(&wt, cout, cin).unwrap(), &padded_shape(cout, cin), "w").unwrap();
        let tu = ctx.upload(&transform_weights(&wt, cout, cin).unwrap(), &transformed_shape(cout, cin), "u").unwrap();
        let tb = ctx.upload(&bias, &[cout], "bias").unwrap();
        let tr = ctx.upload(&res, &[b, cout, d, h, w], "res").unwrap();
        let out = ctx.tensor(&[b, cout, d, h, w], lasvk_engine::DType::F32, "out").unwrap();
        ctx.poison(&out).unwrap();
        let mut rec = ctx.recorder("tuned winograd");
        conv3d_tuned(&mut rec, Conv3d::K3, ConvInput::plain(&tx), &tw, Some(&tu), Some(&tb), Some(&tr), &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let want = reference(&x, &[], &wt, Some(&bias), Some(&res), [b, cin, 0, cout], [d, h, w]);
        assert_close_global("tuned conv", &ctx.read(&out).unwrap(), &want, TOL);
        let entries = ctx.tuning().entries();
        let entry = entries.values().next().unwrap();
        assert!(entry.times_ms.iter().any(|(n, _)| n.starts_with("winograd")), "winograd timed: {entry:?}");
        assert!(entry.rejected.is_empty(), "no correct variant rejected: {entry:?}");
        // Winograd weights for a stride-2 conv are refused with a clear error.
        let small = ctx.tensor(&[b, cout, 2, 2, 4], lasvk_engine::DType::F32, "small").unwrap();
        let mut rec = ctx.recorder("bad");
        let err = conv3d_tuned(&mut rec, Conv3d::K3S2, ConvInput::plain(&tx), &tw, Some(&tu), None, None, &small)
            .unwrap_err()
            .to_string();
        assert!(err.contains("Winograd"), "{err}");
    }
    let messages = ctx.take_validation_messages();
    assert!(messages.is_empty(), "validation messages: {messages:?}");
    ctx.shutdown().unwrap();
    let _ = std::fs::remove_dir_all(&dir);
}

/// A small occupancy U-Net loaded in `TuneMode::Tune` stores Winograd weights (counted with the
/// derived ones), tunes its convs with the Winograd candidates on offer, and its forward
/// matches the same weights' forward with the built-in kernels only.
#[test]
fn tuned_occupancy_unet_matches_the_builtin_forward() {
    use lasvk_engine::tuning::{TuneMode, TuningConfig};
    use lasvk_graph::occupancy_unet::{OccupancyForward, OccupancyWeights};
    let dir = std::env::temp_dir().join(format!("lasvk-winograd-unet-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let config = OccupancyConfig {
        image_size: 8,
        base_channels: 8,
        attention_resolutions: vec![],
        text: false,
        ..OccupancyConfig::official_category()
    };
    let mut rng = Rng::fresh("tuned_occupancy_unet_matches_the_builtin_forward");
    let params: Vec<(String, Vec<usize>, Vec<f32>)> = config
        .parameters()
        .unwrap()
        .into_iter()
        .map(|(n, shape)| {
            let v = rng.vec(shape.iter().product(), 0.2);
            (n, shape, v)
        })
        .collect();
    let (b, r) = (2, 8);
    let x = rng.vec(b * r * r * r, 1.0);
    let sc = rng.vec(b * r * r * r, 1.0);
    let log_snr = [1.5f32, -0.5];
    let mut outputs = Vec::new();
    for mode in [TuneMode::Builtin, TuneMode::Tune] {
        let engine = lasvk_engine::EngineConfig {
            validation: true,
            device: std::env::var("LASVK_TEST_DEVICE").ok().map(|s| s.parse().unwrap()),
            pipeline_cache: None,
            tuning: TuningConfig { mode: Some(mode), path: Some(dir.join("tuning.json")) },
        };
        let ctx = lasvk_engine::Context::new(&engine).unwrap();
        {
            let source = |name: &str| params.iter().find(|(n, _, _)| n == name).map(|(_, s, v)| (v.clone(), s.clone()));
            let weights = OccupancyWeights::load(&ctx, config.clone(), source).unwrap();
            let (_, derived) = weights.bytes();
            if mode == TuneMode::Tune {
                // Winograd weights: 64 floats per (C_in, C_out) of every stride-1 k3 conv.
                let pairs: usize = config
                    .parameters()
                    .unwrap()
                    .iter()
                    .filter(|(n, s)| {
                        s.len() == 5 && s[2] == 3 && !n.ends_with(".3.op.weight") && !n.ends_with(".3.conv.weight")
                    })
                    .map(|(_, s)| s[0] * s[1])
                    .sum();
                assert!(derived >= 4 * 64 * pairs as u64, "derived {derived} B for {pairs} channel pairs");
            }
            let fwd = OccupancyForward::record(&ctx, &weights, b).unwrap();
            outputs.push(fwd.run(&ctx, &x, &sc, &log_snr, None).unwrap());
            if mode == TuneMode::Tune {
                let entries = ctx.tuning().entries();
                assert!(
                    entries.values().any(|e| e.times_ms.iter().any(|(n, _)| n.starts_with("winograd"))),
                    "a Winograd candidate was timed"
                );
                assert!(entries.values().all(|e| e.rejected.is_empty()), "no correct variant rejected: {entries:?}");
            }
        }
        let messages = ctx.take_validation_messages();
        assert!(messages.is_empty(), "validation messages: {messages:?}");
        ctx.shutdown().unwrap();
    }
    assert_close_global("tuned U-Net forward", &outputs[1], &outputs[0], 1e-4);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Without tuning, a conv whose shape is in the built-in Winograd table (8^3 256 -> 256 with F(2)
/// weights, 16^3 64 -> 64 with F(4) ones) and whose Winograd weights are given runs the
/// three-stage Winograd conv on CPU drivers (the direct kernel elsewhere), and matches the direct
/// kernel within the tuner's tolerance.
#[test]
fn builtin_table_picks_the_three_stage_winograd_conv() {
    use lasvk_engine::ops::conv3d_tune::conv3d_tuned;
    use lasvk_engine::tuning::{TuneMode, TuningConfig};
    let config = lasvk_engine::EngineConfig {
        validation: true,
        device: std::env::var("LASVK_TEST_DEVICE").ok().map(|s| s.parse().unwrap()),
        pipeline_cache: None,
        tuning: TuningConfig { mode: Some(TuneMode::Builtin), path: None },
    };
    let ctx = lasvk_engine::Context::new(&config).unwrap();
    let mut rng = Rng::fresh("builtin_table_picks_the_three_stage_winograd_conv");
    for (c, r, tile) in [(256, 8, WinogradTile::F2), (64, 16, WinogradTile::F4)] {
        let b = 1;
        let shape = [b, c, r, r, r];
        let x = rng.vec(b * c * r * r * r, 1.0);
        let wt = rng.vec(c * c * 27, 0.05);
        let bias = rng.vec(c, 1.0);
        let tx = ctx.upload(&x, &shape, "x").unwrap();
        let tw = ctx.upload(&pad_weight_rows(&wt, c, c).unwrap(), &padded_shape(c, c), "w").unwrap();
        let u = transform_weights_of(tile, &wt, c, c).unwrap();
        let tu = ctx.upload(&u, &transformed_shape_of(tile, c, c), "u").unwrap();
        let tb = ctx.upload(&bias, &[c], "bias").unwrap();
        let mut outputs = Vec::new();
        let mut labels = Vec::new();
        for transformed in [None, Some(&tu)] {
            let out = ctx.tensor(&shape, lasvk_engine::DType::F32, "out").unwrap();
            ctx.poison(&out).unwrap();
            let mut rec = ctx.recorder("builtin conv");
            conv3d_tuned(&mut rec, Conv3d::K3, ConvInput::plain(&tx), &tw, transformed, Some(&tb), None, &out).unwrap();
            let graph = rec.finish().unwrap();
            graph.run().unwrap();
            labels.push(graph.timings().unwrap().iter().map(|t| t.label.clone()).collect::<Vec<_>>().join("; "));
            outputs.push(ctx.read(&out).unwrap());
        }
        let cpu = ctx.info().kind == lasvk_engine::DeviceKind::Cpu && ctx.info().has_shuffle_kernels();
        assert!(!labels[0].contains("winograd"), "{}", labels[0]);
        assert_eq!(labels[1].contains("winograd-gemm"), cpu, "{}", labels[1]);
        assert_eq!(labels[1].contains("winograd-gemm f4"), cpu && tile == WinogradTile::F4, "{}", labels[1]);
        assert_close_global(&format!("built-in Winograd {tile:?} vs direct"), &outputs[1], &outputs[0], 1e-4);
    }
    let messages = ctx.take_validation_messages();
    assert!(messages.is_empty(), "validation messages: {messages:?}");
    ctx.shutdown().unwrap();
}

/// The cooperative-matrix products: on devices with VK_KHR_cooperative_matrix (16x16x16 f16,
/// f32 accumulation) against the f64 reference at `COOP_TOLERANCE` on odd extents, batch > 1,
/// partial 16-channel and 64-tile blocks, the skip concat, bias and residual, and two slab
/// sizes; elsewhere refused with an unsupported-device error, recording nothing.
#[test]
fn winograd_coop_matches_reference_or_is_refused() {
    let gpu = Gpu::new();
    let ctx = gpu.ctx();
    let mut rng = Rng::fresh("winograd_coop_matches_reference_or_is_refused");
    let cases = [
        (2, 3, 0, 5, 5, 7, 9, true, true),
        (2, 5, 11, 6, 3, 5, 8, true, true),
        (1, 40, 0, 33, 4, 6, 10, false, true),
        (2, 1, 1, 32, 5, 4, 6, true, false),
        (2, 32, 0, 1, 6, 5, 7, true, false),
    ];
    for (b, c1, c2, cout, d, h, w, with_bias, with_res) in cases {
        let (s, cin) = (d * h * w, c1 + c2);
        let x = rng.vec(b * c1 * s, 1.0);
        let x2 = rng.vec(b * c2 * s, 1.0);
        let wt = rng.vec(cout * cin * 27, 0.5);
        let bias = rng.vec(cout, 1.0);
        let res = rng.vec(b * cout * s, 1.0);
        let out_shape = [b, cout, d, h, w];
        let tx = gpu.upload(&x, &[b, c1, d, h, w], "x");
        let tx2 = (c2 > 0).then(|| gpu.upload(&x2, &[b, c2, d, h, w], "skip"));
        let tb = gpu.upload(&bias, &[cout], "bias");
        let tr = gpu.upload(&res, &out_shape, "residual");
        let input = ConvInput { x: &tx, x2: tx2.as_ref(), upsample: false };
        let tu = gpu.upload(&transform_weights(&wt, cout, cin).unwrap(), &transformed_shape(cout, cin), "u");
        let (bias_t, res_t) = (with_bias.then_some(&tb), with_res.then_some(&tr));
        if !ctx.info().cooperative_matrix {
            let out = gpu.poisoned(&out_shape, "coop out");
            let mut rec = ctx.recorder("coop");
            let err = conv3d_winograd_coop(&mut rec, input, &tu, bias_t, res_t, &out, 1 << 20).unwrap_err().to_string();
            assert!(err.contains("unsupported device") && err.contains("cooperative_matrix"), "{err}");
            assert_eq!(rec.finish().unwrap().dispatch_count(), 0);
            eprintln!("{}: no VK_KHR_cooperative_matrix: only the refusal checked", ctx.info().name);
            break;
        }
        let want =
            reference(&x, &x2, &wt, bias_t.map(|_| &bias[..]), res_t.map(|_| &res[..]), [b, c1, c2, cout], [d, h, w]);
        for slab_bytes in [1 << 20, 1] {
            let out = gpu.poisoned(&out_shape, "coop out");
            let mut rec = ctx.recorder("coop");
            conv3d_winograd_coop(&mut rec, input, &tu, bias_t, res_t, &out, slab_bytes).unwrap();
            rec.finish().unwrap().run().unwrap();
            let what = format!("coop {out_shape:?} c1={c1} c2={c2} slab={slab_bytes}");
            assert_close_global(&what, &gpu.read(&out), &want, COOP_TOLERANCE);
        }
    }
    gpu.finish();
}

/// The tuner offers the cooperative-matrix variant only for f16 weights with Winograd weights
/// on devices that have the extension: never on this one unless it reports it.
#[test]
fn coop_variant_is_a_candidate_only_where_the_device_has_it() {
    use lasvk_engine::ops::conv3d_tune::candidate_names;
    let gpu = Gpu::new();
    let coop = |names: Vec<String>| names.iter().any(|n| n.contains("coop"));
    let here = gpu.ctx().info().clone();
    assert_eq!(coop(candidate_names(&here, 32, false, true, true)), here.cooperative_matrix);
    let mut with = here.clone();
    with.cooperative_matrix = true;
    let mut without = here;
    without.cooperative_matrix = false;
    for (cout, folded) in [(1, false), (32, false), (64, true)] {
        assert!(coop(candidate_names(&with, cout, folded, true, true)));
        assert!(!coop(candidate_names(&with, cout, folded, true, false)), "f32 weights: no coop");
        assert!(!coop(candidate_names(&with, cout, folded, false, true)), "no Winograd weights: no coop");
        assert!(!coop(candidate_names(&without, cout, folded, true, true)));
    }
    gpu.finish();
}

/// The cooperative-matrix kernel is in the registry like every other: validated at build,
/// layouts reflected (texel inputs, storage output, push constants, workgroup size from its
/// spec constant), and marked as needing the extension.
#[test]
fn coop_kernel_is_reflected_and_marked() {
    use lasvk_engine::kernels::{Access, DescriptorKind, KernelId, LocalDim, TexelFormat};
    let info = KernelId::Conv3dWinogradCoop.info();
    assert!(info.cooperative_matrix);
    let bindings: Vec<_> = info.bindings.iter().map(|b| (b.binding, b.name, b.kind, b.access)).collect();
    assert_eq!(
        bindings,
        [
            (0, "v1", DescriptorKind::Texel(TexelFormat::R32F), Access::Read),
            (1, "u1", DescriptorKind::Texel(TexelFormat::R32F), Access::Read),
            (2, "y1", DescriptorKind::Storage, Access::Write),
        ]
    );
    assert_eq!(info.push_constant_size, 16);
    assert!(matches!(info.local_size[0], LocalDim::Spec(id) if info.spec_constants[0].id == id));
    assert!(KernelId::ALL.iter().filter(|k| k.info().cooperative_matrix).all(|k| *k == KernelId::Conv3dWinogradCoop));
}
