//! The five categories as randomized assemblies of primitives, in the official canonical pose
//! (y up, front facing +x), each with several structural variants:
//! - chair: 4 legs / swivel base / sled base / cantilever; solid or slatted back; arms or not;
//! - table: rectangular or round top; 4 legs / pedestal / trestle / legs with a shelf; stretchers;
//! - car: sedan / hatchback / pickup / sports, 4 wheels;
//! - airplane: straight / swept / delta wings; conventional / T / twin tail; 0, 2 or 4 engines;
//! - rifle: straight / skeleton / pistol-grip stock; straight or tilted magazine; scope or not.

use std::f32::consts::FRAC_PI_2;

use super::sdf::{Placed, Prim, Shape, V3};

pub const CATEGORIES: [&str; 5] = ["chair", "table", "car", "airplane", "rifle"];

/// SplitMix64, seeded per (category, index, seed).
pub struct Rng(u64);

impl Rng {
    pub fn new(category: usize, index: u64, seed: u64) -> Self {
        Rng(seed ^ (category as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03))
    }

    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [a, b).
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * ((self.next() >> 40) as f32 / (1u64 << 24) as f32)
    }

    pub fn pick(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }

    pub fn chance(&mut self, p: f32) -> bool {
        self.range(0.0, 1.0) < p
    }

    /// An independent stream derived from this one's state without advancing it, so an
    /// optional feature can draw numbers and leave every other shape of the seed unchanged.
    fn fork(&self, salt: u64) -> Rng {
        Rng(self.0 ^ salt.wrapping_mul(0xA076_1D64_78BD_642F))
    }
}

/// Generator variations beyond the seed. The defaults reproduce the bundled model's data.
#[derive(Clone, Copy, Debug)]
pub struct Options {
    /// Four-legged tables with stretchers get 1..=this many levels of them (1: the original
    /// single low level). More levels give sketch models the bars of the local-control demo.
    pub max_bar_levels: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options { max_bar_levels: 1 }
    }
}

fn bx(s: &mut Shape, half: V3, pos: V3) {
    s.add(Placed::at(Prim::Box(half), pos));
}

fn rbx(s: &mut Shape, half: V3, r: f32, pos: V3) {
    s.add(Placed::at(Prim::RoundBox(half, r.min(half[0]).min(half[1]).min(half[2])), pos));
}

fn cap(s: &mut Shape, a: V3, b: V3, r: f32) {
    s.add(Placed::at(Prim::Capsule(a, b, r), [0.0; 3]));
}

/// Cylinder of radius r, half length h along world axis `axis`, centred at pos.
fn cyl(s: &mut Shape, r: f32, h: f32, axis: usize, pos: V3) {
    let p = match axis {
        1 => Placed::at(Prim::Cylinder(r, h), pos),
        0 => Placed::rotated(Prim::Cylinder(r, h), 2, FRAC_PI_2, pos),
        _ => Placed::rotated(Prim::Cylinder(r, h), 0, FRAC_PI_2, pos),
    };
    s.add(p);
}

/// Builds shape `index` of `category` (0..5).
pub fn build(category: usize, index: u64, seed: u64, options: Options) -> (Shape, &'static str) {
    let mut r = Rng::new(category, index, seed);
    match category {
        0 => chair(&mut r),
        1 => table(&mut r, options),
        2 => car(&mut r),
        3 => airplane(&mut r),
        _ => rifle(&mut r),
    }
}

