//! CPU reference of the rasteriser and shader (`glsl/render/`): the same sample positions,
//! inclusive edge tests, depth rule (nearest, lowest triangle id on ties) and lighting, in f32
//! like the kernels (results may differ from the GPU on samples exactly on an edge).

use lasvk_graph::render::CAMERA_FLOATS;

type V3 = [f32; 3];

fn matrix_apply(block: &[f32; CAMERA_FLOATS], p: V3) -> [f32; 4] {
    let mut c = [0f32; 4];
    for (i, ci) in c.iter_mut().enumerate() {
        let r = &block[4 * i..4 * i + 4];
        *ci = r[0] * p[0] + r[1] * p[1] + r[2] * p[2] + r[3];
    }
    c
}

/// Pixel coordinates and NDC depth (z = -1 behind the eye).
pub fn project(block: &[f32; CAMERA_FLOATS], p: V3, w: u32, h: u32) -> V3 {
    let c = matrix_apply(block, p);
    if c[3] <= 1e-6 {
        return [0.0, 0.0, -1.0];
    }
    let (x, y, z) = (c[0] / c[3], c[1] / c[3], c[2] / c[3]);
    [(x * 0.5 + 0.5) * w as f32, (0.5 - y * 0.5) * h as f32, z]
}

fn edge(a: V3, b: V3, p: [f32; 2]) -> f32 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// The id of the nearest triangle per sample of a `w` x `h` grid (u32::MAX: background).
pub fn rasterise(block: &[f32; CAMERA_FLOATS], positions: &[V3], indices: &[[u32; 3]], w: u32, h: u32) -> Vec<u32> {
    let n = w as usize * h as usize;
    let mut depth = vec![f32::INFINITY; n];
    let mut ids = vec![u32::MAX; n];
    for (t, tri) in indices.iter().enumerate() {
        let s = tri.map(|v| project(block, positions[v as usize], w, h));
        let area = edge(s[0], s[1], [s[2][0], s[2][1]]);
        if area.is_nan() || area.abs() <= 1e-12 || s.iter().any(|v| v[2] < 0.0) {
            continue;
        }
        let sgn = area.signum();
        let lo = |d: usize| (s.iter().map(|v| v[d]).fold(f32::MAX, f32::min) - 0.5).ceil().max(0.0);
        let hi = |d: usize, m: u32| (s.iter().map(|v| v[d]).fold(f32::MIN, f32::max) - 0.5).floor().min((m - 1) as f32);
        let (x0, x1, y0, y1) = (lo(0), hi(0, w), lo(1), hi(1, h));
        let mut y = y0;
        while y <= y1 {
            let mut x = x0;
            while x <= x1 {
                let p = [x + 0.5, y + 0.5];
                let b = [sgn * edge(s[1], s[2], p), sgn * edge(s[2], s[0], p), sgn * edge(s[0], s[1], p)];
                if b.iter().all(|&v| v >= 0.0) {
                    let z = (b[0] * s[0][2] + b[1] * s[1][2] + b[2] * s[2][2]) / (sgn * area);
                    let i = y as usize * w as usize + x as usize;
                    if (0.0..=1.0).contains(&z) && (z < depth[i] || (z == depth[i] && (t as u32) < ids[i])) {
                        depth[i] = z;
                        ids[i] = t as u32;
                    }
                }
                x += 1.0;
            }
            y += 1.0;
        }
    }
    ids
}

fn v(block: &[f32; CAMERA_FLOATS], at: usize) -> V3 {
    [block[at], block[at + 1], block[at + 2]]
}
fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn normalize(a: V3) -> V3 {
    let l = dot(a, a).sqrt();
    a.map(|c| c / l)
}

/// The shaded colour of triangle `t` at sample `p` of a `sw` x `sh` grid.
fn shade_sample(
    block: &[f32; CAMERA_FLOATS],
    positions: &[V3],
    normals: &[V3],
    tri: [u32; 3],
    p: [f32; 2],
    sw: u32,
    sh: u32,
) -> V3 {
    let q = tri.map(|i| positions[i as usize]);
    let s = q.map(|x| project(block, x, sw, sh));
    let wv = q.map(|x| matrix_apply(block, x)[3]);
    let area = edge(s[0], s[1], [s[2][0], s[2][1]]);
    let mut b = [edge(s[1], s[2], p) / area, edge(s[2], s[0], p) / area, edge(s[0], s[1], p) / area];
    for k in 0..3 {
        b[k] = b[k].max(0.0) / wv[k];
    }
    let sum = (b[0] + b[1] + b[2]).max(1e-30);
    let b = b.map(|x| x / sum);
    let mix = |a: [V3; 3]| -> V3 { [0, 1, 2].map(|d| b[0] * a[0][d] + b[1] * a[1][d] + b[2] * a[2][d]) };
    let world = mix(q);
    let mut n = mix(tri.map(|i| normals[i as usize]));
    if dot(n, n).is_nan() || dot(n, n) <= 1e-20 {
        let (e1, e2) = ([0, 1, 2].map(|d| q[1][d] - q[0][d]), [0, 1, 2].map(|d| q[2][d] - q[0][d]));
        n = [e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]];
    }
    let mut n = normalize(n);
    let eye = v(block, 16);
    let to_eye = normalize([0, 1, 2].map(|d| eye[d] - world[d]));
    if dot(n, to_eye) < 0.0 {
        n = n.map(|c| -c);
    }
    let (key, fill) = (v(block, 19), v(block, 22));
    let diffuse = 0.75 * dot(n, key).max(0.0) + 0.25 * dot(n, fill).max(0.0);
    let hv = normalize([0, 1, 2].map(|d| key[d] + to_eye[d]));
    let specular = 0.15 * dot(n, hv).max(0.0).powf(32.0);
    v(block, 25).map(|c| c * (0.22 + diffuse) + specular)
}

/// RGBA8 pixels (packed, R in the low byte) of a `w` x `h` image with `ss` x `ss` samples each,
/// from the sample ids of `rasterise` at (w * ss) x (h * ss).
#[allow(clippy::too_many_arguments)]
pub fn shade(
    block: &[f32; CAMERA_FLOATS],
    positions: &[V3],
    normals: &[V3],
    indices: &[[u32; 3]],
    ids: &[u32],
    w: u32,
    h: u32,
    ss: u32,
) -> Vec<u32> {
    let (sw, sh) = (w * ss, h * ss);
    let mut out = Vec::with_capacity(w as usize * h as usize);
    for py in 0..h {
        for px in 0..w {
            let mut sum = [0f32; 3];
            for sy in 0..ss {
                for sx in 0..ss {
                    let (x, y) = (px * ss + sx, py * ss + sy);
                    let t = ids[(y * sw + x) as usize];
                    let c = if t == u32::MAX {
                        v(block, 28)
                    } else {
                        shade_sample(
                            block,
                            positions,
                            normals,
                            indices[t as usize],
                            [x as f32 + 0.5, y as f32 + 0.5],
                            sw,
                            sh,
                        )
                    };
                    for d in 0..3 {
                        sum[d] += c[d];
                    }
                }
            }
            let rgb = sum.map(|c| ((c / (ss * ss) as f32).clamp(0.0, 1.0) * 255.0 + 0.5) as u32);
            out.push(rgb[0] | (rgb[1] << 8) | (rgb[2] << 16) | (255 << 24));
        }
    }
    out
}
