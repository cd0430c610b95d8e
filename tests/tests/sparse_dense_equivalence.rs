//! Property: on a fully occupied grid (every leaf and every coarse node present), the sparse
//! stride-1 and stride-2 convolutions equal the dense Conv3d kernels (zero padding 1, torch
//! cross-correlation) with the weight mapping of docs/spec-notes.md section 4:
//! w[co, ci, a, b, c] = W[9a + 3b + c, ci, co], axis a on x, b on y, c on z.

use lasvk_engine::ops::conv3d::{conv3d, Conv3d};
use lasvk_engine::ops::sparse_conv::{sparse_conv, SparseConv, SparseInput};
use lasvk_engine::sparse::{CoarseCells, MapKind, SparseStructure, TAPS};
use lasvk_tests::sparse::coords;
use lasvk_tests::{assert_close_global, Gpu, Rng};

/// Both sides accumulate in f32 in different orders.
const TOL: f64 = 1e-5;

#[test]
fn full_grid_sparse_conv_equals_dense_conv3d() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("full_grid_sparse_conv_equals_dense_conv3d");
    let (r0, batch) = (4usize, 2usize);
    let mut cells = Vec::new();
    for b in 0..batch as u32 {
        for x in 0..r0 as u32 {
            for y in 0..r0 as u32 {
                for z in 0..r0 as u32 {
                    cells.push([b, x, y, z]);
                }
            }
        }
    }
    let s = SparseStructure::from_cells(gpu.ctx(), &CoarseCells::new(r0, batch, cells).unwrap(), 2).unwrap();
    let res = 2 * r0;
    assert_eq!(s.counts(), vec![batch * res * res * res, batch * r0 * r0 * r0], "fully occupied levels");
    for (kind, cin, cout) in [(MapKind::Same, 5, 7), (MapKind::Same, 16, 8), (MapKind::Down, 6, 12)] {
        let (out_level, in_level) = match kind {
            MapKind::Down => (&s.levels[1], &s.levels[0]),
            _ => (&s.levels[0], &s.levels[0]),
        };
        let (n_in, n_out) = (in_level.count, out_level.count);
        let x = rng.vec(n_in * cin, 1.0);
        let w = rng.vec(TAPS * cin * cout, 0.3);
        let bias = rng.vec(cout, 0.5);
        // Sparse.
        let tx = gpu.upload(&x, &[n_in, cin], "x");
        let tw = gpu.upload(&w, &[TAPS, cin, cout], "W");
        let tb = gpu.upload(&bias, &[cout], "bias");
        let out = gpu.poisoned(&[n_out, cout], "sparse out");
        let mut rec = gpu.ctx().recorder("sparse");
        let conv = SparseConv { map: Some(out_level.map(kind).unwrap()), bias: Some(&tb), ..Default::default() };
        sparse_conv(&mut rec, &conv, SparseInput::plain(&tx), &tw, &out).unwrap();
        rec.finish().unwrap().run().unwrap();
        let sparse = gpu.read(&out);
        // Dense: scatter the rows into (B, C, X, Y, Z), map the weights, run Conv3d.
        let in_coords = coords(&gpu, in_level);
        let mut vol = vec![0f32; batch * cin * res * res * res];
        for (r, c) in in_coords.iter().enumerate() {
            let v = ((c[1] as usize) * res + c[2] as usize) * res + c[3] as usize;
            for ci in 0..cin {
                vol[(c[0] as usize * cin + ci) * res * res * res + v] = x[r * cin + ci];
            }
        }
        let mut wd = vec![0f32; cout * cin * 27];
        for k in 0..TAPS {
            for ci in 0..cin {
                for co in 0..cout {
                    wd[(co * cin + ci) * 27 + k] = w[(k * cin + ci) * cout + co];
                }
            }
        }
        let p = if kind == MapKind::Down { Conv3d::K3S2 } else { Conv3d::K3 };
        let o = p.out_size(res);
        let tv = gpu.upload(&vol, &[batch, cin, res, res, res], "volume");
        let twd = gpu.upload(&wd, &[cout, cin, 3, 3, 3], "w");
        let dout = gpu.poisoned(&[batch, cout, o, o, o], "dense out");
        let mut rec = gpu.ctx().recorder("dense");
        conv3d(&mut rec, p, &tv, &twd, Some(&tb), &dout).unwrap();
        rec.finish().unwrap().run().unwrap();
        let dense = gpu.read(&dout);
        let out_coords = coords(&gpu, out_level);
        let mut want = vec![0f32; n_out * cout];
        for (r, c) in out_coords.iter().enumerate() {
            let v = ((c[1] as usize) * o + c[2] as usize) * o + c[3] as usize;
            for co in 0..cout {
                want[r * cout + co] = dense[(c[0] as usize * cout + co) * o * o * o + v];
            }
        }
        assert_close_global(&format!("{kind:?} {cin}->{cout} sparse vs dense"), &sparse, &want, TOL);
    }
    drop(s);
    gpu.finish();
}