fn chair(r: &mut Rng) -> (Shape, &'static str) {
    let mut s = Shape::default();
    let (depth, width, seat_h, th) = (r.range(0.4, 0.55), r.range(0.4, 0.6), r.range(0.4, 0.5), r.range(0.04, 0.07));
    rbx(&mut s, [depth / 2.0, th / 2.0, width / 2.0], 0.015, [0.0, seat_h, 0.0]);
    // Back at -x.
    let back_h = r.range(0.35, 0.6);
    let bx0 = -depth / 2.0 + 0.025;
    if r.chance(0.5) {
        rbx(&mut s, [0.025, back_h / 2.0, width / 2.0], 0.01, [bx0, seat_h + back_h / 2.0, 0.0]);
    } else {
        let slats = 3 + r.pick(3);
        for i in 0..slats {
            let z = -width / 2.0 + 0.03 + (width - 0.06) * i as f32 / (slats - 1) as f32;
            bx(&mut s, [0.02, back_h / 2.0, 0.018], [bx0, seat_h + back_h / 2.0, z]);
        }
        bx(&mut s, [0.025, 0.035, width / 2.0], [bx0, seat_h + back_h, 0.0]);
    }
    if r.chance(0.4) {
        for z in [-width / 2.0, width / 2.0] {
            bx(&mut s, [depth * 0.42, 0.02, 0.025], [0.0, seat_h + 0.22, z]);
            bx(&mut s, [0.02, 0.11, 0.02], [depth * 0.35, seat_h + 0.11, z]);
        }
    }
    let variant = r.pick(4);
    match variant {
        0 => {
            let leg = r.range(0.02, 0.035);
            for (x, z) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                bx(&mut s, [leg, seat_h / 2.0, leg], [x * (depth / 2.0 - leg), seat_h / 2.0, z * (width / 2.0 - leg)]);
            }
        }
        1 => {
            cyl(&mut s, 0.03, seat_h * 0.4, 1, [0.0, seat_h * 0.55, 0.0]);
            for k in 0..5 {
                let a = k as f32 * std::f32::consts::TAU / 5.0;
                let (sa, ca) = a.sin_cos();
                cap(&mut s, [0.0, 0.06, 0.0], [0.28 * ca, 0.04, 0.28 * sa], 0.022);
                s.add(Placed::at(Prim::Capsule([0.0; 3], [0.0, 0.001, 0.0], 0.03), [0.28 * ca, 0.03, 0.28 * sa]));
            }
        }
        2 => {
            for z in [-width / 2.0 + 0.03, width / 2.0 - 0.03] {
                cap(&mut s, [-depth / 2.0, 0.02, z], [depth / 2.0, 0.02, z], 0.018);
                cap(&mut s, [depth / 2.0 - 0.05, 0.02, z], [depth / 2.0 - 0.08, seat_h, z], 0.016);
                cap(&mut s, [-depth / 2.0 + 0.05, 0.02, z], [-depth / 2.0 + 0.08, seat_h, z], 0.016);
            }
        }
        _ => {
            for z in [-width / 2.0 + 0.03, width / 2.0 - 0.03] {
                cap(&mut s, [-depth / 2.0, 0.02, z], [depth / 2.0 + 0.04, 0.02, z], 0.016);
                cap(&mut s, [depth / 2.0 + 0.04, 0.02, z], [depth / 2.0, seat_h, z], 0.016);
                cap(&mut s, [depth / 2.0, seat_h, z], [-depth / 2.0, seat_h, z], 0.016);
            }
        }
    }
    (s, ["four-legs", "swivel", "sled", "cantilever"][variant])
}

