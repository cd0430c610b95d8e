//! Dense Conv3d, every kernel (`conv3d_direct`, `conv3d_igemm` and the `conv3d_row4` variants
//! where the shapes allow them): against the f64 CPU reference
//! (k3 s1 p1, k3 s2 p1, k1, bias, C_in = 2, C_out = 1, batch > 1, odd extents, and the fused
//! concat / upsample / residual composed on the CPU) and against PyTorch fixtures
//! (nn.Conv3d after torch.cat and F.interpolate).

use lasvk_engine::ops::conv3d::{conv3d, conv3d_fused, pad_weight_rows, padded_shape, Conv3d, ConvInput, ConvKernel};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_global, round_f16, Fixture, Gpu, Rng};

/// f32 accumulation over up to 27 * C_in terms against f64.
const TOL: f64 = 1e-5;

/// Every kernel where the device has subgroup shuffles, else the direct one.
fn kernels(gpu: &Gpu, cout: usize) -> Vec<ConvKernel> {
    let mut ks = vec![ConvKernel::Direct];
    if let k @ ConvKernel::Igemm { wg, tm, .. } = ConvKernel::for_shape(gpu.ctx().info(), cout) {
        ks.push(k);
        // A second tiling: one column per lane, channel tile off the channel count.
        ks.push(ConvKernel::Igemm { wg, tm: tm.min(3), tj: 1 });
        // conv3d_igemm where conv3d_row4 would run (a tuning candidate).
        ks.push(ConvKernel::IgemmOnly { wg: wg / 2, tm, tj: 4 });
    }
    ks
}

/// Nearest 2x upsample of (B, C, D, H, W) on the CPU.
fn upsample(x: &[f32], [b, c, d, h, w]: [usize; 5]) -> Vec<f32> {
    let mut out = Vec::with_capacity(x.len() * 8);
    for bc in 0..b * c {
        for i in 0..2 * d {
            for j in 0..2 * h {
                for k in 0..2 * w {
                    out.push(x[((bc * d + i / 2) * h + j / 2) * w + k / 2]);
                }
            }
        }
    }
    out
}

/// Channel concat of two (B, C_i, S) tensors.
fn concat(x: &[f32], c1: usize, x2: &[f32], c2: usize, b: usize, s: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(x.len() + x2.len());
    for n in 0..b {
        out.extend_from_slice(&x[n * c1 * s..(n + 1) * c1 * s]);
        out.extend_from_slice(&x2[n * c2 * s..(n + 1) * c2 * s]);
    }
    out
}

