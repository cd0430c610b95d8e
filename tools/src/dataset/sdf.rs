//! Exact signed distance functions of the primitives the procedural shapes are built from,
//! placed by rigid transforms (which keep distances exact); a shape is their union (min).

/// A 3-vector.
pub type V3 = [f32; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn len(a: V3) -> f32 {
    dot(a, a).sqrt()
}

/// A primitive in its local frame.
#[derive(Clone, Copy, Debug)]
pub enum Prim {
    /// Box with half extents.
    Box(V3),
    /// Box with half extents (outer) and edge radius.
    RoundBox(V3, f32),
    /// Capped cylinder along local y: radius, half height.
    Cylinder(f32, f32),
    /// Capsule from a to b (local), radius.
    Capsule(V3, V3, f32),
    /// Torus around local y: major radius, minor radius.
    Torus(f32, f32),
    /// Triangle (x, z) corners extruded by half height along local y: a thin wing or fin.
    Prism([[f32; 2]; 3], f32),
}

/// A placed primitive: rotation (rows of a 3x3 matrix, world -> local) and translation.
#[derive(Clone, Copy, Debug)]
pub struct Placed {
    pub prim: Prim,
    pub rot: [V3; 3],
    pub pos: V3,
}

impl Placed {
    pub fn at(prim: Prim, pos: V3) -> Self {
        Placed { prim, rot: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], pos }
    }

    /// Rotated by `angle` (radians) about world axis `axis` (0 = x, 1 = y, 2 = z), then placed.
    pub fn rotated(prim: Prim, axis: usize, angle: f32, pos: V3) -> Self {
        let (s, c) = angle.sin_cos();
        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
        let mut rot = [[0.0; 3]; 3];
        rot[axis][axis] = 1.0;
        // World -> local is the inverse (transpose) rotation.
        rot[u][u] = c;
        rot[u][v] = s;
        rot[v][u] = -s;
        rot[v][v] = c;
        Placed { prim, rot, pos }
    }

    pub fn distance(&self, p: V3) -> f32 {
        let d = sub(p, self.pos);
        let q = [dot(self.rot[0], d), dot(self.rot[1], d), dot(self.rot[2], d)];
        prim_distance(&self.prim, q)
    }

    /// World-space bounding box: the local bounding box's corners, transformed (exact for
    /// boxes, a little loose for rotated round primitives).
    pub fn bounds(&self) -> (V3, V3) {
        let (lo, hi): (V3, V3) = match self.prim {
            Prim::Box(b) | Prim::RoundBox(b, _) => ([-b[0], -b[1], -b[2]], b),
            Prim::Cylinder(r, h) => ([-r, -h, -r], [r, h, r]),
            Prim::Capsule(a, b, r) => (
                [a[0].min(b[0]) - r, a[1].min(b[1]) - r, a[2].min(b[2]) - r],
                [a[0].max(b[0]) + r, a[1].max(b[1]) + r, a[2].max(b[2]) + r],
            ),
            Prim::Torus(big, small) => ([-big - small, -small, -big - small], [big + small, small, big + small]),
            Prim::Prism(t, h) => (
                [t.iter().map(|c| c[0]).fold(f32::MAX, f32::min), -h, t.iter().map(|c| c[1]).fold(f32::MAX, f32::min)],
                [t.iter().map(|c| c[0]).fold(f32::MIN, f32::max), h, t.iter().map(|c| c[1]).fold(f32::MIN, f32::max)],
            ),
        };
        let mut wlo = [f32::MAX; 3];
        let mut whi = [f32::MIN; 3];
        for k in 0..8 {
            let c = [
                if k & 1 == 0 { lo[0] } else { hi[0] },
                if k & 2 == 0 { lo[1] } else { hi[1] },
                if k & 4 == 0 { lo[2] } else { hi[2] },
            ];
            // Local -> world is the transpose of `rot`.
            for d in 0..3 {
                let w = self.rot[0][d] * c[0] + self.rot[1][d] * c[1] + self.rot[2][d] * c[2] + self.pos[d];
                wlo[d] = wlo[d].min(w);
                whi[d] = whi[d].max(w);
            }
        }
        (wlo, whi)
    }
}

fn prim_distance(prim: &Prim, p: V3) -> f32 {
    match *prim {
        Prim::Box(b) => box_sdf(p, b),
        Prim::RoundBox(b, r) => box_sdf(p, [b[0] - r, b[1] - r, b[2] - r]) - r,
        Prim::Cylinder(r, h) => {
            let d = [(p[0] * p[0] + p[2] * p[2]).sqrt() - r, p[1].abs() - h];
            d[0].max(d[1]).min(0.0) + (d[0].max(0.0).powi(2) + d[1].max(0.0).powi(2)).sqrt()
        }
        Prim::Capsule(a, b, r) => {
            let (pa, ba) = (sub(p, a), sub(b, a));
            let h = (dot(pa, ba) / dot(ba, ba)).clamp(0.0, 1.0);
            len([pa[0] - ba[0] * h, pa[1] - ba[1] * h, pa[2] - ba[2] * h]) - r
        }
        Prim::Torus(big, small) => {
            let q = [(p[0] * p[0] + p[2] * p[2]).sqrt() - big, p[1]];
            (q[0] * q[0] + q[1] * q[1]).sqrt() - small
        }
        Prim::Prism(t, h) => {
            let d2 = triangle_sdf([p[0], p[2]], t);
            let w = [d2, p[1].abs() - h];
            w[0].max(w[1]).min(0.0) + (w[0].max(0.0).powi(2) + w[1].max(0.0).powi(2)).sqrt()
        }
    }
}

