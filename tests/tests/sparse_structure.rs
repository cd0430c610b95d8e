//! The GPU sparse structure against the CPU reference of docs/spec-notes.md section 3 on fresh random
//! shapes (batch > 1, boundary cells with clipped leaves, several resolutions): node sets,
//! per-sample counts, and every kernel map compared by coordinates; and determinism.

use lasvk_engine::sparse::{CoarseCells, MapKind, SparseStructure, TAPS};
use lasvk_tests::reference::sparse as reference;
use lasvk_tests::sparse::{coords, map_as_coords, random_cells};
use lasvk_tests::{Gpu, Rng};

fn check_against_reference(gpu: &Gpu, cells: &CoarseCells, levels: usize) {
    let s = SparseStructure::from_cells(gpu.ctx(), cells, levels).unwrap();
    let want = reference::levels(cells, levels);
    let got: Vec<Vec<[u32; 4]>> = s.levels.iter().map(|l| coords(gpu, l)).collect();
    for (l, (g, w)) in got.iter().zip(&want).enumerate() {
        let what = format!("r0={} batch={} depth {}", cells.r0, cells.batch, w.depth);
        assert_eq!(s.levels[l].depth, w.depth);
        let mut sorted = g.clone();
        sorted.sort_unstable_by_key(|n| (n[0], reference::morton([n[1], n[2], n[3]], w.depth)));
        assert_eq!(sorted, w.nodes, "{what}: node set");
        assert_eq!(s.levels[l].sample_rows, w.sample_rows(cells.batch), "{what}: rows per sample");
        // Rows of a sample are contiguous and in sample order.
        assert!(g.windows(2).all(|p| p[0][0] <= p[1][0]), "{what}: samples interleave");
        let level = &s.levels[l];
        let read_map = |t: &lasvk_engine::Tensor| gpu.read_u32(t).into_iter().map(|v| v as i32).collect::<Vec<_>>();
        // Compare each map as coordinates, row by row in the reference order.
        let check = |kind: MapKind, other: usize| {
            let gm = map_as_coords(&read_map(level.map(kind).unwrap()), TAPS, &got[other]);
            let ref_map = reference::kernel_map(kind, w, &want[other]);
            let valid = ref_map.iter().filter(|&&v| v >= 0).count() as u64;
            assert_eq!(s.valid_taps(w.depth, kind).unwrap(), valid, "{what}: valid {kind:?} taps");
            let wm = map_as_coords(&ref_map, TAPS, &want[other].nodes);
            let index = lasvk_tests::sparse::row_index(g);
            for (ri, node) in w.nodes.iter().enumerate() {
                let gr = index[node];
                assert_eq!(
                    gm[gr * TAPS..(gr + 1) * TAPS],
                    wm[ri * TAPS..(ri + 1) * TAPS],
                    "{what}: {kind:?} map of {node:?}"
                );
            }
        };
        check(MapKind::Same, l);
        if l > 0 {
            check(MapKind::Down, l - 1);
        } else {
            assert!(level.down.is_none());
        }
        if l + 1 < levels {
            check(MapKind::Up, l + 1);
            let parents = gpu.read_u32(level.parent.as_ref().unwrap());
            for (r, &p) in parents.iter().enumerate() {
                let (c, pc) = (g[r], got[l + 1][p as usize]);
                assert_eq!([c[0], c[1] >> 1, c[2] >> 1, c[3] >> 1], pc, "{what}: parent of {c:?}");
            }
        } else {
            assert!(level.up.is_none() && level.parent.is_none());
        }
    }
    drop(s);
}

#[test]
fn structure_matches_reference_on_random_shapes() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("structure_matches_reference_on_random_shapes");
    check_against_reference(&gpu, &random_cells(&mut rng, 8, 3, 2, true), 4);
    check_against_reference(&gpu, &random_cells(&mut rng, 16, 2, 3, false), 5);
    // r0 = 64: leaves at 128^3, boundary leaves clipped.
    check_against_reference(&gpu, &random_cells(&mut rng, 64, 2, 1, true), 5);
    // A single cell, and a lone corner cell (one surviving leaf).
    check_against_reference(&gpu, &CoarseCells::new(64, 1, vec![[0, 31, 2, 40]]).unwrap(), 5);
    check_against_reference(&gpu, &CoarseCells::new(64, 1, vec![[0, 63, 63, 63]]).unwrap(), 5);
    gpu.finish();
}

#[test]
fn structure_build_is_deterministic_and_merges_duplicates() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("structure_build_is_deterministic_and_merges_duplicates");
    let cells = random_cells(&mut rng, 16, 2, 3, true);
    let a = SparseStructure::from_cells(gpu.ctx(), &cells, 4).unwrap();
    let b = SparseStructure::from_cells(gpu.ctx(), &cells, 4).unwrap();
    for (la, lb) in a.levels.iter().zip(&b.levels) {
        assert_eq!(coords(&gpu, la), coords(&gpu, lb), "depth {}: row order differs between builds", la.depth);
        assert_eq!(gpu.read_u32(&la.neighbors), gpu.read_u32(&lb.neighbors));
    }
    // Duplicated cells give the same node sets.
    let mut twice = cells.cells.clone();
    twice.extend_from_slice(&cells.cells);
    twice.sort_unstable();
    let dup = SparseStructure::from_cells(gpu.ctx(), &CoarseCells::new(16, 2, twice).unwrap(), 4).unwrap();
    assert_eq!(dup.counts(), a.counts());
    drop((a, b, dup));
    gpu.finish();
}

#[test]
fn structure_rejects_bad_requests() {
    let gpu = Gpu::new();
    let cells = CoarseCells::new(4, 1, vec![[0, 1, 2, 3]]).unwrap();
    let e = SparseStructure::from_cells(gpu.ctx(), &cells, 4).err().unwrap().to_string();
    assert!(e.contains("4 levels requested, leaves at depth 3"), "{e}");
    let s = SparseStructure::from_cells(gpu.ctx(), &cells, 3).unwrap();
    let e = s.level(7).err().unwrap().to_string();
    assert!(e.contains("depths 1..=3, not 7"), "{e}");
    let e = s.levels[0].map(MapKind::Down).err().unwrap().to_string();
    assert!(e.contains("no Down map"), "{e}");
    drop(s);
    gpu.finish();
}
