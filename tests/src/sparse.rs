//! Helpers of the sparse tests: random occupied-cell sets, reading structure levels back, and
//! moving per-node tensors between las-vk's row order and another order (ocnn's, or the CPU
//! reference's) by coordinates.

use std::collections::HashMap;

use lasvk_engine::sparse::{CoarseCells, SparseLevel};

use crate::{Gpu, Rng};

/// Random balls of occupied cells at resolution r0 for each of `batch` samples, optionally
/// with cells on the grid boundary (faces, edges, corners).
pub fn random_cells(rng: &mut Rng, r0: usize, batch: usize, balls: usize, boundary: bool) -> CoarseCells {
    let mut cells = Vec::new();
    for b in 0..batch as u32 {
        for _ in 0..balls {
            let c: Vec<f32> = (0..3).map(|_| (rng.uniform() * 0.5 + 0.5) * r0 as f32).collect();
            let rad = (0.05 + 0.2 * (rng.uniform() * 0.5 + 0.5)) * r0 as f32;
            for x in 0..r0 {
                for y in 0..r0 {
                    for z in 0..r0 {
                        let d = [x as f32 + 0.5 - c[0], y as f32 + 0.5 - c[1], z as f32 + 0.5 - c[2]];
                        if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < rad {
                            cells.push([b, x as u32, y as u32, z as u32]);
                        }
                    }
                }
            }
        }
        if boundary {
            let m = r0 as u32 - 1;
            cells.extend([[b, 0, 0, 0], [b, m, m, m], [b, 0, 3 % r0 as u32, 1], [b, m, 0, 2 % r0 as u32]]);
        }
        cells.push([b, 1, 1, 1]); // never an empty sample
    }
    CoarseCells::sorted(r0, batch, cells).unwrap()
}

/// Coordinates of a level, in its row order.
pub fn coords(gpu: &Gpu, level: &SparseLevel) -> Vec<[u32; 4]> {
    gpu.read_u32(&level.coords).chunks_exact(4).map(|c| [c[0], c[1], c[2], c[3]]).collect()
}

/// Row of each coordinate.
pub fn row_index(coords: &[[u32; 4]]) -> HashMap<[u32; 4], usize> {
    coords.iter().enumerate().map(|(i, &c)| (c, i)).collect()
}

/// Rows of `values` (row width `width`, in the order of `from`) rearranged into the order of `to`.
pub fn permute_rows(values: &[f32], width: usize, from: &[[u32; 4]], to: &[[u32; 4]]) -> Vec<f32> {
    assert_eq!(from.len(), to.len(), "row counts differ");
    let index = row_index(from);
    let mut out = Vec::with_capacity(values.len());
    for c in to {
        let r = *index.get(c).unwrap_or_else(|| panic!("node {c:?} missing"));
        out.extend_from_slice(&values[r * width..(r + 1) * width]);
    }
    out
}

/// A map (rows x taps, -1 missing) expressed as coordinates of the referenced nodes, so maps of
/// two row orders compare directly.
pub fn map_as_coords(map: &[i32], taps: usize, target: &[[u32; 4]]) -> Vec<Option<[u32; 4]>> {
    map.iter()
        .map(|&v| (v >= 0).then(|| target[v as usize]))
        .collect::<Vec<_>>()
        .chunks(taps)
        .flat_map(|c| c.to_vec())
        .collect()
}
