//! GroupNorm (+ SiLU) against the f64 CPU reference: official group counts, batch > 1, odd
//! spatial sizes, a non-zero mean (cancellation check).

use lasvk_engine::ops::group_norm::{group_norm, GroupNorm};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_global, Gpu, Rng};

/// f32 statistics and arithmetic against f64: max |out-ref| / max |ref| <= 1e-5.
const TOL: f64 = 1e-5;

#[test]
fn group_norm_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("group_norm_matches_reference");
    // (B, C, spatial, groups, an outlier first in every segment)
    let cases: &[(usize, usize, &[usize], usize, bool)] = &[
        (1, 1, &[1], 1, false),
        (2, 32, &[5, 3, 7], 32, false),
        (3, 64, &[4, 4, 4], 32, false),
        (2, 6, &[9, 1, 2], 3, false),
        (1, 32, &[32, 32, 32], 32, false),
        (2, 32, &[5, 3, 7], 32, true),
        (1, 16, &[16, 16, 16], 8, true),
        // Invocation ranges (runs of 8) that do not divide the channel: 90 vec4s over 16 runs
        // of 8 (the last partial, four empty), 819 voxels over 32 runs of 32.
        (2, 12, &[6, 5, 12], 4, false),
        (2, 8, &[9, 7, 13], 2, true),
    ];
    for &(b, c, spatial, groups, outlier) in cases {
        let s: usize = spatial.iter().product();
        let mut shape = vec![b, c];
        shape.extend_from_slice(spatial);
        // Offset 3.0: a naive E[x^2] - E[x]^2 in f32 would lose digits here.
        let mut x: Vec<f32> = rng.vec(b * c * s, 2.0).into_iter().map(|v| v + 3.0).collect();
        // 60 standard deviations out where each segment starts: a statistics pass that shifted
        // every value by one segment-wide first value would cancel digits here.
        if outlier {
            for seg in 0..b * groups {
                x[seg * (c / groups) * s] = 3.0 + 70.0;
            }
        }
        let gamma = rng.vec(c, 1.5);
        let beta = rng.vec(c, 0.5);
        let tx = gpu.upload(&x, &shape, "x");
        let tg = gpu.upload(&gamma, &[c], "gamma");
        let tb = gpu.upload(&beta, &[c], "beta");
        for silu in [false, true] {
            let out = gpu.poisoned(&shape, "out");
            let mut rec = gpu.ctx().recorder("group_norm");
            let p = GroupNorm { groups, eps: 1e-5, silu };
            group_norm(&mut rec, p, &tx, &tg, &tb, &out).unwrap();
            rec.finish().unwrap().run().unwrap();
            let want = reference::group_norm(&x, b, c, s, groups, 1e-5, &gamma, &beta, silu);
            let what = format!("group_norm {shape:?} g={groups} silu={silu} outlier={outlier}");
            assert_close_global(&what, &gpu.read(&out), &want, TOL);
        }
    }
    gpu.finish();
}

#[test]
fn group_norm_rejects_bad_groups() {
    let gpu = Gpu::new();
    let x = gpu.upload(&[0.0; 12], &[1, 6, 2], "x");
    let g = gpu.upload(&[1.0; 6], &[6], "gamma");
    let out = gpu.poisoned(&[1, 6, 2], "out");
    let mut rec = gpu.ctx().recorder("bad");
    let err = group_norm(&mut rec, GroupNorm { groups: 4, eps: 1e-5, silu: false }, &x, &g, &g, &out).unwrap_err();
    assert!(err.to_string().contains("4 groups do not divide 6 channels of `x`"), "{err}");
    drop(rec);
    drop((x, g, out));
    gpu.finish();
}

/// PyTorch parity: nn.GroupNorm (+ F.silu) on the concatenated, modulated input.
#[test]
fn group_norm_matches_pytorch() {
    use lasvk_engine::ops::group_norm::{group_norm_fused, Modulation, NormInput};
    use lasvk_engine::{Columns, Tensor};
    let gpu = Gpu::new();
    let fixture = lasvk_tests::Fixture::load("group_norm");
    for case in fixture.cases() {
        let load = |key: &str| case.upload(&gpu, key);
        let tx = load("x");
        let tx2 = case.has("x2").then(|| load("x2"));
        let (gamma, beta) = (load("gamma"), load("beta"));
        // The modulation as given, and as columns 3.. of wider rows whose other columns would
        // wreck the output if read (the stacked time / text MLP outputs of the U-Nets).
        let widened = |key: &str| {
            let (v, shape) = case.tensor(key);
            let (b, c) = (shape[0], shape[1]);
            let rows: Vec<f32> = (0..b)
                .flat_map(|i| [50.0; 3].into_iter().chain(v[i * c..(i + 1) * c].iter().copied()).chain([-70.0; 2]))
                .collect();
            gpu.upload(&rows, &[b, c + 5], &format!("{key} in wider rows"))
        };
        let shift = case.has("shift").then(|| (load("shift"), widened("shift")));
        let scale = case.has("scale").then(|| (load("scale"), widened("scale")));
        let (want, os) = case.tensor("out");
        let c = os[1];
        let p = GroupNorm { groups: c.min(32), eps: 1e-5, silu: case.flag("silu") };
        for wide in [false, true] {
            if wide && shift.is_none() {
                continue;
            }
            fn cols(t: &(Tensor, Tensor), wide: bool) -> Columns<'_> {
                if wide {
                    Columns { tensor: &t.1, start: 3 }
                } else {
                    (&t.0).into()
                }
            }
            let modulation = match (&scale, &shift) {
                (Some(scale), Some(shift)) => {
                    Some(Modulation::ScaleShift { scale: cols(scale, wide), shift: cols(shift, wide) })
                }
                (None, Some(shift)) => Some(Modulation::Shift(cols(shift, wide))),
                _ => None,
            };
            let out = gpu.poisoned(&os, "out");
            let mut rec = gpu.ctx().recorder("gn");
            let input = NormInput { x: &tx, x2: tx2.as_ref(), modulation };
            group_norm_fused(&mut rec, p, input, &gamma, &beta, &out).unwrap();
            rec.finish().unwrap().run().unwrap();
            let what = format!("{}{}", case.id(), if wide { " (modulation as columns 3..)" } else { "" });
            assert_close_global(&what, &gpu.read(&out), &want, 1e-4);
        }
    }
    gpu.finish();
}
