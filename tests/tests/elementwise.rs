//! Elementwise add, mul and SiLU against the CPU reference.

use lasvk_engine::ops::elementwise::{binary, unary, BinaryOp, UnaryOp};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_each, Gpu, Rng};

// Sizes: one element, odd, not a multiple of the workgroup, and more than 65535 groups of 256
// (exercises the grid-stride loop).
const SIZES: &[&[usize]] = &[&[1], &[7, 13, 5], &[2, 1, 257], &[65535 * 256 + 1001]];

#[test]
fn add_and_mul_are_exact() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("add_and_mul_are_exact");
    for shape in SIZES {
        let n: usize = shape.iter().product();
        let x = rng.vec(n, 10.0);
        let y = rng.vec(n, 10.0);
        let tx = gpu.upload(&x, shape, "x");
        let ty = gpu.upload(&y, shape, "y");
        for (op, want) in [(BinaryOp::Add, reference::add(&x, &y)), (BinaryOp::Mul, reference::mul(&x, &y))] {
            let out = gpu.poisoned(shape, "out");
            let mut rec = gpu.ctx().recorder("binary");
            binary(&mut rec, op, &tx, &ty, &out).unwrap();
            rec.finish().unwrap().run().unwrap();
            // One f32 rounding on both sides: bit-exact.
            assert_close_each(&format!("{op:?} {shape:?}"), &gpu.read(&out), &want, 0.0, 0.0);
        }
    }
    gpu.finish();
}

#[test]
fn silu_matches_f64_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("silu_matches_f64_reference");
    for shape in SIZES {
        let n: usize = shape.iter().product();
        let mut x = rng.vec(n, 12.0);
        // Edges: large magnitudes where exp overflows or underflows.
        for (i, v) in [0.0, -0.0, 88.0, -88.0, 100.0, -100.0, 1e-8].iter().enumerate() {
            if i < n {
                x[i] = *v;
            }
        }
        let tx = gpu.upload(&x, shape, "x");
        let out = gpu.poisoned(shape, "out");
        let mut rec = gpu.ctx().recorder("silu");
        unary(&mut rec, UnaryOp::Silu, &tx, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        // f32 exp plus one division: a few ulp.
        assert_close_each(&format!("silu {shape:?}"), &gpu.read(&out), &reference::silu(&x), 1e-7, 2e-6);
    }
    gpu.finish();
}

#[test]
fn binary_rejects_mismatched_shapes() {
    let gpu = Gpu::new();
    let x = gpu.upload(&[1.0; 6], &[2, 3], "x");
    let y = gpu.upload(&[1.0; 6], &[3, 2], "y");
    let out = gpu.poisoned(&[2, 3], "out");
    let mut rec = gpu.ctx().recorder("bad");
    let err = binary(&mut rec, BinaryOp::Add, &x, &y, &out).unwrap_err().to_string();
    assert!(err.contains("`y` [3, 2]"), "{err}");
    drop(rec);
    drop((x, y, out));
    gpu.finish();
}
