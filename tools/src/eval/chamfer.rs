//! Chamfer distance between point clouds: mean squared distance to the nearest point, both
//! ways, summed (the PointFlow / LAS-Diffusion convention). Exact, brute force in one pass
//! that gathers both directions; AVX2 + FMA when the CPU has them.

/// A point cloud, coordinates split into three arrays (vectorises).
#[derive(Clone, Debug)]
pub struct Cloud {
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
}

impl Cloud {
    pub fn len(&self) -> usize {
        self.x.len()
    }
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }
}

/// Chamfer distance (squared Euclidean): mean_a min_b |a - b|^2 + mean_b min_a |a - b|^2.
pub fn chamfer(a: &Cloud, b: &Cloud) -> f32 {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU has AVX2 and FMA, checked just above.
        return unsafe { chamfer_avx2(a, b) };
    }
    chamfer_portable(a, b)
}

/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn chamfer_avx2(a: &Cloud, b: &Cloud) -> f32 {
    chamfer_portable(a, b)
}

#[inline(always)]
fn chamfer_portable(a: &Cloud, b: &Cloud) -> f32 {
    assert!(!a.is_empty() && !b.is_empty(), "chamfer of an empty cloud");
    let n = b.len();
    let mut col = vec![f32::INFINITY; n];
    let (bx, by, bz) = (&b.x[..n], &b.y[..n], &b.z[..n]);
    let mut sum_a = 0f64;
    for i in 0..a.len() {
        let (ax, ay, az) = (a.x[i], a.y[i], a.z[i]);
        let mut row = f32::INFINITY;
        for j in 0..n {
            let (dx, dy, dz) = (bx[j] - ax, by[j] - ay, bz[j] - az);
            let d = dx * dx + dy * dy + dz * dz;
            row = if d < row { d } else { row };
            col[j] = if d < col[j] { d } else { col[j] };
        }
        sum_a += f64::from(row);
    }
    let sum_b: f64 = col.iter().map(|&v| f64::from(v)).sum();
    (sum_a / a.len() as f64 + sum_b / n as f64) as f32
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(p: &[[f32; 3]]) -> Cloud {
        Cloud {
            x: p.iter().map(|v| v[0]).collect(),
            y: p.iter().map(|v| v[1]).collect(),
            z: p.iter().map(|v| v[2]).collect(),
        }
    }

    #[test]
    fn matches_a_direct_evaluation() {
        let mut s = 12345u64;
        let mut u = || {
            s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let a: Vec<[f32; 3]> = (0..37).map(|_| [u(), u(), u()]).collect();
        let b: Vec<[f32; 3]> = (0..53).map(|_| [u(), u(), u()]).collect();
        let d2 = |p: [f32; 3], q: [f32; 3]| (0..3).map(|k| f64::from(p[k] - q[k]).powi(2)).sum::<f64>();
        let one = |x: &[[f32; 3]], y: &[[f32; 3]]| {
            x.iter().map(|&p| y.iter().map(|&q| d2(p, q)).fold(f64::MAX, f64::min)).sum::<f64>() / x.len() as f64
        };
        let want = one(&a, &b) + one(&b, &a);
        let got = f64::from(chamfer(&cloud(&a), &cloud(&b)));
        assert!((got - want).abs() <= 1e-5 * want, "{got} vs {want}");
        assert!((f64::from(chamfer(&cloud(&b), &cloud(&a))) - want).abs() <= 1e-5 * want, "symmetric");
        assert_eq!(chamfer(&cloud(&a), &cloud(&a)), 0.0);
        assert_eq!(chamfer(&cloud(&[[1.0, 2.0, 3.0]]), &cloud(&[[11.0, 2.0, 3.0]])), 200.0, "2 * 10^2");
    }
}