#[test]
fn conv3d_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("conv3d_matches_reference");
    // (B, Cin, Cout, D, H, W, k, stride, pad)
    let cases = [
        (1, 1, 1, 1, 1, 1, 3, 1, 1),
        (2, 2, 32, 8, 8, 8, 3, 1, 1),
        (1, 32, 1, 6, 5, 7, 3, 1, 1),
        (2, 5, 7, 9, 6, 5, 3, 2, 1),
        (3, 8, 8, 8, 8, 8, 3, 2, 1),
        (2, 6, 9, 4, 3, 5, 1, 1, 0),
        (2, 19, 21, 5, 7, 6, 3, 1, 1),
        // conv3d_row4: W % 4 == 0, rows shorter than a subgroup, a partial last subgroup.
        (2, 19, 21, 5, 7, 4, 3, 1, 1),
        (1, 9, 17, 3, 5, 12, 3, 1, 1),
        (2, 16, 16, 8, 8, 8, 3, 1, 1),
        // conv3d_row4 down2 (stride 2, W % 16 == 0): odd D, one and two lanes a row.
        (2, 5, 9, 7, 6, 16, 3, 2, 1),
        (1, 16, 8, 4, 3, 32, 3, 2, 1),
        // conv3d_row4 k1 (W % 8 == 0): a partial channel slice; fewer channels than lanes.
        (2, 13, 10, 3, 2, 8, 1, 1, 0),
        (1, 4, 6, 2, 3, 16, 1, 1, 0),
    ];
    for (b, cin, cout, d, h, w, k, stride, pad) in cases {
        let x = rng.vec(b * cin * d * h * w, 1.0);
        let wt = rng.vec(cout * cin * k * k * k, 0.5);
        let bias = rng.vec(cout, 1.0);
        let p = Conv3d { kernel: k, stride, pad };
        let out_shape = [b, cout, p.out_size(d), p.out_size(h), p.out_size(w)];
        let tx = gpu.upload(&x, &[b, cin, d, h, w], "x");
        let tb = gpu.upload(&bias, &[cout], "bias");
        // f16 weights (texel buffers of R16_SFLOAT) against the reference on the rounded
        // weights: the same f32 tolerance, since only the storage changes.
        // k3 weights also with their rows padded to 4 taps (`pad_weight_rows`).
        let layouts: &[bool] = if k == 3 { &[false, true] } else { &[false] };
        for (with_bias, f16, padded) in [(false, false), (true, false), (true, true)]
            .into_iter()
            .flat_map(|(b, f)| layouts.iter().map(move |&p| (b, f, p)))
        {
            let wt = if f16 { round_f16(&wt) } else { wt.clone() };
            let tw = if padded {
                gpu.upload_weights(&pad_weight_rows(&wt, cout, cin).unwrap(), &padded_shape(cout, cin), "weight", f16)
            } else {
                gpu.upload_weights(&wt, &[cout, cin, k, k, k], "weight", f16)
            };
            let want =
                reference::conv3d(&x, &wt, with_bias.then_some(&bias[..]), [b, cin, cout, d, h, w], [k, stride, pad]);
            for kernel in kernels(&gpu, cout) {
                let out = gpu.poisoned(&out_shape, "out");
                let mut rec = gpu.ctx().recorder("conv3d");
                let input = ConvInput::plain(&tx);
                conv3d_fused(&mut rec, p, input, &tw, with_bias.then_some(&tb), None, &out, kernel).unwrap();
                rec.finish().unwrap().run().unwrap();
                let what = format!("conv3d {out_shape:?} {p:?} bias={with_bias} f16={f16} padded={padded} {kernel:?}");
                assert_close_global(&what, &gpu.read(&out), &want, TOL);
            }
        }
    }
    gpu.finish();
}

/// Concat + upsample + residual, fused on the GPU, composed op by op on the CPU.
#[test]
fn conv3d_fused_stages_match_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("conv3d_fused_stages_match_reference");
    // (B, C1, C2, Cout, d, h, w of the stored input, upsample, k)
    let cases = [
        (2, 8, 8, 12, 3, 4, 2, true, 3),
        (1, 5, 11, 6, 4, 3, 5, false, 3),
        (2, 16, 16, 8, 2, 3, 3, true, 1),
        (2, 5, 11, 6, 3, 5, 8, false, 3),
        // conv3d_row4 up2: stored rows of whole vec4s (one lane per output row; two lanes a
        // row with partial channel slices and a partial last subgroup).
        (2, 8, 8, 12, 3, 2, 4, true, 3),
        (1, 3, 6, 5, 2, 3, 8, true, 3),
        // conv3d_row4 k1 with a skip and a residual.
        (2, 5, 11, 6, 3, 2, 8, false, 1),
    ];
    for (b, c1, c2, cout, d, h, w, up, k) in cases {
        let s = d * h * w;
        let x = rng.vec(b * c1 * s, 1.0);
        let x2 = rng.vec(b * c2 * s, 1.0);
        let cin = c1 + c2;
        let wt = rng.vec(cout * cin * k * k * k, 0.5);
        let p = Conv3d { kernel: k, stride: 1, pad: k / 2 };
        let f = if up { 2 } else { 1 };
        let (ld, lh, lw) = (d * f, h * f, w * f);
        let out_shape = [b, cout, ld, lh, lw];
        let res = rng.vec(out_shape.iter().product(), 1.0);
        let mut cpu_in = concat(&x, c1, &x2, c2, b, s);
        if up {
            cpu_in = upsample(&cpu_in, [b, cin, d, h, w]);
        }
        let want: Vec<f32> = reference::conv3d(&cpu_in, &wt, None, [b, cin, cout, ld, lh, lw], [k, 1, k / 2])
            .iter()
            .zip(&res)
            .map(|(a, r)| a + r)
            .collect();
        let tx = gpu.upload(&x, &[b, c1, d, h, w], "x");
        let tx2 = gpu.upload(&x2, &[b, c2, d, h, w], "skip");
        let tw = gpu.upload(&wt, &[cout, cin, k, k, k], "weight");
        let tr = gpu.upload(&res, &out_shape, "residual");
        // Also with f16 weights (the reference on the rounded weights).
        let wt16 = round_f16(&wt);
        let tw16 = gpu.upload_f16(&wt16, &[cout, cin, k, k, k], "weight f16");
        let want16: Vec<f32> = reference::conv3d(&cpu_in, &wt16, None, [b, cin, cout, ld, lh, lw], [k, 1, k / 2])
            .iter()
            .zip(&res)
            .map(|(a, r)| a + r)
            .collect();
        let twp =
            (k == 3).then(|| gpu.upload(&pad_weight_rows(&wt, cout, cin).unwrap(), &padded_shape(cout, cin), "padded"));
        let twp16 = (k == 3).then(|| {
            gpu.upload_f16(&pad_weight_rows(&wt16, cout, cin).unwrap(), &padded_shape(cout, cin), "padded f16")
        });
        for (kernel, f16, padded) in kernels(&gpu, cout)
            .into_iter()
            .flat_map(|k| [(k, false, false), (k, true, false), (k, false, true), (k, true, true)])
            .filter(|&(_, _, padded)| !padded || k == 3)
        {
            let (tw, want) = match (f16, padded) {
                (false, false) => (&tw, &want),
                (true, false) => (&tw16, &want16),
                (false, true) => (twp.as_ref().unwrap(), &want),
                (true, true) => (twp16.as_ref().unwrap(), &want16),
            };
            let out = gpu.poisoned(&out_shape, "out");
            let mut rec = gpu.ctx().recorder("conv3d fused");
            let input = ConvInput { x: &tx, x2: Some(&tx2), upsample: up };
            conv3d_fused(&mut rec, p, input, tw, None, Some(&tr), &out, kernel).unwrap();
            rec.finish().unwrap().run().unwrap();
            let what = format!("fused {out_shape:?} up={up} f16={f16} padded={padded} {kernel:?}");
            assert_close_global(&what, &gpu.read(&out), want, TOL);
        }
    }
    gpu.finish();
}

