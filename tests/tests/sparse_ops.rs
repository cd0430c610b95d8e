//! Sparse ops against the plain-Rust references on fresh random shapes and features: the
//! 3x3x3 conv through every map kind (stride 1, stride 2, fused upsample), Conv1x1, the
//! [current, skip] concat, the per-sample time add, residuals, the per-sample GroupNorm and
//! the nearest upsample; odd channel counts, batch > 1, poisoned outputs.

use lasvk_engine::ops::group_norm::GroupNorm;
use lasvk_engine::ops::sparse_conv::{
    sparse_conv, sparse_conv_tiled, SampleAdd, SparseConv, SparseInput, SparseTiling,
};
use lasvk_engine::ops::sparse_norm::{sparse_group_norm, sparse_upsample};
use lasvk_engine::sparse::{MapKind, SparseStructure, TAPS};
use lasvk_engine::Columns;
use lasvk_tests::reference::sparse as reference;
use lasvk_tests::sparse::{coords, random_cells};
use lasvk_tests::{assert_close_global, round_f16, Gpu, Rng};

/// f32 accumulation over up to 27 * 96 terms against f64.
const TOL: f64 = 1e-5;

fn map_i32(gpu: &Gpu, t: &lasvk_engine::Tensor) -> Vec<i32> {
    gpu.read_u32(t).into_iter().map(|v| v as i32).collect()
}

#[test]
fn sparse_conv_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("sparse_conv_matches_reference");
    let cells = random_cells(&mut rng, 16, 2, 3, true);
    let s = SparseStructure::from_cells(gpu.ctx(), &cells, 4).unwrap();
    let batch = cells.batch;
    // (level index, map kind, C1, C2 (skip), C_out, bias, sample add, residual)
    let cases = [
        (0, MapKind::Same, 1, 0, 32, true, false, false),
        (0, MapKind::Same, 32, 0, 1, true, false, false),
        (1, MapKind::Same, 12, 8, 20, true, true, true),
        (1, MapKind::Same, 5, 3, 7, false, true, false),
        (1, MapKind::Down, 16, 0, 24, true, false, false),
        (2, MapKind::Down, 13, 0, 9, true, false, true),
        (0, MapKind::Up, 16, 0, 16, true, false, false),
        (2, MapKind::Up, 24, 0, 40, true, false, false),
    ];
    // Every other case with f16 weights, against the reference on the rounded weights (the
    // same f32 tolerance: only the storage changes).
    for (i, (l, kind, c1, c2, cout, has_bias, has_add, has_res)) in cases.into_iter().enumerate() {
        let f16 = i % 2 == 1;
        let level = &s.levels[l];
        let src_l = match kind {
            MapKind::Same => l,
            MapKind::Down => l - 1,
            MapKind::Up => l + 1,
        };
        let (n, n_in) = (level.count, s.levels[src_l].count);
        let cin = c1 + c2;
        let x = rng.vec(n_in * c1, 1.0);
        let x2 = rng.vec(n_in * c2, 1.0);
        let w = rng.vec(TAPS * cin * cout, 0.3);
        let w = if f16 { round_f16(&w) } else { w };
        let bias = rng.vec(cout, 0.5);
        let add = rng.vec(batch * cout, 0.5);
        let res = rng.vec(n * cout, 1.0);
        let tx = gpu.upload(&x, &[n_in, c1], "x");
        let tx2 = (c2 > 0).then(|| gpu.upload(&x2, &[n_in, c2], "skip"));
        let tw = gpu.upload_weights(&w, &[TAPS, cin, cout], "weights", f16);
        let tb = gpu.upload(&bias, &[cout], "bias");
        // Every other case reads the sample-add vectors as columns 4.. of wider rows (the
        // stacked time MLPs' output), with values around them that would show if read.
        let (ta, add_start) = if i % 2 == 0 {
            (gpu.upload(&add, &[batch, cout], "temb"), 0)
        } else {
            let rows: Vec<f32> = add
                .chunks(cout)
                .flat_map(|r| [40.0; 4].into_iter().chain(r.iter().copied()).chain([-60.0; 3]))
                .collect();
            (gpu.upload(&rows, &[batch, cout + 7], "temb in wider rows"), 4)
        };
        let tr = gpu.upload(&res, &[n, cout], "residual");
        // Rows visited in the structure's order, in the level's conv order, or in a random one:
        // the output must not depend on it.
        let order = match i % 3 {
            0 => None,
            1 => Some(level.conv_order.clone()),
            _ => {
                let mut perm: Vec<u32> = (0..n as u32).collect();
                for k in (1..n).rev() {
                    perm.swap(k, (rng.next_u64() % (k as u64 + 1)) as usize);
                }
                Some(gpu.upload_u32(&perm, &[n], "random row order"))
            }
        };
        let out = gpu.poisoned(&[n, cout], "out");
        let mut rec = gpu.ctx().recorder("sparse conv");
        let conv = SparseConv {
            map: Some(level.map(kind).unwrap()),
            bias: has_bias.then_some(&tb),
            sample_add: has_add
                .then_some(SampleAdd { values: Columns { tensor: &ta, start: add_start }, coords: &level.coords }),
            residual: has_res.then_some(&tr),
            valid_taps: None,
            order: order.as_ref(),
        };
        sparse_conv(&mut rec, &conv, SparseInput { x: &tx, x2: tx2.as_ref() }, &tw, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        // Reference on las-vk's own rows and map (the map itself is tested in sparse_structure).
        let map = map_i32(&gpu, level.map(kind).unwrap());
        let xin = reference::concat_rows(&x, c1, &x2, c2);
        let mut want = reference::conv(&map, TAPS, &xin, cin, &w, has_bias.then_some(&bias[..]), cout);
        let node = coords(&gpu, level);
        for r in 0..n {
            for co in 0..cout {
                let v = &mut want[r * cout + co];
                if has_add {
                    *v += add[node[r][0] as usize * cout + co];
                }
                if has_res {
                    *v += res[r * cout + co];
                }
            }
        }
        let what = format!(
            "depth {} {kind:?} {c1}+{c2}->{cout} bias={has_bias} add={has_add} res={has_res} f16={f16}",
            level.depth
        );
        let got = gpu.read(&out);
        assert_close_global(&what, &got, &want, TOL);
        // The 16- and 32-channel tiles (CPU devices take 8 below 2^18 outputs and 128
        // channels, up to 32 above): each output's FMAs in the same order, so the same bits.
        for tm in [16u32, 32].into_iter().filter(|&tm| cout >= tm as usize) {
            let wide = SparseTiling { tm, ..SparseTiling::for_shape(gpu.ctx().info(), n, cout) };
            let out_tm = gpu.poisoned(&[n, cout], "out, wide tile");
            let mut rec = gpu.ctx().recorder("sparse conv, wide tile");
            sparse_conv_tiled(&mut rec, &conv, SparseInput { x: &tx, x2: tx2.as_ref() }, &tw, &out_tm, wide).unwrap();
            rec.finish().unwrap().run().unwrap();
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&gpu.read(&out_tm)), bits(&got), "{what}: {tm}-channel tile");
        }
    }
    drop(s);
    gpu.finish();
}

