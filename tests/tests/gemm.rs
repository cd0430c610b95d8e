//! SGEMM against the f64 CPU reference, every kernel variant, odd and large sizes.

use lasvk_engine::ops::gemm::{gemm, GemmKernel};
use lasvk_tests::reference;
use lasvk_tests::{assert_close_global, Gpu, Rng};

/// Required by the engine-foundation issue: max |out-ref| / max |ref| <= 1e-5.
const TOL: f64 = 1e-5;

fn variants(gpu: &Gpu) -> Vec<GemmKernel> {
    let mut v = vec![
        GemmKernel::RegTile { wg: 64, tm: 4, tn: 8 },
        GemmKernel::RegTile { wg: 32, tm: 2, tn: 3 },
        GemmKernel::Tiled { wg_x: 16, wg_y: 16, tm: 4, tn: 4, bk: 16 },
        GemmKernel::Tiled { wg_x: 8, wg_y: 4, tm: 3, tn: 2, bk: 5 },
    ];
    let info = gpu.ctx().info();
    if info.subgroup_shuffle && info.subgroup_size <= 64 {
        let sg = info.subgroup_size;
        v.push(GemmKernel::Subgroup { wg: 8 * sg, tm: 16, tj: 2 });
        v.push(GemmKernel::Subgroup { wg: sg, tm: 3, tj: 1 });
        v.push(GemmKernel::Subgroup { wg: 2 * sg, tm: 5, tj: 3 });
    }
    let chosen = GemmKernel::for_device(gpu.ctx().info());
    if !v.contains(&chosen) {
        v.push(chosen);
    }
    v
}

fn check(gpu: &Gpu, rng: &mut Rng, m: usize, n: usize, k: usize, with_bias: bool, kernels: &[GemmKernel]) {
    let a = rng.vec(m * k, 1.0);
    let b = rng.vec(k * n, 1.0);
    let bias = rng.vec(n, 1.0);
    let want = reference::gemm(&a, &b, with_bias.then_some(&bias[..]), m, n, k);
    let ta = gpu.upload(&a, &[m, k], "A");
    let tb = gpu.upload(&b, &[k, n], "B");
    let tbias = gpu.upload(&bias, &[n], "bias");
    for &kernel in kernels {
        let tc = gpu.poisoned(&[m, n], "C");
        let mut rec = gpu.ctx().recorder("gemm test");
        gemm(&mut rec, &ta, &tb, with_bias.then_some(&tbias), &tc, kernel).unwrap();
        rec.finish().unwrap().run().unwrap();
        let got = gpu.read(&tc);
        assert_close_global(&format!("gemm {m}x{n}x{k} bias={with_bias} {}", kernel.describe()), &got, &want, TOL);
    }
    gpu.assert_clean();
}

#[test]
fn gemm_odd_sizes_all_variants() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("gemm_odd_sizes_all_variants");
    let kernels = variants(&gpu);
    for &(m, n, k) in
        &[(1, 1, 1), (7, 13, 5), (257, 129, 65), (64, 32, 864), (3, 1, 200), (1, 70, 3), (33, 17, 8), (9, 16, 17)]
    {
        for bias in [false, true] {
            check(&gpu, &mut rng, m, n, k, bias, &kernels);
        }
    }
    gpu.finish();
}

#[test]
fn gemm_1024_cubed_chosen_variant() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("gemm_1024_cubed_chosen_variant");
    let chosen = GemmKernel::for_device(gpu.ctx().info());
    check(&gpu, &mut rng, 1024, 1024, 1024, true, &[chosen]);
    gpu.finish();
}

#[test]
fn gemm_rejects_bad_shapes() {
    let gpu = Gpu::new();
    let a = gpu.upload(&[0.0; 6], &[2, 3], "A");
    let b = gpu.upload(&[0.0; 8], &[4, 2], "B");
    let c = gpu.poisoned(&[2, 2], "C");
    let mut rec = gpu.ctx().recorder("bad");
    let err = gemm(&mut rec, &a, &b, None, &c, GemmKernel::for_device(gpu.ctx().info())).unwrap_err().to_string();
    assert!(err.contains("`B`") && err.contains("3 x N"), "{err}");
    drop(rec);
    drop((a, b, c));
    gpu.finish();
}