/// PyTorch parity: nn.Conv3d on torch.cat / F.interpolate(nearest) inputs, plus a residual.
#[test]
fn conv3d_matches_pytorch() {
    let gpu = Gpu::new();
    let fixture = Fixture::load("conv3d");
    for case in fixture.cases() {
        let load = |key: &str| case.upload(&gpu, key);
        let x = load("x");
        let x2 = case.has("x2").then(|| load("x2"));
        let weight = load("weight");
        let bias = case.has("bias").then(|| load("bias"));
        let residual = case.has("residual").then(|| load("residual"));
        let (want, os) = case.tensor("out");
        let p = Conv3d { kernel: case.usize("k"), stride: case.usize("stride"), pad: case.usize("pad") };
        for kernel in kernels(&gpu, os[1]) {
            let out = gpu.poisoned(&os, "out");
            let mut rec = gpu.ctx().recorder("conv3d");
            let input = ConvInput { x: &x, x2: x2.as_ref(), upsample: case.flag("upsample") };
            conv3d_fused(&mut rec, p, input, &weight, bias.as_ref(), residual.as_ref(), &out, kernel).unwrap();
            rec.finish().unwrap().run().unwrap();
            assert_close_global(&format!("{} {kernel:?}", case.id()), &gpu.read(&out), &want, 1e-4);
        }
    }
    gpu.finish();
}

#[test]
fn conv3d_rejects_wrong_weight_shape() {
    let gpu = Gpu::new();
    let x = gpu.upload(&[0.0; 2 * 27], &[1, 2, 3, 3, 3], "x");
    let w = gpu.upload(&[0.0; 27], &[1, 1, 3, 3, 3], "weight");
    let out = gpu.poisoned(&[1, 1, 3, 3, 3], "out");
    let mut rec = gpu.ctx().recorder("bad");
    let err = conv3d(&mut rec, Conv3d::K3, &x, &w, None, &out).unwrap_err().to_string();
    assert!(err.contains("`weight`") && err.contains("[1, 2, 3, 3, 3]"), "{err}");
    drop(rec);
    drop((x, w, out));
    gpu.finish();
}

