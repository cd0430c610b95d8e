//! ocnn 2.3.3 parity (fixtures of `tools/fixtures/make_sparse_fixtures.py`): node sets and
//! neighbour tables per depth (sphere shell, random blobs, a single cell, boundary cells with
//! clipped leaves, a batch of 2), OctreeConv stride 1 and 2, OctreeUpsample and the LAS
//! GroupNorm. ocnn lists rows by Morton key; rows are matched by (b, x, y, z).

use lasvk_engine::ops::group_norm::GroupNorm;
use lasvk_engine::ops::sparse_conv::{sparse_conv, SparseConv, SparseInput};
use lasvk_engine::ops::sparse_norm::{sparse_group_norm, sparse_upsample};
use lasvk_engine::sparse::{CoarseCells, MapKind, SparseStructure, TAPS};
use lasvk_tests::sparse::{coords, map_as_coords, permute_rows, row_index};
use lasvk_tests::{assert_close_each, assert_close_global, Case, Fixture, Gpu};

/// ocnn computes in f32 (block GEMM) in another summation order.
const TOL: f64 = 1e-4;
/// GroupNorm per element: |err| <= GN_ATOL + GN_RTOL * |want|.
const GN_ATOL: f64 = 1e-5;
const GN_RTOL: f64 = 1e-5;

/// The structure of a fixture case with enough levels to reach depth `lowest`.
fn structure(gpu: &Gpu, case: &Case, lowest: usize) -> SparseStructure {
    let cells = case.coords("cells");
    let cells = CoarseCells::sorted(case.usize("r0"), case.usize("batch"), cells).unwrap();
    let levels = case.usize("depth") - lowest + 1;
    SparseStructure::from_cells(gpu.ctx(), &cells, levels).unwrap()
}

#[test]
fn structure_matches_ocnn() {
    let gpu = Gpu::new();
    let fixture = Fixture::sparse("structure");
    for case in fixture.cases() {
        let depth = case.usize("depth");
        let lowest = depth.saturating_sub(4).max(2);
        let s = structure(&gpu, &case, lowest);
        for d in (lowest..=depth).rev() {
            let what = format!("{} depth {d}", case.id());
            let want = case.coords(&format!("nodes_d{d}"));
            assert_eq!(want.len(), case.usize(&format!("n_d{d}")), "{what}: fixture count");
            let level = s.level(d as u32).unwrap();
            assert_eq!(level.count, want.len(), "{what}: node count");
            let got = coords(&gpu, level);
            let mut a = got.clone();
            let mut b = want.clone();
            a.sort_unstable();
            b.sort_unstable();
            assert_eq!(a, b, "{what}: node set");
            // Neighbour tables, as coordinates, in ocnn's row order.
            let (neigh, shape) = case.tensor_i32(&format!("neigh_d{d}"));
            assert_eq!(shape, [want.len(), TAPS]);
            let want_map = map_as_coords(&neigh, TAPS, &want);
            let ours: Vec<i32> = gpu.read_u32(&level.neighbors).into_iter().map(|v| v as i32).collect();
            let ours = map_as_coords(&ours, TAPS, &got);
            let index = row_index(&got);
            for (i, node) in want.iter().enumerate() {
                let r = index[node];
                assert_eq!(
                    ours[r * TAPS..(r + 1) * TAPS],
                    want_map[i * TAPS..(i + 1) * TAPS],
                    "{what}: neighbours of {node:?}"
                );
            }
        }
        drop(s);
    }
    gpu.finish();
}

#[test]
fn sparse_conv_matches_ocnn() {
    let gpu = Gpu::new();
    let fixture = Fixture::sparse("conv");
    for case in fixture.cases() {
        let (d, stride) = (case.usize("level"), case.usize("stride"));
        let (cin, cout) = (case.usize("cin"), case.usize("cout"));
        let s = structure(&gpu, &case, if stride == 2 { d - 1 } else { d });
        let in_level = s.level(d as u32).unwrap();
        let (out_level, kind) =
            if stride == 2 { (s.level(d as u32 - 1).unwrap(), MapKind::Down) } else { (in_level, MapKind::Same) };
        let (in_coords, out_coords) = (coords(&gpu, in_level), coords(&gpu, out_level));
        let (x, _) = case.tensor("x");
        let x = permute_rows(&x, cin, &case.coords("x_coords"), &in_coords);
        let tx = gpu.upload(&x, &[in_level.count, cin], "x");
        let (tw, tb) = (case.upload(&gpu, "weights"), case.upload(&gpu, "bias"));
        let out = gpu.poisoned(&[out_level.count, cout], "out");
        let mut rec = gpu.ctx().recorder("conv");
        let conv = SparseConv { map: Some(out_level.map(kind).unwrap()), bias: Some(&tb), ..Default::default() };
        sparse_conv(&mut rec, &conv, SparseInput::plain(&tx), &tw, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let got = permute_rows(&gpu.read(&out), cout, &out_coords, &case.coords("out_coords"));
        assert_close_global(&case.id(), &got, &case.tensor("out").0, TOL);
        drop((tx, tw, tb, out, s));
    }
    gpu.finish();
}

#[test]
fn sparse_upsample_and_group_norm_match_ocnn() {
    let gpu = Gpu::new();
    for case in Fixture::sparse("upsample").cases() {
        let (d, c) = (case.usize("level"), case.usize("channels"));
        let s = structure(&gpu, &case, d);
        let (coarse, fine) = (s.level(d as u32).unwrap(), s.level(d as u32 + 1).unwrap());
        let x = permute_rows(&case.tensor("x").0, c, &case.coords("x_coords"), &coords(&gpu, coarse));
        let tx = gpu.upload(&x, &[coarse.count, c], "x");
        let out = gpu.poisoned(&[fine.count, c], "out");
        let mut rec = gpu.ctx().recorder("upsample");
        sparse_upsample(&mut rec, fine.parent.as_ref().unwrap(), &tx, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let got = permute_rows(&gpu.read(&out), c, &coords(&gpu, fine), &case.coords("out_coords"));
        assert_eq!(got, case.tensor("out").0, "{}", case.id());
        drop((tx, out, s));
    }
    for case in Fixture::sparse("group_norm").cases() {
        let (d, c, groups) = (case.usize("level"), case.usize("channels"), case.usize("groups"));
        let s = structure(&gpu, &case, d);
        let level = s.level(d as u32).unwrap();
        let ours = coords(&gpu, level);
        let x = permute_rows(&case.tensor("x").0, c, &case.coords("x_coords"), &ours);
        let tx = gpu.upload(&x, &[level.count, c], "x");
        let (tg, tb) = (case.upload(&gpu, "gamma"), case.upload(&gpu, "beta"));
        for (silu, key) in [(false, "out"), (true, "out_silu")] {
            let out = gpu.poisoned(&[level.count, c], "out");
            let mut rec = gpu.ctx().recorder("gn");
            let p = GroupNorm { groups, eps: 1e-5, silu };
            sparse_group_norm(&mut rec, p, SparseInput::plain(&tx), level, &tg, &tb, &out).unwrap();
            rec.finish().unwrap().run().unwrap();
            let got = permute_rows(&gpu.read(&out), c, &ours, &case.coords("x_coords"));
            // Per element: the eps inside ocnn's count (1 / (n Cg + 1e-5)) is visible only on
            // tiny groups, which a global tolerance would let through.
            assert_close_each(&format!("{} {key}", case.id()), &got, &case.tensor(key).0, GN_ATOL, GN_RTOL);
        }
        drop((tx, tg, tb, s));
    }
    gpu.finish();
}
