//! Dense Conv3d against the f64 CPU reference: k3 s1 p1, k3 s2 p1, k1, with and without bias,
//! C_in = 2 (input embedding), C_out = 1 (output), batch > 1, odd extents.

use lasvk_engine::ops::conv3d::{conv3d, Conv3d};
use lasvk_engine::reference;
use lasvk_tests::{assert_close_global, Gpu, Rng};

/// f32 accumulation over up to 27 * C_in terms against f64.
const TOL: f64 = 1e-5;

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
    ];
    for (b, cin, cout, d, h, w, k, stride, pad) in cases {
        let x = rng.vec(b * cin * d * h * w, 1.0);
        let wt = rng.vec(cout * cin * k * k * k, 0.5);
        let bias = rng.vec(cout, 1.0);
        let p = Conv3d { kernel: k, stride, pad };
        let out_shape = [b, cout, p.out_size(d), p.out_size(h), p.out_size(w)];
        let tx = gpu.upload(&x, &[b, cin, d, h, w], "x");
        let tw = gpu.upload(&wt, &[cout, cin, k, k, k], "weight");
        let tb = gpu.upload(&bias, &[cout], "bias");
        for with_bias in [false, true] {
            let out = gpu.poisoned(&out_shape, "out");
            let mut rec = gpu.ctx().recorder("conv3d");
            conv3d(&mut rec, p, &tx, &tw, with_bias.then_some(&tb), &out).unwrap();
            rec.finish().unwrap().run().unwrap();
            let want =
                reference::conv3d(&x, &wt, with_bias.then_some(&bias[..]), [b, cin, cout, d, h, w], [k, stride, pad]);
            assert_close_global(&format!("conv3d {out_shape:?} {p:?} bias={with_bias}"), &gpu.read(&out), &want, TOL);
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
    let err = conv3d(&mut rec, Conv3d { kernel: 3, stride: 1, pad: 1 }, &x, &w, None, &out).unwrap_err().to_string();
    assert!(err.contains("`weight`") && err.contains("[1, 2, 3, 3, 3]"), "{err}");
    drop(rec);
    drop((x, w, out));
    gpu.finish();
}