/// A nearest-2x upsample folded into the k3 conv (`fold_upsample_weights`, the `fold` row
/// variant) against the unfused pair composed on the CPU: skip concat, residual, bias, f16
/// weights, fewer input channels than lanes, partial channel slices, odd stored extents, batch
/// > 1; shapes whose phase blocks are not whole subgroups fall back to the unfolded conv.
#[test]
fn conv3d_upsample_folded_matches_unfused() {
    use lasvk_engine::kernels::KernelId;
    use lasvk_engine::ops::conv3d::{conv3d_upsample_folded, fold_upsample_weights, folded_shape};
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("conv3d_upsample_folded_matches_unfused");
    let shuffles = gpu.ctx().info().has_shuffle_kernels();
    // (B, C1, C2, Cout, stored d, h, w, folds on an 8-lane subgroup)
    let cases = [
        (2, 8, 8, 12, 4, 4, 4, true),
        (1, 13, 0, 20, 4, 3, 8, true),
        (2, 3, 2, 5, 4, 2, 4, true),
        (1, 32, 0, 32, 2, 2, 8, true),
        (2, 16, 0, 16, 3, 3, 4, false),
        (1, 4, 4, 8, 2, 2, 4, false),
    ];
    for (b, c1, c2, cout, d, h, w, folds) in cases {
        let s = d * h * w;
        let cin = c1 + c2;
        let x = rng.vec(b * c1 * s, 1.0);
        let x2 = rng.vec(b * c2 * s, 1.0);
        let wt = rng.vec(cout * cin * 27, 0.5);
        let bias = rng.vec(cout, 1.0);
        let out_shape = [b, cout, 2 * d, 2 * h, 2 * w];
        let res = rng.vec(out_shape.iter().product(), 1.0);
        let mut cpu_in = if c2 > 0 { concat(&x, c1, &x2, c2, b, s) } else { x.clone() };
        cpu_in = upsample(&cpu_in, [b, cin, d, h, w]);
        let tx = gpu.upload(&x, &[b, c1, d, h, w], "x");
        let tx2 = (c2 > 0).then(|| gpu.upload(&x2, &[b, c2, d, h, w], "skip"));
        let tb = gpu.upload(&bias, &[cout], "bias");
        let tr = gpu.upload(&res, &out_shape, "residual");
        for f16 in [false, true] {
            let wt = if f16 { round_f16(&wt) } else { wt.clone() };
            let mut folded = fold_upsample_weights(&wt, cout, cin).unwrap();
            if f16 {
                folded = round_f16(&folded);
            }
            let want: Vec<f32> =
                reference::conv3d(&cpu_in, &wt, Some(&bias), [b, cin, cout, 2 * d, 2 * h, 2 * w], [3, 1, 1])
                    .iter()
                    .zip(&res)
                    .map(|(a, r)| a + r)
                    .collect();
            let tw = gpu.upload_weights(&wt, &[cout, cin, 3, 3, 3], "weight", f16);
            let tf = gpu.upload_weights(&folded, &folded_shape(cout, cin), "folded weight", f16);
            for kernel in kernels(&gpu, cout) {
                let out = gpu.poisoned(&out_shape, "out");
                let mut rec = gpu.ctx().recorder("conv3d folded");
                let input = ConvInput { x: &tx, x2: tx2.as_ref(), upsample: true };
                conv3d_upsample_folded(&mut rec, input, &tw, &tf, Some(&tb), Some(&tr), &out, kernel).unwrap();
                let graph = rec.finish().unwrap();
                let used_fold = graph.kernels().contains(&KernelId::Conv3dRow4Fold);
                let expect_fold = folds
                    && shuffles
                    && matches!(kernel, ConvKernel::Igemm { .. })
                    && gpu.ctx().info().subgroup_size == 8;
                assert_eq!(used_fold, expect_fold, "fold chosen for {out_shape:?} {kernel:?}");
                graph.run().unwrap();
                // f16: folded sums are rounded once more than the unfolded weights.
                let tol = if f16 && used_fold { 2e-3 } else { TOL };
                let what = format!("folded {out_shape:?} c2={c2} f16={f16} {kernel:?}");
                assert_close_global(&what, &gpu.read(&out), &want, tol);
            }
        }
    }
    gpu.finish();
}