fn table(r: &mut Rng, options: Options) -> (Shape, &'static str) {
    let mut s = Shape::default();
    let (len, wid, h, th) = (r.range(0.8, 1.6), r.range(0.5, 0.9), r.range(0.55, 0.8), r.range(0.03, 0.06));
    let round = r.chance(0.35);
    if round {
        cyl(&mut s, wid * 0.6, th / 2.0, 1, [0.0, h, 0.0]);
    } else {
        rbx(&mut s, [len / 2.0, th / 2.0, wid / 2.0], 0.01, [0.0, h, 0.0]);
    }
    let (ex, ez) = if round { (wid * 0.4, wid * 0.4) } else { (len / 2.0 - 0.06, wid / 2.0 - 0.06) };
    let variant = r.pick(4);
    let leg = r.range(0.025, 0.04);
    let mut bars = 0;
    match variant {
        0 | 3 => {
            for (x, z) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
                bx(&mut s, [leg, h / 2.0, leg], [x * ex, h / 2.0, z * ez]);
            }
            if variant == 3 {
                bx(&mut s, [ex, 0.015, ez], [0.0, h * 0.3, 0.0]);
            }
            // Stacked bars also come more often (3 in 4 four-legged tables).
            let stacked = options.max_bar_levels > 1;
            // Stacked levels are for four-legged tables only: a shelf at 0.3 h would merge
            // with the level beside it.
            let bars_here = r.chance(0.5) || stacked && r.fork(0x6d6f_7265).chance(0.5);
            if bars_here && !(stacked && variant == 3) {
                let levels = 1 + r.fork(0x6261_7273).pick(options.max_bar_levels.max(1));
                bars = levels;
                // The original single level stays as it was. Stacked levels sit 0.28 h apart
                // (0.22 before) so that the training targets, a surface band of half-width
                // 1/32 max-pooled to 32^3, keep each level as its own run of cells with empty
                // cells between (at 0.22 h the bands of neighbouring levels merged into one
                // slab; the test below checks the separation).
                let (radius, first, step) =
                    if options.max_bar_levels > 1 { (leg * 0.6, 0.12, 0.28) } else { (leg * 0.6, 0.15, 0.22) };
                for level in 0..levels {
                    let y = h * (first + step * level as f32);
                    for z in [-ez, ez] {
                        cap(&mut s, [-ex, y, z], [ex, y, z], radius);
                    }
                }
            }
        }
        1 => {
            cyl(&mut s, r.range(0.04, 0.08), h / 2.0, 1, [0.0, h / 2.0, 0.0]);
            let foot = r.range(0.2, 0.3);
            if r.chance(0.5) {
                cyl(&mut s, foot, 0.02, 1, [0.0, 0.02, 0.0]);
            } else {
                // A ring foot with spokes.
                s.add(Placed::at(Prim::Torus(foot, 0.022), [0.0, 0.022, 0.0]));
                cap(&mut s, [-foot, 0.022, 0.0], [foot, 0.022, 0.0], 0.02);
                cap(&mut s, [0.0, 0.022, -foot], [0.0, 0.022, foot], 0.02);
            }
        }
        _ => {
            for x in [-ex, ex] {
                cap(&mut s, [x, h, 0.0], [x, 0.02, -ez], leg);
                cap(&mut s, [x, h, 0.0], [x, 0.02, ez], leg);
                bx(&mut s, [0.03, 0.02, ez], [x, 0.02, 0.0]);
            }
            cap(&mut s, [-ex, h * 0.5, 0.0], [ex, h * 0.5, 0.0], leg * 0.8);
        }
    }
    let name = match (variant, bars) {
        (0, 0) => "four-legs",
        (0, 1) => "four-legs, 1 bar level",
        (0, 2) => "four-legs, 2 bar levels",
        (0, _) => "four-legs, 3 bar levels",
        (3, 0) => "shelf",
        (3, 1) => "shelf, 1 bar level",
        (3, 2) => "shelf, 2 bar levels",
        (3, _) => "shelf, 3 bar levels",
        (1, _) => "pedestal",
        _ => "trestle",
    };
    (s, name)
}

fn car(r: &mut Rng) -> (Shape, &'static str) {
    let mut s = Shape::default();
    let variant = r.pick(4);
    let (len, wid, body_h) = (r.range(1.6, 2.0), r.range(0.7, 0.85), r.range(0.22, 0.3));
    let wheel_r = r.range(0.14, 0.18);
    let base = wheel_r * 0.9;
    rbx(&mut s, [len / 2.0, body_h / 2.0, wid / 2.0], 0.06, [0.0, base + body_h / 2.0, 0.0]);
    let top = base + body_h;
    let cab_h = if variant == 3 { r.range(0.14, 0.18) } else { r.range(0.2, 0.28) };
    match variant {
        0 => rbx(&mut s, [len * 0.25, cab_h / 2.0, wid * 0.45], 0.05, [-len * 0.05, top + cab_h / 2.0, 0.0]),
        1 => rbx(&mut s, [len * 0.3, cab_h / 2.0, wid * 0.45], 0.05, [-len * 0.18, top + cab_h / 2.0, 0.0]),
        2 => {
            rbx(&mut s, [len * 0.16, cab_h / 2.0, wid * 0.45], 0.04, [len * 0.08, top + cab_h / 2.0, 0.0]);
            for z in [-wid / 2.0 + 0.02, wid / 2.0 - 0.02] {
                bx(&mut s, [len * 0.22, 0.06, 0.02], [-len * 0.27, top + 0.06, z]);
            }
        }
        _ => rbx(&mut s, [len * 0.2, cab_h / 2.0, wid * 0.42], 0.06, [-len * 0.12, top + cab_h / 2.0, 0.0]),
    }
    for x in [len * 0.32, -len * 0.32] {
        for z in [-wid / 2.0, wid / 2.0] {
            cyl(&mut s, wheel_r, 0.06, 2, [x, wheel_r, z]);
        }
    }
    (s, ["sedan", "hatchback", "pickup", "sports"][variant])
}

