//! The generation metrics of the paper (after PointFlow), from Chamfer distances:
//! MMD (mean over references of the distance to the nearest generated shape), COV (the
//! fraction of references that are the nearest reference of some generated shape), 1-NNA
//! (leave-one-out 1-nearest-neighbour accuracy on generated + reference, 50% ideal), and the
//! nearest-reference category accuracy.

/// Distances between a generated set (rows) and a reference set (columns), plus the two
/// within-set matrices for 1-NNA.
pub struct Distances<'a> {
    pub gen_ref: &'a [Vec<f32>],
    pub gen_gen: &'a [Vec<f32>],
    pub ref_ref: &'a [Vec<f32>],
}

/// MMD, COV (0..1) and 1-NNA (0..1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SetMetrics {
    pub mmd: f64,
    pub cov: f64,
    pub nna: f64,
}

fn argmin(v: impl Iterator<Item = f32>) -> (usize, f32) {
    v.enumerate().fold((usize::MAX, f32::INFINITY), |best, (i, d)| if d < best.1 { (i, d) } else { best })
}

pub fn set_metrics(d: &Distances<'_>) -> SetMetrics {
    let (g, r) = (d.gen_ref.len(), d.ref_ref.len());
    assert!(g > 0 && r > 0, "metrics of an empty set");
    let mmd = (0..r).map(|j| f64::from(argmin(d.gen_ref.iter().map(|row| row[j])).1)).sum::<f64>() / r as f64;
    let mut covered = vec![false; r];
    for row in d.gen_ref {
        covered[argmin(row.iter().copied()).0] = true;
    }
    let cov = covered.iter().filter(|&&c| c).count() as f64 / r as f64;
    // 1-NNA: a sample is right when its nearest other sample comes from its own set.
    let mut right = 0usize;
    for i in 0..g {
        let own = argmin((0..g).map(|k| if k == i { f32::INFINITY } else { d.gen_gen[i][k] })).1;
        let other = argmin(d.gen_ref[i].iter().copied()).1;
        right += usize::from(own < other);
    }
    for j in 0..r {
        let own = argmin((0..r).map(|k| if k == j { f32::INFINITY } else { d.ref_ref[j][k] })).1;
        let other = argmin(d.gen_ref.iter().map(|row| row[j])).1;
        right += usize::from(own < other);
    }
    SetMetrics { mmd, cov, nna: right as f64 / (g + r) as f64 }
}

/// Index of the nearest reference per generated shape.
pub fn nearest(gen_ref: &[Vec<f32>]) -> Vec<usize> {
    gen_ref.iter().map(|row| argmin(row.iter().copied()).0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    type Matrix = Vec<Vec<f32>>;

    /// Shapes as numbers on a line; the distance is |a - b|.
    fn matrices(gen: &[f32], refs: &[f32]) -> (Matrix, Matrix, Matrix) {
        let m = |a: &[f32], b: &[f32]| a.iter().map(|x| b.iter().map(|y| (x - y).abs()).collect()).collect();
        (m(gen, refs), m(gen, gen), m(refs, refs))
    }

    #[test]
    fn hand_computed_cases() {
        // Generated shapes equal to two of four references.
        let (gr, gg, rr) = matrices(&[0.0, 10.0], &[0.0, 10.0, 24.0, 30.0]);
        let m = set_metrics(&Distances { gen_ref: &gr, gen_gen: &gg, ref_ref: &rr });
        assert_eq!(m.cov, 0.5);
        assert_eq!(m.mmd, (0.0 + 0.0 + 14.0 + 20.0) / 4.0);
        // gen 0 and 1: nearest other is a reference at distance 0 -> wrong. refs 0, 1: nearest
        // other is the generated copy (0 < 10) -> wrong; refs 2, 3: nearest is a reference -> right.
        assert_eq!(m.nna, 2.0 / 6.0);
        assert_eq!(nearest(&gr), vec![0, 1]);
        // Far-off generated shapes: every sample's nearest neighbour is in its own set.
        let (gr, gg, rr) = matrices(&[100.0, 101.0], &[0.0, 1.0, 2.0]);
        let m = set_metrics(&Distances { gen_ref: &gr, gen_gen: &gg, ref_ref: &rr });
        assert_eq!((m.nna, m.cov), (1.0, 1.0 / 3.0));
    }
}
