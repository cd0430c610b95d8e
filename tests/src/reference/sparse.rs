//! Plain-Rust references of the sparse structure and ops, written straight from
//! docs/spec-notes.md sections 3-4: node sets per depth in ocnn's row order (batch, then Morton key with x as
//! the most significant bit), coordinate-lookup kernel maps, gather convolutions and the
//! per-sample GroupNorm, accumulated in f64.

use std::collections::HashMap;

use lasvk_engine::sparse::{clip_bounds, tap_offset, CoarseCells, MapKind, TAPS};

/// Morton key of (x, y, z) at `depth`: bit 3j+2 is x_j, 3j+1 is y_j, 3j is z_j.
pub fn morton(c: [u32; 3], depth: u32) -> u64 {
    let mut key = 0u64;
    for j in 0..depth {
        key |= u64::from((c[0] >> j) & 1) << (3 * j + 2);
        key |= u64::from((c[1] >> j) & 1) << (3 * j + 1);
        key |= u64::from((c[2] >> j) & 1) << (3 * j);
    }
    key
}

/// Non-empty nodes of one depth, in ocnn order, with a coordinate index.
pub struct RefLevel {
    pub depth: u32,
    pub nodes: Vec<[u32; 4]>,
    pub index: HashMap<[u32; 4], usize>,
}

impl RefLevel {
    fn new(depth: u32, mut nodes: Vec<[u32; 4]>) -> Self {
        nodes.sort_unstable_by_key(|n| (n[0], morton([n[1], n[2], n[3]], depth)));
        nodes.dedup();
        let index = nodes.iter().enumerate().map(|(i, &n)| (n, i)).collect();
        RefLevel { depth, nodes, index }
    }

    /// Rows per sample.
    pub fn sample_rows(&self, batch: usize) -> Vec<usize> {
        let mut rows = vec![0; batch];
        for n in &self.nodes {
            rows[n[0] as usize] += 1;
        }
        rows
    }

    fn find(&self, b: u32, p: [i64; 3]) -> i32 {
        let extent = 1i64 << self.depth;
        if p.iter().any(|&v| v < 0 || v >= extent) {
            return -1;
        }
        self.index.get(&[b, p[0] as u32, p[1] as u32, p[2] as u32]).map_or(-1, |&i| i as i32)
    }
}

/// The node sets of `levels` depths, leaves first (docs/spec-notes.md sections 3.1 and 3.3).
pub fn levels(cells: &CoarseCells, levels: usize) -> Vec<RefLevel> {
    let res = 2 * cells.r0;
    let leaf_depth = cells.leaf_depth();
    let (lo, hi) = clip_bounds(res);
    let mut leaves = Vec::new();
    for c in &cells.cells {
        for t in 0..8u32 {
            let f = [2 * c[1] + (t >> 2), 2 * c[2] + ((t >> 1) & 1), 2 * c[3] + (t & 1)];
            if f.iter().all(|&v| (lo..=hi).contains(&v)) {
                leaves.push([c[0], f[0], f[1], f[2]]);
            }
        }
    }
    let mut out = vec![RefLevel::new(leaf_depth, leaves)];
    for l in 1..levels {
        let finer = &out[l - 1];
        let nodes = finer.nodes.iter().map(|n| [n[0], n[1] >> 1, n[2] >> 1, n[3] >> 1]).collect();
        out.push(RefLevel::new(leaf_depth - l as u32, nodes));
    }
    out
}

/// The kernel map of `target` (27 rows per node, -1 missing): `Same` looks up `target` itself,
/// `Down` the finer level at 2c + offset, `Up` the coarser level's parent of an existing
/// neighbour in `target`.
pub fn kernel_map(kind: MapKind, target: &RefLevel, other: &RefLevel) -> Vec<i32> {
    let mut map = Vec::with_capacity(target.nodes.len() * TAPS);
    for n in &target.nodes {
        let c = [i64::from(n[1]), i64::from(n[2]), i64::from(n[3])];
        for k in 0..TAPS {
            let o = tap_offset(k).map(i64::from);
            let p = [c[0] + o[0], c[1] + o[1], c[2] + o[2]];
            map.push(match kind {
                MapKind::Same => target.find(n[0], p),
                MapKind::Down => other.find(n[0], [2 * c[0] + o[0], 2 * c[1] + o[1], 2 * c[2] + o[2]]),
                MapKind::Up => {
                    if target.find(n[0], p) >= 0 {
                        other.find(n[0], p.map(|v| v >> 1))
                    } else {
                        -1
                    }
                }
            });
        }
    }
    map
}

