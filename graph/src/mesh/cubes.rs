//! The coarse preview of the occupancy stage: every occupied voxel as a cube, with only the
//! faces between occupied and empty (or outside) voxels; world coordinates, voxel i spanning
//! [2i/R - 1, 2(i+1)/R - 1].

use super::Mesh;

/// `occupied[(x * r + y) * r + z]` -> cube faces.
pub fn occupancy_cubes(occupied: &[bool], r: usize) -> Mesh {
    let at = |x: i64, y: i64, z: i64| {
        let n = r as i64;
        (0..n).contains(&x) && (0..n).contains(&y) && (0..n).contains(&z) && occupied[((x * n + y) * n + z) as usize]
    };
    let s = 2.0 / r as f32;
    let mut m = Mesh::default();
    for x in 0..r as i64 {
        for y in 0..r as i64 {
            for z in 0..r as i64 {
                if !at(x, y, z) {
                    continue;
                }
                for axis in 0..3 {
                    for dir in [-1i64, 1] {
                        let mut nb = [x, y, z];
                        nb[axis] += dir;
                        if at(nb[0], nb[1], nb[2]) {
                            continue;
                        }
                        // The face's four corners, counter-clockwise seen from outside.
                        let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                        let base = [x, y, z];
                        let plane = if dir > 0 { base[axis] + 1 } else { base[axis] };
                        let corner = |a: i64, b: i64| {
                            let mut p = [0f32; 3];
                            p[axis] = plane as f32 * s - 1.0;
                            p[u] = (base[u] + a) as f32 * s - 1.0;
                            p[v] = (base[v] + b) as f32 * s - 1.0;
                            p
                        };
                        let quad = if dir > 0 {
                            [corner(0, 0), corner(1, 0), corner(1, 1), corner(0, 1)]
                        } else {
                            [corner(0, 0), corner(0, 1), corner(1, 1), corner(1, 0)]
                        };
                        let mut normal = [0f32; 3];
                        normal[axis] = dir as f32;
                        let first = m.positions.len() as u32;
                        for p in quad {
                            m.positions.push(p);
                            m.normals.push(normal);
                        }
                        m.indices.push([first, first + 1, first + 2]);
                        m.indices.push([first, first + 2, first + 3]);
                    }
                }
            }
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_voxels_share_no_face_and_wind_outward() {
        let r = 4;
        let mut occ = vec![false; r * r * r];
        occ[(r + 1) * r + 1] = true; // (0, 1, 1)
        occ[((r + 1) * r + 1) + r * r] = true; // (1, 1, 1)
        let m = occupancy_cubes(&occ, r);
        assert_eq!(m.indices.len(), 2 * 10, "10 exposed faces");
        for t in &m.indices {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let (u, w) = ([b[0] - a[0], b[1] - a[1], b[2] - a[2]], [c[0] - a[0], c[1] - a[1], c[2] - a[2]]);
            let n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]];
            let normal = m.normals[t[0] as usize];
            assert!(n[0] * normal[0] + n[1] * normal[1] + n[2] * normal[2] > 0.0, "winding");
        }
    }
}
