//! Marching cubes at level 0 on a dense grid. The case table is derived, not typed in: for each
//! of the 256 corner configurations the iso-lines on the six faces are joined into closed loops
//! over the cut edges. A face with four cut edges (the ambiguous saddle) always separates its
//! two inside corners; since the rule depends only on the face, both cubes sharing a face agree
//! and the surface is watertight. Loops are fanned into triangles, each oriented along the
//! field's gradient (outward, towards positive values), and vertices on shared edges are shared.

use std::collections::HashMap;
use std::sync::OnceLock;

use glam::Vec3;

use super::grid::SdfGrid;
use super::Mesh;

/// Corner k of a cell sits at offset (k & 1, k >> 1 & 1, k >> 2 & 1).
fn corner(k: usize) -> [usize; 3] {
    [k & 1, (k >> 1) & 1, (k >> 2) & 1]
}

/// The 12 cell edges as corner pairs.
fn edges() -> &'static [(usize, usize); 12] {
    static EDGES: OnceLock<[(usize, usize); 12]> = OnceLock::new();
    EDGES.get_or_init(|| {
        let mut e = Vec::new();
        for a in 0..8usize {
            for b in a + 1..8 {
                if (a ^ b).is_power_of_two() {
                    e.push((a, b));
                }
            }
        }
        e.try_into().unwrap()
    })
}

/// Loops of cut edges per configuration (bit k set: corner k inside, value < 0).
fn table() -> &'static Vec<Vec<Vec<usize>>> {
    static TABLE: OnceLock<Vec<Vec<Vec<usize>>>> = OnceLock::new();
    TABLE.get_or_init(|| (0..256).map(loops_of).collect())
}

fn loops_of(config: usize) -> Vec<Vec<usize>> {
    let inside = |k: usize| config >> k & 1 == 1;
    let edge_of = |a: usize, b: usize| edges().iter().position(|&(p, q)| (p, q) == (a.min(b), a.max(b))).unwrap();
    let mut links: Vec<Vec<usize>> = vec![Vec::new(); 12];
    for axis in 0..3 {
        for side in 0..2 {
            // The face's corners in cyclic order.
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let ring: Vec<usize> =
                [(0, 0), (1, 0), (1, 1), (0, 1)].iter().map(|&(a, b)| (side << axis) | (a << u) | (b << v)).collect();
            let cut: Vec<usize> = (0..4)
                .filter(|&i| inside(ring[i]) != inside(ring[(i + 1) % 4]))
                .map(|i| edge_of(ring[i], ring[(i + 1) % 4]))
                .collect();
            let mut join = |a: usize, b: usize| {
                links[a].push(b);
                links[b].push(a);
            };
            match cut.len() {
                2 => join(cut[0], cut[1]),
                4 => {
                    // Saddle: cut off each inside corner on its own.
                    for i in 0..4 {
                        if inside(ring[i]) {
                            join(edge_of(ring[(i + 3) % 4], ring[i]), edge_of(ring[i], ring[(i + 1) % 4]));
                        }
                    }
                }
                _ => {}
            }
        }
    }
    let mut seen = [false; 12];
    let mut loops = Vec::new();
    for start in 0..12 {
        if seen[start] || links[start].is_empty() {
            continue;
        }
        let mut lp = vec![start];
        seen[start] = true;
        let (mut prev, mut cur) = (start, links[start][0]);
        while cur != start {
            lp.push(cur);
            seen[cur] = true;
            let next = if links[cur][0] == prev { links[cur][1] } else { links[cur][0] };
            prev = cur;
            cur = next;
        }
        loops.push(lp);
    }
    loops
}