/// Parent rows of `target` in the coarser level.
pub fn parents(target: &RefLevel, coarser: &RefLevel) -> Vec<usize> {
    target.nodes.iter().map(|n| coarser.index[&[n[0], n[1] >> 1, n[2] >> 1, n[3] >> 1]]).collect()
}

/// out[r, co] = bias + sum_k sum_ci w[k, ci, co] * x[map[r, k], ci] (taps = map row width; 1 with
/// an identity map for Conv1x1 in (27-less) layout (1, cin, cout)).
pub fn conv(map: &[i32], taps: usize, x: &[f32], cin: usize, w: &[f32], bias: Option<&[f32]>, cout: usize) -> Vec<f32> {
    let n = map.len() / taps;
    assert_eq!(w.len(), taps * cin * cout);
    let mut out = vec![0f32; n * cout];
    let mut acc = vec![0f64; cout];
    for r in 0..n {
        acc.iter_mut().enumerate().for_each(|(co, a)| *a = bias.map_or(0.0, |b| f64::from(b[co])));
        for k in 0..taps {
            let src = map[r * taps + k];
            if src < 0 {
                continue;
            }
            let xs = &x[src as usize * cin..(src as usize + 1) * cin];
            for (ci, &xv) in xs.iter().enumerate() {
                let wrow = &w[(k * cin + ci) * cout..(k * cin + ci + 1) * cout];
                for (a, &wv) in acc.iter_mut().zip(wrow) {
                    *a += f64::from(xv) * f64::from(wv);
                }
            }
        }
        for (o, a) in out[r * cout..(r + 1) * cout].iter_mut().zip(&acc) {
            *o = *a as f32;
        }
    }
    out
}

/// LAS OctreeGroupNorm on (rows, C) with contiguous samples of `sample_rows` rows:
/// inv = 1 / (n * Cg + 1e-5), two-pass statistics, eps in the sqrt; f64.
pub fn group_norm(
    x: &[f32],
    c: usize,
    sample_rows: &[usize],
    groups: usize,
    gamma: &[f32],
    beta: &[f32],
    silu: bool,
) -> Vec<f32> {
    let cg = c / groups;
    let mut out = vec![0f32; x.len()];
    let mut start = 0;
    for &n in sample_rows {
        let inv = 1.0 / ((n * cg) as f64 + 1e-5);
        for g in 0..groups {
            let elems = || (start..start + n).flat_map(move |r| (g * cg..(g + 1) * cg).map(move |ch| r * c + ch));
            let mean = elems().map(|i| f64::from(x[i])).sum::<f64>() * inv;
            let var = elems().map(|i| (f64::from(x[i]) - mean).powi(2)).sum::<f64>() * inv;
            let rstd = 1.0 / (var + 1e-5).sqrt();
            for i in elems() {
                let ch = i % c;
                let v = (f64::from(x[i]) - mean) * rstd * f64::from(gamma[ch]) + f64::from(beta[ch]);
                out[i] = if silu { (v / (1.0 + (-v).exp())) as f32 } else { v as f32 };
            }
        }
        start += n;
    }
    out
}

/// Row-wise concat of two (rows, C1) and (rows, C2) matrices.
pub fn concat_rows(x: &[f32], c1: usize, x2: &[f32], c2: usize) -> Vec<f32> {
    let n = x.len() / c1.max(1);
    let mut out = Vec::with_capacity(n * (c1 + c2));
    for r in 0..n {
        out.extend_from_slice(&x[r * c1..(r + 1) * c1]);
        out.extend_from_slice(&x2[r * c2..(r + 1) * c2]);
    }
    out
}
