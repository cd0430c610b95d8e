//! Sampler kernels against CPU references: Philox noise (bit-level counters, Box-Muller in
//! f32 vs f64), the step update (guided and not, clamp, sign truncation, last step without
//! noise, self-condition output), and the occupancy -> SDF handoff (threshold and compaction on
//! the GPU, then the sparse structure built from the GPU cell list).

use lasvk_engine::sparse::{CoarseCells, SparseStructure};
use lasvk_graph::ops::sampler::{diffusion_step, gaussian_noise, NoiseSource, OccupiedCells, StepKind, StepParams};
use lasvk_tests::reference::rng;
use lasvk_tests::sparse::coords;
use lasvk_tests::{assert_close_each, Gpu, Rng};

/// f32 log / cos / sqrt against f64 for |N(0, 1)| values up to about 5.5.
const NOISE_ATOL: f64 = 2e-5;

#[test]
fn gaussian_noise_matches_reference_and_is_normal() {
    let gpu = Gpu::new();
    let n = 100_003;
    let seed = 0x1234_5678_9abc_def0u64;
    let params = gpu.upload_u32(&[seed as u32, (seed >> 32) as u32, 77], &[3], "noise params");
    let x = gpu.poisoned(&[2 * n], "noise");
    let mut rec = gpu.ctx().recorder("noise");
    gaussian_noise(&mut rec, &params, &x, 2).unwrap();
    rec.finish().unwrap().run().unwrap();
    let got = gpu.read(&x);
    let want: Vec<f32> = (0..n as u32).map(|i| rng::noise(seed, 77, i) as f32).collect();
    assert_close_each("noise", &got[..n], &want, NOISE_ATOL, 1e-5);
    assert_eq!(got[..n], got[n..], "both copies identical");
    let mean = want.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
    let var = want.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum::<f64>() / n as f64;
    assert!(mean.abs() < 0.01 && (var - 1.0).abs() < 0.02, "mean {mean}, var {var}");
    drop((params, x));
    gpu.finish();
}

#[test]
fn diffusion_step_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("diffusion_step_matches_reference");
    let n = 4097;
    for (guided, clamp, truncate, noise_std, with_sc) in [
        (false, false, false, 0.3f32, true),
        (true, false, true, 0.2, true),
        (true, false, false, 0.0, true),
        (false, true, false, 0.1, false),
    ] {
        let halves = if guided { 2 } else { 1 };
        let x: Vec<f32> = rng.vec(n, 1.5);
        let out: Vec<f32> = rng.vec(halves * n, 2.0);
        let mut x_full = x.clone();
        if guided {
            x_full.extend_from_slice(&x);
        }
        let p = StepParams { x_coef: 0.9, x0_coef: 0.35, noise_std, guidance: 2.5, truncate, seed: 42, step: 7 };
        let tp = gpu.upload_u32(&p.words(), &[8], "step params");
        let tx = gpu.upload(&x_full, &[halves * n], "x");
        let tout = gpu.upload(&out, &[halves * n], "model out");
        let sc = gpu.poisoned(&[halves * n], "self cond");
        let mut rec = gpu.ctx().recorder("step");
        diffusion_step(
            &mut rec,
            StepKind { guided, clamp },
            &tp,
            &tx,
            &tout,
            with_sc.then_some(&sc),
            NoiseSource::Philox,
        )
        .unwrap();
        rec.finish().unwrap().run().unwrap();
        let mut want_x = Vec::new();
        let mut want_sc = Vec::new();
        for i in 0..n {
            let mut x0 = f64::from(out[i]);
            if guided {
                let u = f64::from(out[n + i]);
                x0 = u + 2.5 * (x0 - u);
            }
            if clamp {
                x0 = x0.clamp(-1.0, 1.0);
            }
            if truncate {
                x0 = if x0 > 0.0 {
                    1.0
                } else if x0 < 0.0 {
                    -1.0
                } else {
                    0.0
                };
            }
            let mut v = 0.9 * f64::from(x[i]) + 0.35 * x0;
            if noise_std > 0.0 {
                v += f64::from(noise_std) * rng::noise(42, 7, i as u32);
            }
            want_x.push(v as f32);
            want_sc.push(x0 as f32);
        }
        let what = format!("step guided={guided} clamp={clamp} truncate={truncate} noise={noise_std}");
        let got = gpu.read(&tx);
        assert_close_each(&what, &got[..n], &want_x, 1e-5, 1e-5);
        if guided {
            assert_eq!(got[..n], got[n..], "{what}: halves");
        }
        if with_sc {
            let got = gpu.read(&sc);
            assert_close_each(&format!("{what} self_cond"), &got[..n], &want_sc, 1e-5, 1e-5);
        }
        drop((tp, tx, tout, sc));
    }
    gpu.finish();
}

#[test]
fn handoff_compacts_occupied_cells_on_the_gpu() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("handoff_compacts_occupied_cells_on_the_gpu");
    let (batch, r) = (2usize, 16usize);
    let x: Vec<f32> = (0..batch * r * r * r).map(|_| rng.uniform() - 0.85).collect();
    let tx = gpu.upload(&x, &[batch, 1, r, r, r], "x");
    let occ = OccupiedCells::new(gpu.ctx(), batch, r).unwrap();
    let mut rec = gpu.ctx().recorder("handoff");
    occ.record(&mut rec, &tx).unwrap();
    rec.finish().unwrap().run().unwrap();
    let cells = occ.cells(gpu.ctx()).unwrap().expect("some occupied");
    let got: Vec<[u32; 4]> = gpu.read_u32(&cells).chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect();
    let want: Vec<[u32; 4]> = (0..x.len())
        .filter(|&i| x[i] > 0.0)
        .map(|i| [(i / (r * r * r)) as u32, (i / (r * r) % r) as u32, (i / r % r) as u32, (i % r) as u32])
        .collect();
    assert_eq!(got, want, "occupied cells in raster order");
    // The structure built from the GPU list equals the one from the host list.
    let s_gpu = SparseStructure::build(gpu.ctx(), &cells, r, batch, 3).unwrap();
    let s_host = SparseStructure::from_cells(gpu.ctx(), &CoarseCells::new(r, batch, want).unwrap(), 3).unwrap();
    assert_eq!(s_gpu.counts(), s_host.counts());
    for (a, b) in s_gpu.levels.iter().zip(&s_host.levels) {
        assert_eq!(coords(&gpu, a), coords(&gpu, b), "depth {}", a.depth);
    }
    drop((tx, occ, cells, s_gpu, s_host));
    gpu.finish();
}
