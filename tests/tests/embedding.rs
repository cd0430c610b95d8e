//! Linear (+ SiLU), the learned sinusoidal time embedding and the position encodings: against
//! PyTorch fixtures (nn.Linear, the official formulas in torch ops) and f64 CPU references.

use lasvk_engine::ops::embedding::{position_encoding, time_embedding};
use lasvk_engine::ops::linear::{linear, linear_with, Linear, LinearKernel};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_global, Fixture, Gpu, Rng};

#[test]
fn linear_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::load("linear").cases() {
        let (x, xs) = case.tensor("x");
        let (w, ws) = case.tensor("weight");
        let (b, bs) = case.tensor("bias");
        let (want, os) = case.tensor("out");
        let p = Linear { silu_in: case.flag("silu_in"), silu_out: case.flag("silu_out") };
        let (tx, tw, tb) = (gpu.upload(&x, &xs, "x"), gpu.upload(&w, &ws, "weight"), gpu.upload(&b, &bs, "bias"));
        let out = gpu.poisoned(&os, "out");
        let mut rec = gpu.ctx().recorder("linear");
        linear(&mut rec, p, &tx, &tw, Some(&tb), &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        assert_close_global(&case.id(), &gpu.read(&out), &want, 1e-4);
        // The same case against the f64 CPU reference.
        let cpu = reference::linear(&x, &w, Some(&b), xs[0], xs[1], p.silu_in, p.silu_out);
        assert_close_global(&format!("{} (cpu reference)", case.id()), &gpu.read(&out), &cpu, 1e-5);
    }
    gpu.finish();
}

#[test]
fn linear_without_bias_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("linear_without_bias_matches_reference");
    // Both kernels where the device has shuffles; (37, 264, 70) and (300, 1280, 36): the
    // subgroup kernel's vec4 weights, 4 outputs a lane, a part-filled last row tile.
    let mut kernels = vec![LinearKernel::Portable];
    if LinearKernel::for_device(gpu.ctx().info()) == LinearKernel::Subgroup {
        kernels.push(LinearKernel::Subgroup);
    }
    for (m, fin, fout) in [(1, 1, 1), (5, 7, 3), (9, 130, 67), (37, 264, 70), (300, 1280, 36)] {
        let x = rng.vec(m * fin, 2.0);
        let w = rng.vec(fout * fin, 0.5);
        let (tx, tw) = (gpu.upload(&x, &[m, fin], "x"), gpu.upload(&w, &[fout, fin], "weight"));
        let want = reference::linear(&x, &w, None, m, fin, false, false);
        for &kernel in &kernels {
            for silu in [false, true] {
                let p = Linear { silu_in: silu, silu_out: silu };
                let out = gpu.poisoned(&[m, fout], "out");
                let mut rec = gpu.ctx().recorder("linear");
                linear_with(&mut rec, kernel, p, &tx, &tw, None, &out).unwrap();
                rec.finish().unwrap().run().unwrap();
                let want = if silu { reference::linear(&x, &w, None, m, fin, true, true) } else { want.clone() };
                assert_close_global(
                    &format!("linear {m}x{fin}->{fout} {kernel:?} silu={silu}"),
                    &gpu.read(&out),
                    &want,
                    1e-5,
                );
            }
        }
    }
    gpu.finish();
}

#[test]
fn time_embedding_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::load("time_embedding").cases() {
        let (s, ss) = case.tensor("s");
        let (w, ws) = case.tensor("weights");
        let (want, os) = case.tensor("out");
        let (ts, tw) = (gpu.upload(&s, &ss, "log_snr"), gpu.upload(&w, &ws, "weights"));
        let out = gpu.poisoned(&os, "out");
        let mut rec = gpu.ctx().recorder("time embedding");
        time_embedding(&mut rec, &ts, &tw, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let got = gpu.read(&out);
        assert_close_global(&case.id(), &got, &want, 1e-4);
        assert_close_global(&format!("{} (cpu reference)", case.id()), &got, &reference::time_embedding(&s, &w), 1e-5);
    }
    gpu.finish();
}

/// Arguments up to a few hundred radians (large log-SNR times large learned frequencies).
#[test]
fn time_embedding_is_accurate_for_large_arguments() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("time_embedding_is_accurate_for_large_arguments");
    let s: Vec<f32> = (0..3).map(|_| rng.uniform() * 10.0).collect();
    let w = rng.vec(64, 6.0);
    let (ts, tw) = (gpu.upload(&s, &[3], "log_snr"), gpu.upload(&w, &[64], "weights"));
    let out = gpu.poisoned(&[3, 129], "out");
    let mut rec = gpu.ctx().recorder("time embedding");
    time_embedding(&mut rec, &ts, &tw, &out).unwrap();
    rec.finish().unwrap().run().unwrap();
    assert_close_global("large arguments", &gpu.read(&out), &reference::time_embedding(&s, &w), 1e-5);
    drop((ts, tw, out));
    gpu.finish();
}

#[test]
fn position_encoding_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::load("position_encoding").cases() {
        let (want, os) = case.tensor("out");
        let out = gpu.poisoned(&os, "pe");
        let mut rec = gpu.ctx().recorder("pe");
        position_encoding(&mut rec, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let got = gpu.read(&out);
        assert_close_global(&case.id(), &got, &want, 1e-4);
        // sin(n * d) turns a 1-ulp difference of exp() in d into n ulps of the argument: at
        // n = 511 that is 3e-5, so exp implementations (PyTorch's, the CPU's correctly rounded
        // one, ours) agree to 1e-4 here, not better.
        let cpu = reference::position_encoding(os[0], os[1]);
        assert_close_global(&format!("{} (cpu reference)", case.id()), &got, &cpu, 1e-4);
    }
    gpu.finish();
}

#[test]
fn position_encoding_rejects_odd_channels() {
    let gpu = Gpu::new();
    let out = gpu.poisoned(&[4, 5], "pe");
    let mut rec = gpu.ctx().recorder("pe");
    let err = position_encoding(&mut rec, &out).unwrap_err().to_string();
    assert!(err.contains("`pe`") && err.contains('5'), "{err}");
    drop(rec);
    drop(out);
    gpu.finish();
}