#[test]
fn sparse_conv1x1_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("sparse_conv1x1_matches_reference");
    for (n, c1, c2, cout) in [(37, 12, 20, 9), (5, 3, 0, 64), (300, 64, 64, 32)] {
        let cin = c1 + c2;
        let x = rng.vec(n * c1, 1.0);
        let x2 = rng.vec(n * c2, 1.0);
        let w_torch = rng.vec(cout * cin, 0.3); // nn.Linear (C_out, C_in)
        let bias = rng.vec(cout, 0.5);
        let tx = gpu.upload(&x, &[n, c1], "x");
        let tx2 = (c2 > 0).then(|| gpu.upload(&x2, &[n, c2], "skip"));
        let tw = gpu.upload(&w_torch, &[cout, cin], "res_conv.weight");
        let tb = gpu.upload(&bias, &[cout], "bias");
        let out = gpu.poisoned(&[n, cout], "out");
        let mut rec = gpu.ctx().recorder("conv1x1");
        let conv = SparseConv { bias: Some(&tb), ..Default::default() };
        sparse_conv(&mut rec, &conv, SparseInput { x: &tx, x2: tx2.as_ref() }, &tw, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let mut w = vec![0f32; cin * cout];
        for co in 0..cout {
            for ci in 0..cin {
                w[ci * cout + co] = w_torch[co * cin + ci];
            }
        }
        let identity: Vec<i32> = (0..n as i32).collect();
        let want = reference::conv(&identity, 1, &reference::concat_rows(&x, c1, &x2, c2), cin, &w, Some(&bias), cout);
        assert_close_global(&format!("conv1x1 n={n} {c1}+{c2}->{cout}"), &gpu.read(&out), &want, TOL);
    }
    gpu.finish();
}

