//! Views and the camera block of the rasteriser (`glsl/include/raster_common.glsl`): a
//! perspective camera framing the mesh's bounding sphere, with lights fixed relative to it.
//! Conventions as the data: y up, objects face +x.

use std::str::FromStr;

use glam::Vec3;

/// Floats in a camera block.
pub const CAMERA_FLOATS: usize = 32;
const FOV_Y_DEG: f32 = 30.0;
const BASE_COLOUR: [f32; 3] = [0.72, 0.70, 0.66];
const BACKGROUND: [f32; 3] = [0.96, 0.96, 0.96];

/// Where the camera looks from: azimuth from +x toward +z, elevation above the xz plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum View {
    /// Azimuth 40, elevation 25: the usual catalogue view.
    ThreeQuarter,
    Front,
    Back,
    Side,
    Top,
    Angles {
        azimuth_deg: f32,
        elevation_deg: f32,
    },
}

impl View {
    /// (azimuth, elevation) in degrees.
    pub fn angles(self) -> (f32, f32) {
        match self {
            View::ThreeQuarter => (40.0, 25.0),
            View::Front => (0.0, 0.0),
            View::Back => (180.0, 0.0),
            View::Side => (90.0, 0.0),
            View::Top => (0.0, 90.0),
            View::Angles { azimuth_deg, elevation_deg } => (azimuth_deg, elevation_deg),
        }
    }
}

/// A `--view` value that names no view; carries the text given.
#[derive(Clone, Debug, PartialEq)]
pub struct ParseViewError(pub String);

impl std::fmt::Display for ParseViewError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "view `{}`: use three-quarter, front, back, side, top or AZIMUTH,ELEVATION (degrees)", self.0)
    }
}

impl std::error::Error for ParseViewError {}

impl FromStr for View {
    type Err = ParseViewError;
    fn from_str(s: &str) -> Result<Self, ParseViewError> {
        Ok(match s {
            "three-quarter" | "3/4" => View::ThreeQuarter,
            "front" => View::Front,
            "back" => View::Back,
            "side" => View::Side,
            "top" => View::Top,
            _ => {
                let bad = || ParseViewError(s.to_string());
                let (a, e) = s.split_once(',').ok_or_else(bad)?;
                let azimuth_deg: f32 = a.trim().parse().map_err(|_| bad())?;
                let elevation_deg: f32 = e.trim().parse().map_err(|_| bad())?;
                if !azimuth_deg.is_finite() || !(-90.0..=90.0).contains(&elevation_deg) {
                    return Err(bad());
                }
                View::Angles { azimuth_deg, elevation_deg }
            }
        })
    }
}

type V3 = [f32; 3];

/// `v / |v|`, written out so the result is the same to the bit as dividing each component by
/// the length (glam's `normalize` multiplies by the reciprocal instead).
fn unit(v: Vec3) -> Vec3 {
    v / v.length()
}

/// Centre (bounding-box centre) and radius (farthest vertex) of the points; a unit sphere at
/// the origin when there are none.
pub fn bounding_sphere(positions: &[[f32; 3]]) -> (V3, f32) {
    if positions.is_empty() {
        return ([0.0; 3], 1.0);
    }
    let (lo, hi) = positions
        .iter()
        .map(|&p| Vec3::from_array(p))
        .fold((Vec3::MAX, Vec3::MIN), |(lo, hi), p| (lo.min(p), hi.max(p)));
    let c = 0.5 * lo + 0.5 * hi;
    let r = positions.iter().map(|&p| (Vec3::from_array(p) - c).length_squared()).fold(0f32, f32::max).sqrt();
    (c.to_array(), if r > 0.0 { r } else { 1.0 })
}