/// Extracts the level-0 surface. Grid point (i, j, k) is at world (i, j, k) * 2 / n - 1.
pub fn marching_cubes(g: &SdfGrid) -> Mesh {
    let n = g.n;
    let scale = 2.0 / n as f32;
    let grad = |x: usize, y: usize, z: usize| -> Vec3 {
        let d = |a: usize, b: usize, f: &dyn Fn(usize) -> f32| (f(b) - f(a)) / ((b - a) as f32);
        Vec3::new(
            d(x.saturating_sub(1), (x + 1).min(n - 1), &|i| g.at(i, y, z)),
            d(y.saturating_sub(1), (y + 1).min(n - 1), &|i| g.at(x, i, z)),
            d(z.saturating_sub(1), (z + 1).min(n - 1), &|i| g.at(x, y, i)),
        )
    };
    let mut mesh = Mesh::default();
    let mut vertex_of: HashMap<u64, u32> = HashMap::new();
    let mut gradients: Vec<Vec3> = Vec::new();
    for x in 0..n - 1 {
        for y in 0..n - 1 {
            for z in 0..n - 1 {
                let mut config = 0;
                for k in 0..8 {
                    let c = corner(k);
                    if g.at(x + c[0], y + c[1], z + c[2]) < 0.0 {
                        config |= 1 << k;
                    }
                }
                if config == 0 || config == 255 {
                    continue;
                }
                for lp in &table()[config] {
                    let vs: Vec<u32> = lp
                        .iter()
                        .map(|&e| {
                            let (a, b) = edges()[e];
                            let (ca, cb) = (corner(a), corner(b));
                            let pa = [x + ca[0], y + ca[1], z + ca[2]];
                            let pb = [x + cb[0], y + cb[1], z + cb[2]];
                            let axis = (0..3).find(|&d| pa[d] != pb[d]).unwrap();
                            let key = (((pa[0] * n + pa[1]) * n + pa[2]) * 3 + axis) as u64;
                            *vertex_of.entry(key).or_insert_with(|| {
                                let (va, vb) = (g.at(pa[0], pa[1], pa[2]), g.at(pb[0], pb[1], pb[2]));
                                let t = va / (va - vb);
                                let (ga, gb) = (grad(pa[0], pa[1], pa[2]), grad(pb[0], pb[1], pb[2]));
                                let (fa, fb) = (pa.map(|v| v as f32), pb.map(|v| v as f32));
                                let (fa, fb) = (Vec3::from_array(fa), Vec3::from_array(fb));
                                let p = (fa + t * (fb - fa)) * scale - 1.0;
                                let gv = ga + t * (gb - ga);
                                mesh.positions.push(p.to_array());
                                mesh.normals.push((gv / gv.length().max(1e-12)).to_array());
                                gradients.push(gv);
                                (mesh.positions.len() - 1) as u32
                            })
                        })
                        .collect();
                    for i in 1..vs.len() - 1 {
                        let t = [vs[0], vs[i], vs[i + 1]];
                        let [p0, p1, p2] = t.map(|v| Vec3::from_array(mesh.positions[v as usize]));
                        let nrm = (p1 - p0).cross(p2 - p0);
                        let gsum = t.iter().fold(Vec3::ZERO, |s, &v| s + gradients[v as usize]);
                        mesh.indices.push(if nrm.dot(gsum) >= 0.0 { t } else { [t[0], t[2], t[1]] });
                    }
                }
            }
        }
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_configuration_closes_its_loops() {
        for (config, loops) in table().iter().enumerate() {
            let cut = edges().iter().filter(|&&(a, b)| (config >> a & 1) != (config >> b & 1)).count();
            assert_eq!(loops.iter().map(Vec::len).sum::<usize>(), cut, "config {config}");
            assert!(loops.iter().all(|l| l.len() >= 3), "config {config}");
        }
    }

    #[test]
    fn sphere_is_watertight_and_outward() {
        let n = 24;
        let values = (0..n * n * n)
            .map(|i| {
                let p = [i / (n * n), i / n % n, i % n].map(|v| v as f32 * 2.0 / n as f32 - 1.0);
                (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.6
            })
            .collect();
        let m = marching_cubes(&SdfGrid { n, values });
        assert!(m.indices.len() > 500);
        // Every edge is shared by exactly two triangles, in opposite directions.
        let mut count: HashMap<(u32, u32), i32> = HashMap::new();
        for t in &m.indices {
            for k in 0..3 {
                *count.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &c) in &count {
            assert_eq!(c, 1, "directed edge {a}->{b}");
            assert_eq!(count.get(&(b, a)), Some(&1), "edge {a}-{b} not shared");
        }
        // Vertices on the sphere, normals outward.
        for (p, nrm) in m.positions.iter().zip(&m.normals) {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 0.6).abs() < 0.02, "radius {r}");
            assert!(p[0] * nrm[0] + p[1] * nrm[1] + p[2] * nrm[2] > 0.0);
        }
        // Signed volume of the closed surface is positive (outward winding) and close to 4/3 pi r^3.
        let vol: f32 = m
            .indices
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| m.positions[v as usize]);
                (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                    + a[2] * (b[0] * c[1] - b[1] * c[0]))
                    / 6.0
            })
            .sum();
        let want = 4.0 / 3.0 * std::f32::consts::PI * 0.216;
        assert!((vol - want).abs() < 0.03 * want, "volume {vol} vs {want}");
    }
}
