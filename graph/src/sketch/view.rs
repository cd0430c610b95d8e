//! Sketch views and the official camera projection (docs/spec-notes.md section 12): a camera
//! 2.5 units from the origin looking at it, +y up, 60 degree vertical field of view on 224 px;
//! P = K [R | t] in the OpenGL convention (w = -depth, u mirrored), exactly as
//! `get_P_from_transform_matrix` builds it, so the view mask undoes the mirror the same way.

use std::fmt;
use std::str::FromStr;

use glam::DVec3;

/// The five predefined views: rotation 45 i degrees (the paper's names).
pub const VIEW_NAMES: [&str; 5] = ["left", "side-left", "front", "side-right", "right"];
/// Camera elevation of the predefined views (models trained with `elevation_zero` use 0).
pub const DEFAULT_ELEVATION: f64 = 20.0;
/// Camera distance from the origin.
pub const DISTANCE: f64 = 2.5;
/// Sketch side in pixels.
pub const IMAGE_SIZE: f64 = 224.0;

/// Which camera a sketch was drawn from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SketchView {
    /// Predefined view 0-4 (rotation 45 i degrees) at the model's elevation.
    Predefined(usize),
    /// Any camera: azimuth (rotation about +y, 0 = camera on +z) and elevation in degrees.
    Custom { azimuth: f64, elevation: f64 },
    /// View-agnostic: no attention mask.
    None,
}

impl SketchView {
    /// The 3x4 projection, or None for `SketchView::None`; `elevation_zero` puts the
    /// predefined views at elevation 0.
    pub fn projection(&self, elevation_zero: bool) -> Option<[[f64; 4]; 3]> {
        match *self {
            SketchView::Predefined(i) => {
                Some(projection(45.0 * i as f64, if elevation_zero { 0.0 } else { DEFAULT_ELEVATION }))
            }
            SketchView::Custom { azimuth, elevation } => Some(projection(azimuth, elevation)),
            SketchView::None => None,
        }
    }
}

impl SketchView {
    /// A camera at `azimuth` / `elevation` degrees: finite, the elevation strictly between -90
    /// and 90 (the look-at's up vector is +y).
    pub fn free(azimuth: f64, elevation: f64) -> Result<Self, ViewError> {
        if !azimuth.is_finite() || !elevation.is_finite() {
            return Err(ViewError::NotFinite { azimuth, elevation });
        }
        if elevation.abs() >= 90.0 {
            return Err(ViewError::Elevation { elevation });
        }
        Ok(SketchView::Custom { azimuth, elevation })
    }
}

/// A view that is not one, with the value given.
#[derive(Clone, Debug, PartialEq)]
pub enum ViewError {
    /// An angle that is NaN or infinite.
    NotFinite { azimuth: f64, elevation: f64 },
    /// At or beyond the poles (the look-at's up vector is +y).
    Elevation { elevation: f64 },
    /// A predefined view's index beyond 4.
    Index { index: usize },
    /// An angle of `view` ("AZIMUTH,ELEVATION") that is not a finite number.
    Angle { what: &'static str, value: String, view: String },
    /// Neither a name, an index, `none` nor two angles.
    Unknown { view: String },
}

impl fmt::Display for ViewError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ViewError::NotFinite { azimuth, elevation } => {
                write!(f, "view azimuth {azimuth} and elevation {elevation} must be finite")
            }
            ViewError::Elevation { elevation } => {
                write!(f, "elevation {elevation} must be strictly between -90 and 90 degrees")
            }
            ViewError::Index { index } => write!(f, "sketch view index {index} is out of range (0-4)"),
            ViewError::Angle { what, value, view } => write!(f, "bad {what} `{value}` in view `{view}`"),
            ViewError::Unknown { view } => write!(
                f,
                "unknown sketch view `{view}`: use {}, 0-4, none, or AZIMUTH,ELEVATION",
                VIEW_NAMES.join(", ")
            ),
        }
    }
}

impl std::error::Error for ViewError {}

impl FromStr for SketchView {
    type Err = ViewError;
    /// "left" ... "right", an index 0-4, "none", or "AZIMUTH,ELEVATION" in degrees.
    fn from_str(s: &str) -> Result<Self, ViewError> {
        let s = s.trim();
        if s.eq_ignore_ascii_case("none") {
            return Ok(SketchView::None);
        }
        if let Some(i) = VIEW_NAMES.iter().position(|n| n.eq_ignore_ascii_case(s)) {
            return Ok(SketchView::Predefined(i));
        }
        if let Ok(i) = s.parse::<usize>() {
            return if i < 5 { Ok(SketchView::Predefined(i)) } else { Err(ViewError::Index { index: i }) };
        }
        if let Some((a, e)) = s.split_once(',') {
            let parse = |v: &str, what: &'static str| {
                v.trim().parse::<f64>().ok().filter(|x| x.is_finite()).ok_or_else(|| ViewError::Angle {
                    what,
                    value: v.to_string(),
                    view: s.to_string(),
                })
            };
            return SketchView::free(parse(a, "azimuth")?, parse(e, "elevation")?);
        }
        Err(ViewError::Unknown { view: s.to_string() })
    }
}

impl fmt::Display for SketchView {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SketchView::Predefined(i) => write!(f, "{}", VIEW_NAMES[*i]),
            SketchView::Custom { azimuth, elevation } => write!(f, "{azimuth},{elevation}"),
            SketchView::None => write!(f, "none"),
        }
    }
}

/// The official projection for a camera at `azimuth` / `elevation` degrees (section 3):
/// eye = 2.5 (sin r cos e, sin e, cos r cos e), R = the rows (side, up, -forward) of the
/// OpenGL look-at view matrix, t = -R eye, K = [[f, 0, 112], [0, f, 112], [0, 0, 1]] with
/// f = 112 / tan(30 degrees).
pub fn projection(azimuth: f64, elevation: f64) -> [[f64; 4]; 3] {
    let (r, e) = (azimuth.to_radians(), elevation.to_radians());
    let eye = DVec3::new(DISTANCE * r.sin() * e.cos(), DISTANCE * e.sin(), DISTANCE * r.cos() * e.cos());
    // Divided by the length (glam's `normalize` multiplies by the reciprocal, which rounds
    // differently).
    let unit = |v: DVec3| v / v.length();
    // pyrr's look_at: forward = normalise(target - eye), side = normalise(forward x up),
    // up' = side x forward; the view matrix rows are side, up', -forward.
    let forward = unit(-eye);
    let side = unit(forward.cross(DVec3::Y));
    let up = side.cross(forward);
    let rot = [side, up, -forward];
    let t = rot.map(|row| -row.dot(eye));
    let half = IMAGE_SIZE / 2.0;
    let f = half / (std::f64::consts::PI / 6.0).tan();
    let k = [[f, 0.0, half], [0.0, f, half], [0.0, 0.0, 1.0]];
    let mut p = [[0.0; 4]; 3];
    for (i, row) in p.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..3).map(|m| k[i][m] * if j < 3 { rot[m][j] } else { t[m] }).sum();
        }
    }
    p
}