/// The camera block for `view` of a `width` x `height` image framing the sphere (centre, radius).
pub fn camera_block(view: View, centre: V3, radius: f32, width: u32, height: u32) -> [f32; CAMERA_FLOATS] {
    let (az, el) = view.angles();
    let (az, el) = (az.to_radians(), el.to_radians());
    let dir = Vec3::new(el.cos() * az.cos(), el.sin(), el.cos() * az.sin());
    let half = (FOV_Y_DEG.to_radians() / 2.0).tan();
    let aspect = width as f32 / height as f32;
    // Far enough that the sphere fits the narrower field of view.
    let fit = half * aspect.min(1.0);
    let dist = radius * (1.0 + fit * fit).sqrt() / fit * 1.04;
    let centre = Vec3::from_array(centre);
    let eye = centre + dist * dir;
    let up = if el.abs() > 89f32.to_radians() { Vec3::new(-az.cos(), 0.0, -az.sin()) } else { Vec3::Y };
    let (near, far) = ((dist - 1.5 * radius).max(1e-3 * dist), dist + 1.5 * radius);
    let lens = Lens { fov_y_deg: FOV_Y_DEG, near, far, width, height };
    look_at_block(eye, centre, up, lens, Look { headlight: false, base: BASE_COLOUR, background: BACKGROUND })
}

/// The camera of the official sketch renders (docs/spec-notes.md section 14): distance 2.5 from
/// the origin at rotation `azimuth_deg` about +y (0: the camera on +z) and `elevation_deg`,
/// 60 degree vertical field of view, lights at the camera, flat 0.3 grey on white.
pub fn sketch_camera_block(azimuth_deg: f32, elevation_deg: f32, size: u32) -> [f32; CAMERA_FLOATS] {
    let (r, e) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    let eye = Vec3::new(2.5 * r.sin() * e.cos(), 2.5 * e.sin(), 2.5 * r.cos() * e.cos());
    let lens = Lens { fov_y_deg: 60.0, near: 0.05, far: 10.0, width: size, height: size };
    look_at_block(eye, Vec3::ZERO, Vec3::Y, lens, Look { headlight: true, base: [0.3; 3], background: [1.0; 3] })
}

/// Projection of a camera block.
struct Lens {
    fov_y_deg: f32,
    near: f32,
    far: f32,
    width: u32,
    height: u32,
}

/// Lights and colours of a camera block.
struct Look {
    /// Both lights along the view direction (pyrender's lights at the camera); otherwise a key
    /// light above-left and a fill light to the right.
    headlight: bool,
    base: V3,
    background: V3,
}

fn look_at_block(eye: Vec3, target: Vec3, up: Vec3, lens: Lens, look: Look) -> [f32; CAMERA_FLOATS] {
    let half = (lens.fov_y_deg.to_radians() / 2.0).tan();
    let aspect = lens.width as f32 / lens.height as f32;
    let f = unit(target - eye);
    let r = unit(f.cross(up));
    let u = r.cross(f);
    let (near, far) = (lens.near, lens.far);
    let (sx, sy) = (1.0 / (half * aspect), 1.0 / half);
    let (za, zb) = (far / (near - far), near * far / (near - far));
    // proj * view with view rows (r, -r.eye), (u, -u.eye), (-f, f.eye); w = -z_view.
    let rows = [
        (sx * r).extend(-sx * r.dot(eye)),
        (sy * u).extend(-sy * u.dot(eye)),
        (-za * f).extend(za * f.dot(eye) + zb),
        f.extend(-f.dot(eye)),
    ];
    let back = -f;
    let (key, fill) = if look.headlight {
        (back, back)
    } else {
        (unit(-0.5 * r + 0.8 * u + 0.6 * back), unit(0.7 * r - 0.1 * u + 0.5 * back))
    };
    let mut block = [0f32; CAMERA_FLOATS];
    for (i, row) in rows.iter().enumerate() {
        block[4 * i..4 * i + 4].copy_from_slice(&row.to_array());
    }
    for (at, v) in
        [(16, eye.to_array()), (19, key.to_array()), (22, fill.to_array()), (25, look.base), (28, look.background)]
    {
        block[at..at + 3].copy_from_slice(&v);
    }
    block
}

/// Area-weighted vertex normals (for meshes without their own).
pub fn vertex_normals(positions: &[[f32; 3]], indices: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut n = vec![Vec3::ZERO; positions.len()];
    for t in indices {
        let [a, b, c] = t.map(|v| Vec3::from_array(positions[v as usize]));
        let face = (b - a).cross(c - a);
        for &v in t {
            n[v as usize] += face;
        }
    }
    n.iter().map(Vec3::to_array).collect()
}
