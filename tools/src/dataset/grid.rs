//! SDF grids of procedural shapes, normalised into [-0.8, 0.8]^3 (the longest side spans it,
//! centred), sampled at cell centres (2i + 1) / N - 1, indexed [x][y][z].
//!
//! Evaluated per 8^3 block: the distance at the block centre bounds every voxel's (distances
//! are 1-Lipschitz). Blocks farther than their half-diagonal + 0.1 from the surface take the
//! centre value (right sign, magnitude above 0.1, so identical after the training clip of 0.05
//! and the occupancy threshold of 1/32); near the surface only the primitives that can be the
//! minimum there are evaluated per voxel, so values are exact.

use super::sdf::Shape;

const BLOCK: usize = 8;
const FAR: f32 = 0.1;

/// Normalisation of a shape into [-0.8, 0.8]^3: world p -> shape coordinates p / scale + centre.
pub fn normalisation(shape: &Shape) -> ([f32; 3], f32) {
    let (lo, hi) = shape.bounds();
    let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
    let half = (0..3).map(|d| (hi[d] - lo[d]) / 2.0).fold(0f32, f32::max);
    (c, 0.8 / half)
}

/// The res^3 grid of `shape` (res a multiple of 8), using `threads` threads.
pub fn sdf_grid(shape: &Shape, res: usize, threads: usize) -> Vec<f32> {
    assert!(res.is_multiple_of(BLOCK));
    let (c, s) = normalisation(shape);
    let to_shape = |p: [f32; 3]| [p[0] / s + c[0], p[1] / s + c[1], p[2] / s + c[2]];
    let cell = 2.0 / res as f32;
    let nb = res / BLOCK;
    let half_diag = BLOCK as f32 * cell * 3f32.sqrt() / 2.0;
    let mut out = vec![0f32; res * res * res];
    let slab = res * res * BLOCK; // one x-row of blocks
    std::thread::scope(|scope| {
        let chunks: Vec<(usize, &mut [f32])> = out.chunks_mut(slab).enumerate().collect();
        let per = chunks.len().div_ceil(threads.max(1));
        let mut it = chunks.into_iter();
        loop {
            let batch: Vec<(usize, &mut [f32])> = it.by_ref().take(per).collect();
            if batch.is_empty() {
                break;
            }
            scope.spawn(move || {
                let mut dist = vec![0f32; shape.parts.len()];
                let mut cand = Vec::new();
                for (bx, data) in batch {
                    for by in 0..nb {
                        for bz in 0..nb {
                            let centre =
                                [bx, by, bz].map(|b| (b * BLOCK) as f32 * cell + BLOCK as f32 * cell / 2.0 - 1.0);
                            let q = to_shape(centre);
                            let mut dmin = f32::MAX;
                            for (d, part) in dist.iter_mut().zip(&shape.parts) {
                                *d = part.distance(q) * s;
                                dmin = dmin.min(*d);
                            }
                            let far = dmin.abs() > half_diag + FAR;
                            cand.clear();
                            if !far {
                                cand.extend(
                                    dist.iter()
                                        .enumerate()
                                        .filter(|(_, &d)| d <= dmin + 2.0 * half_diag)
                                        .map(|(i, _)| i),
                                );
                            }
                            for lx in 0..BLOCK {
                                for ly in 0..BLOCK {
                                    let row = (lx * res + by * BLOCK + ly) * res + bz * BLOCK;
                                    for lz in 0..BLOCK {
                                        data[row + lz] = if far {
                                            dmin
                                        } else {
                                            let p = [bx * BLOCK + lx, by * BLOCK + ly, bz * BLOCK + lz]
                                                .map(|i| (2 * i + 1) as f32 / res as f32 - 1.0);
                                            let q = to_shape(p);
                                            cand.iter().map(|&i| shape.parts[i].distance(q)).fold(f32::MAX, f32::min)
                                                * s
                                        };
                                    }
                                }
                            }
                        }
                    }
                }
            });
        }
    });
    out
}

#[cfg(test)]
mod tests {
    use super::super::shapes::{build, Options, CATEGORIES};
    use super::*;