fn airplane(r: &mut Rng) -> (Shape, &'static str) {
    let mut s = Shape::default();
    let (len, rad) = (r.range(1.6, 2.0), r.range(0.08, 0.12));
    cap(&mut s, [-len / 2.0, 0.0, 0.0], [len / 2.0, 0.0, 0.0], rad);
    let span = r.range(1.4, 2.0);
    let chord = r.range(0.2, 0.32);
    let wing = r.pick(3);
    match wing {
        0 => bx(&mut s, [chord / 2.0, 0.015, span / 2.0], [0.05, 0.0, 0.0]),
        1 => {
            let sweep = r.range(0.3, 0.55);
            for sgn in [-1.0f32, 1.0] {
                let half = span / 4.0;
                s.add(Placed::rotated(
                    Prim::Box([chord / 2.0, 0.015, half]),
                    1,
                    sgn * sweep,
                    [0.05 - half * sweep.sin(), 0.0, sgn * half * sweep.cos()],
                ));
            }
        }
        _ => s.add(Placed::at(
            Prim::Prism([[len * 0.25, 0.0], [-len * 0.3, span / 2.0], [-len * 0.3, -span / 2.0]], 0.015),
            [0.0; 3],
        )),
    }
    // Tail: a fin is a triangle in the x-y plane (prism rotated about x).
    let tail = r.pick(3);
    let tx = -len / 2.0;
    let fin_h = r.range(0.25, 0.35);
    let fin = |x: f32, z: f32| {
        Placed::rotated(Prim::Prism([[x + 0.25, 0.0], [x, 0.0], [x, -fin_h]], 0.012), 0, FRAC_PI_2, [0.0, 0.0, z])
    };
    match tail {
        0 => {
            s.add(fin(tx, 0.0));
            bx(&mut s, [0.08, 0.01, 0.3], [tx + 0.06, 0.02, 0.0]);
        }
        1 => {
            s.add(fin(tx, 0.0));
            bx(&mut s, [0.08, 0.01, 0.28], [tx + 0.04, fin_h, 0.0]);
        }
        _ => {
            for z in [-0.2, 0.2] {
                s.add(fin(tx, z));
            }
            bx(&mut s, [0.08, 0.01, 0.3], [tx + 0.06, 0.02, 0.0]);
        }
    }
    let engines = [0, 2, 4][r.pick(3)];
    for k in 0..engines {
        let z = [-0.35f32, 0.35, -0.65, 0.65][k] * span / 2.0 / 0.7;
        cyl(&mut s, 0.05, 0.12, 0, [0.12, -0.08, z]);
    }
    (s, ["straight", "swept", "delta"][wing])
}

fn rifle(r: &mut Rng) -> (Shape, &'static str) {
    let mut s = Shape::default();
    let barrel = r.range(0.7, 1.0);
    cyl(&mut s, 0.026, barrel / 2.0, 0, [barrel / 2.0, 0.0, 0.0]);
    let rec = r.range(0.3, 0.4);
    bx(&mut s, [rec / 2.0, 0.05, 0.03], [-rec / 2.0, -0.01, 0.0]);
    let stock = r.pick(3);
    let back = -rec;
    match stock {
        0 => s.add(Placed::rotated(Prim::Box([0.22, 0.06, 0.03]), 2, 0.12, [back - 0.2, -0.05, 0.0])),
        1 => {
            cap(&mut s, [back, 0.02, 0.0], [back - 0.4, 0.0, 0.0], 0.015);
            cap(&mut s, [back, -0.05, 0.0], [back - 0.4, -0.1, 0.0], 0.015);
            bx(&mut s, [0.02, 0.08, 0.03], [back - 0.4, -0.05, 0.0]);
        }
        _ => {
            s.add(Placed::rotated(Prim::Box([0.03, 0.07, 0.025]), 2, 0.3, [back + 0.06, -0.11, 0.0]));
            bx(&mut s, [0.2, 0.045, 0.03], [back - 0.2, -0.02, 0.0]);
        }
    }
    let tilt = if r.chance(0.5) { 0.0 } else { r.range(0.15, 0.35) };
    s.add(Placed::rotated(Prim::Box([0.035, r.range(0.08, 0.12), 0.022]), 2, tilt, [-rec * 0.3, -0.13, 0.0]));
    if r.chance(0.5) {
        cyl(&mut s, 0.025, 0.14, 0, [-rec * 0.4, 0.09, 0.0]);
        bx(&mut s, [0.01, 0.02, 0.01], [-rec * 0.6, 0.055, 0.0]);
        bx(&mut s, [0.01, 0.02, 0.01], [-rec * 0.2, 0.055, 0.0]);
    }
    (s, ["straight-stock", "skeleton-stock", "pistol-grip"][stock])
}