#[test]
fn sparse_group_norm_and_upsample_match_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("sparse_group_norm_and_upsample_match_reference");
    let cells = random_cells(&mut rng, 16, 3, 2, false);
    let s = SparseStructure::from_cells(gpu.ctx(), &cells, 3).unwrap();
    let mut stats_workgroups = Vec::new();
    for (l, c1, c2, groups) in [(0, 32, 0, 32), (1, 64, 64, 32), (2, 8, 0, 8), (1, 6, 0, 3), (0, 96, 0, 32)] {
        let level = &s.levels[l];
        let n = level.count;
        let c = c1 + c2;
        // Offset 3: a naive E[x^2] - E[x]^2 would lose digits.
        let x: Vec<f32> = rng.vec(n * c1, 2.0).into_iter().map(|v| v + 3.0).collect();
        let x2 = rng.vec(n * c2, 1.0);
        let gamma = rng.vec(c, 1.5);
        let beta = rng.vec(c, 0.5);
        let tx = gpu.upload(&x, &[n, c1], "x");
        let tx2 = (c2 > 0).then(|| gpu.upload(&x2, &[n, c2], "skip"));
        let tg = gpu.upload(&gamma, &[c], "gamma");
        let tb = gpu.upload(&beta, &[c], "beta");
        for silu in [false, true] {
            let out = gpu.poisoned(&[n, c], "out");
            let mut rec = gpu.ctx().recorder("sparse gn");
            let p = GroupNorm { groups, eps: 1e-5, silu };
            let input = SparseInput { x: &tx, x2: tx2.as_ref() };
            sparse_group_norm(&mut rec, p, input, level, &tg, &tb, &out).unwrap();
            let graph = rec.finish().unwrap();
            graph.run().unwrap();
            let xin = reference::concat_rows(&x, c1, &x2, c2);
            let want = reference::group_norm(&xin, c, &level.sample_rows, groups, &gamma, &beta, silu);
            let what = format!("sparse GN depth {} c={c} g={groups} silu={silu}", level.depth);
            assert_close_global(&what, &gpu.read(&out), &want, TOL);
            // Replayed on new values: the statistics pass's ticket must be reset by its run.
            let x_new = rng.vec(n * c1, 1.0);
            gpu.ctx().write(&tx, &x_new).unwrap();
            gpu.ctx().poison(&out).unwrap();
            graph.run().unwrap();
            let xin = reference::concat_rows(&x_new, c1, &x2, c2);
            let want = reference::group_norm(&xin, c, &level.sample_rows, groups, &gamma, &beta, silu);
            assert_close_global(&format!("{what}, replayed"), &gpu.read(&out), &want, TOL);
            gpu.ctx().write(&tx, &x).unwrap();
        }
        if c.is_multiple_of(4) {
            stats_workgroups.push((n.div_ceil(32) * c / 4).div_ceil(64));
        }
    }
    assert!(
        stats_workgroups.iter().any(|&g| g >= 2) && s.batch >= 2,
        "cases should reach a multi-workgroup statistics pass over a batch: {stats_workgroups:?}"
    );
    // Nearest upsample: every node copies its parent (compared by coordinates).
    for l in 0..2 {
        let (fine, coarse) = (&s.levels[l], &s.levels[l + 1]);
        let c = 5;
        let x = rng.vec(coarse.count * c, 1.0);
        let tx = gpu.upload(&x, &[coarse.count, c], "x");
        let out = gpu.poisoned(&[fine.count, c], "out");
        let mut rec = gpu.ctx().recorder("upsample");
        sparse_upsample(&mut rec, fine.parent.as_ref().unwrap(), &tx, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let (fc, cc) = (coords(&gpu, fine), coords(&gpu, coarse));
        let index = lasvk_tests::sparse::row_index(&cc);
        let want: Vec<f32> = fc
            .iter()
            .flat_map(|n| {
                let p = index[&[n[0], n[1] >> 1, n[2] >> 1, n[3] >> 1]];
                x[p * c..(p + 1) * c].to_vec()
            })
            .collect();
        assert_eq!(gpu.read(&out), want, "upsample depth {} -> {}", coarse.depth, fine.depth);
    }
    drop(s);
    gpu.finish();
}