    #[test]
    fn grids_match_direct_evaluation_near_the_surface_and_fit_the_box() {
        for (cat, name) in CATEGORIES.iter().enumerate() {
            for index in 0..3 {
                let (shape, _) = build(cat, index, 1, Options::default());
                let res = 64;
                let g = sdf_grid(&shape, res, 2);
                let (c, s) = normalisation(&shape);
                let mut inside_lo = [f32::MAX; 3];
                let mut inside_hi = [f32::MIN; 3];
                for x in 0..res {
                    for y in 0..res {
                        for z in 0..res {
                            let p = [x, y, z].map(|i| (2 * i + 1) as f32 / res as f32 - 1.0);
                            let exact = shape.distance([p[0] / s + c[0], p[1] / s + c[1], p[2] / s + c[2]]) * s;
                            let v = g[(x * res + y) * res + z];
                            if exact.abs() < FAR {
                                assert!((v - exact).abs() < 1e-5, "{} {index}: {v} vs {exact}", name);
                            } else {
                                assert!(v.signum() == exact.signum() && v.abs() > 0.05, "{} {index}: far value", name);
                            }
                            if v < 0.0 {
                                for d in 0..3 {
                                    inside_lo[d] = inside_lo[d].min(p[d]);
                                    inside_hi[d] = inside_hi[d].max(p[d]);
                                }
                            }
                        }
                    }
                }
                let extent = (0..3).map(|d| inside_hi[d] - inside_lo[d]).fold(0f32, f32::max);
                assert!(
                    inside_lo.iter().all(|&v| v >= -0.81) && inside_hi.iter().all(|&v| v <= 0.81),
                    "{} {index}: outside",
                    name
                );
                assert!(extent > 1.2, "{} {index}: longest side {extent} should span about 1.6", name);
            }
        }
    }

    #[test]
    fn shapes_are_deterministic_and_varied() {
        for (cat, name) in CATEGORIES.iter().enumerate() {
            let a = sdf_grid(&build(cat, 5, 9, Options::default()).0, 16, 1);
            assert_eq!(a, sdf_grid(&build(cat, 5, 9, Options::default()).0, 16, 2), "deterministic");
            let variants: std::collections::BTreeSet<&str> =
                (0..40).map(|i| build(cat, i, 9, Options::default()).1).collect();
            assert!(variants.len() >= 3, "{}: variants {variants:?}", name);
        }
    }

    /// The training targets of the sketch model (a surface band |sdf| < 1/32, max-pooled to
    /// 32^3, research/train/train_occupancy.py) keep stacked bar levels apart: the column through
    /// the middle of a bar plane crosses each level and the top as separate runs of cells.
    #[test]
    fn stacked_bar_levels_stay_separate_in_32_cube_targets() {
        let stacked = Options { max_bar_levels: 3 };
        let (mut tables, mut separate) = (0, 0);
        for i in 0..160 {
            let (shape, name) = build(1, i, 0, stacked);
            let Some(levels) = name.strip_prefix("four-legs, ").and_then(|l| l.split(' ').next()) else {
                continue;
            };
            let levels: usize = levels.parse().expect("level count");
            let (res, pooled) = (64, 32);
            let g = sdf_grid(&shape, res, 2);
            let band = |x: usize, y: usize, z: usize| g[(x * res + y) * res + z].abs() < 1.0 / 32.0;
            let cell = |x: usize, y: usize, z: usize| {
                (0..8).any(|k| band(2 * x + (k >> 2), 2 * y + ((k >> 1) & 1), 2 * z + (k & 1)))
            };
            let x = pooled / 2;
            let runs = (0..pooled)
                .map(|z| (0..pooled).filter(|&y| cell(x, y, z) && (y == 0 || !cell(x, y - 1, z))).count())
                .max()
                .unwrap_or(0);
            tables += 1;
            separate += usize::from(runs > levels);
        }
        assert!(tables >= 20, "only {tables} tables with bars");
        assert!(separate * 10 >= tables * 9, "{separate} of {tables} tables keep their bar levels apart");
    }

    #[test]
    fn table_bar_levels_change_only_tables_with_stretchers() {
        let stacked = Options { max_bar_levels: 3 };
        let grid = |cat, i, o| sdf_grid(&build(cat, i, 0, o).0, 16, 1);
        let changed = (0..40).filter(|&i| grid(1, i, Options::default()) != grid(1, i, stacked)).count();
        assert!((5..40).contains(&changed), "{changed} of 40 tables changed");
        for cat in [0, 2, 3, 4] {
            for i in 0..5 {
                assert_eq!(grid(cat, i, Options::default()), grid(cat, i, stacked), "{} {i}", CATEGORIES[cat]);
            }
        }
    }
}