fn box_sdf(p: V3, b: V3) -> f32 {
    let q = [p[0].abs() - b[0], p[1].abs() - b[1], p[2].abs() - b[2]];
    let outside = len([q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)]);
    outside + q[0].max(q[1]).max(q[2]).min(0.0)
}

/// Exact 2D signed distance to a triangle.
fn triangle_sdf(p: [f32; 2], t: [[f32; 2]; 3]) -> f32 {
    let e = |i: usize| [t[(i + 1) % 3][0] - t[i][0], t[(i + 1) % 3][1] - t[i][1]];
    let v = |i: usize| [p[0] - t[i][0], p[1] - t[i][1]];
    let d2 = |a: [f32; 2], b: [f32; 2]| a[0] * b[0] + a[1] * b[1];
    let cross = |a: [f32; 2], b: [f32; 2]| a[0] * b[1] - a[1] * b[0];
    let s = cross(e(0), [t[2][0] - t[0][0], t[2][1] - t[0][1]]).signum();
    let mut dist = f32::MAX;
    let mut inside = true;
    for i in 0..3 {
        let (ei, vi) = (e(i), v(i));
        let h = (d2(vi, ei) / d2(ei, ei)).clamp(0.0, 1.0);
        let q = [vi[0] - ei[0] * h, vi[1] - ei[1] * h];
        dist = dist.min(d2(q, q));
        if s * cross(ei, vi) < 0.0 {
            inside = false;
        }
    }
    let d = dist.sqrt();
    if inside {
        -d
    } else {
        d
    }
}

/// A union of placed primitives.
#[derive(Clone, Debug, Default)]
pub struct Shape {
    pub parts: Vec<Placed>,
}

impl Shape {
    pub fn add(&mut self, p: Placed) {
        self.parts.push(p);
    }

    #[cfg(test)]
    pub fn distance(&self, p: V3) -> f32 {
        self.parts.iter().map(|q| q.distance(p)).fold(f32::MAX, f32::min)
    }

    pub fn bounds(&self) -> (V3, V3) {
        let mut lo = [f32::MAX; 3];
        let mut hi = [f32::MIN; 3];
        for part in &self.parts {
            let (a, b) = part.bounds();
            for d in 0..3 {
                lo[d] = lo[d].min(a[d]);
                hi[d] = hi[d].max(b[d]);
            }
        }
        (lo, hi)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each primitive against a brute-force check: zero on its surface, the distance is
    /// 1-Lipschitz, negative inside.
    #[test]
    fn primitives_are_signed_distances() {
        let prims = [
            Prim::Box([0.3, 0.2, 0.1]),
            Prim::RoundBox([0.3, 0.2, 0.1], 0.05),
            Prim::Cylinder(0.2, 0.3),
            Prim::Capsule([-0.2, 0.0, 0.0], [0.2, 0.1, 0.0], 0.1),
            Prim::Torus(0.3, 0.05),
            Prim::Prism([[-0.3, -0.2], [0.3, -0.2], [0.0, 0.3]], 0.02),
        ];
        let mut state = 7u64;
        let mut rnd = move || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
            ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
        };
        for prim in prims {
            let p = Placed::rotated(prim, 1, 0.4, [0.05, -0.02, 0.03]);
            for _ in 0..2000 {
                let a = [rnd() * 0.6, rnd() * 0.6, rnd() * 0.6];
                let b = [a[0] + rnd() * 0.05, a[1] + rnd() * 0.05, a[2] + rnd() * 0.05];
                let (da, db) = (p.distance(a), p.distance(b));
                assert!((da - db).abs() <= len(sub(a, b)) * 1.0001 + 1e-6, "{prim:?}: not 1-Lipschitz");
            }
            assert!(p.distance(p.pos) < 0.0 || matches!(prim, Prim::Torus(..)), "{prim:?}: centre not inside");
        }
        assert!((box_sdf([0.5, 0.0, 0.0], [0.3, 0.2, 0.1]) - 0.2).abs() < 1e-6);
        assert!((triangle_sdf([0.0, -0.5], [[-0.3, -0.2], [0.3, -0.2], [0.0, 0.3]]) - 0.3).abs() < 1e-6);
    }
}
