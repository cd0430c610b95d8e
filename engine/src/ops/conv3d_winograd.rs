//! Dense 3x3x3 stride-1 pad-1 convolution in the Winograd domain, F(2x2x2, 3x3x3)
//! (`conv3d_winograd.comp`): 64 products per 2x2x2 output tile and channel pair instead of 216.
//! The weights are transformed once, at model load (`transform_weights`, in f64); the input
//! transform, the products and the output transform are fused in one kernel that keeps the
//! transform domain in registers, one z slice at a time, so no transformed tensor is ever
//! stored (whatever the device's maxStorageBufferRange). Fused like the direct kernels: the skip
//! concat (a second input), the bias and a residual add. Upsampled inputs are not taken here:
//! the upsample fold (`conv3d::fold_upsample_weights`) already does 8 taps a voxel there.

use crate::context::Context;
use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::conv3d::ConvInput;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Pod, Recorder};
use crate::tuning::TuneMode;

/// Push constants of conv3d_winograd (`Shape` in the kernel).
#[repr(C)]
#[derive(Clone, Copy)]
struct WinogradShape {
    cin: u32,
    cin1: u32,
    cout: u32,
    /// d, h, w: input = output extents.
    extents: [u32; 3],
    /// Bit 0: add the bias; bit 1: add the residual.
    epilogue: u32,
}

// SAFETY: repr(C), u32 fields only: no padding, no pointers.
unsafe impl Pod for WinogradShape {}

/// Output tile of a Winograd transform of a 3x3x3 conv: F(2x2x2, 3x3x3) (4^3 transform-domain
/// points a tile, 64 products for 8 outputs) or F(4x4x4, 3x3x3) (6^3 points, 216 products for 64
/// outputs: 2.37x fewer than F(2)'s, at about 10x its rounding error, still far inside f32
/// tolerances: docs/PERFORMANCE.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum WinogradTile {
    F2,
    F4,
}

impl WinogradTile {
    /// Outputs a tile along each axis.
    pub fn edge(self) -> usize {
        match self {
            WinogradTile::F2 => 2,
            WinogradTile::F4 => 4,
        }
    }

    /// Transform-domain points along each axis (edge + 2).
    pub fn alpha(self) -> usize {
        self.edge() + 2
    }

    /// Transform-domain points a tile (alpha^3).
    pub fn points(self) -> usize {
        self.alpha().pow(3)
    }

    /// The tile of transformed weights of shape `transformed_shape_of(tile, ..)`.
    pub fn of_transformed(shape: &[usize]) -> Option<Self> {
        match shape {
            [4, 16, _, _] => Some(WinogradTile::F2),
            [6, 36, _, _] => Some(WinogradTile::F4),
            _ => None,
        }
    }

    /// G: u = G g for a 3-tap filter g (one row a transform-domain point).
    fn g(self) -> &'static [[f64; 3]] {
        match self {
            WinogradTile::F2 => &G2,
            WinogradTile::F4 => &G4,
        }
    }
}

/// G of F(2, 3) (interpolation points 0, 1, -1, infinity).
const G2: [[f64; 3]; 4] = [[1.0, 0.0, 0.0], [0.5, 0.5, 0.5], [0.5, -0.5, 0.5], [0.0, 0.0, 1.0]];

/// G of F(4, 3) (interpolation points 0, 1, -1, 2, -2, infinity), matching B^T and A^T in
/// conv3d_winograd_f4_input.comp / _output.comp.
const G4: [[f64; 3]; 6] = [
    [1.0 / 4.0, 0.0, 0.0],
    [-1.0 / 6.0, -1.0 / 6.0, -1.0 / 6.0],
    [-1.0 / 6.0, 1.0 / 6.0, -1.0 / 6.0],
    [1.0 / 24.0, 1.0 / 12.0, 1.0 / 6.0],
    [1.0 / 24.0, -1.0 / 12.0, 1.0 / 6.0],
    [0.0, 0.0, 1.0],
];

/// Shape of the F(2) transformed weights of a k3 conv C_in -> C_out (`transformed_shape_of`).
pub fn transformed_shape(cout: usize, cin: usize) -> [usize; 4] {
    transformed_shape_of(WinogradTile::F2, cout, cin)
}

/// Shape of the transformed weights of a k3 conv C_in -> C_out: for each transform-domain point
/// p = (a = z, b = y, c = x), alpha z slices times alpha^2 (b, c), a (C_out, C_in) matrix, input
/// channels contiguous (8 lanes' weights of 8 input channels are one cache line).
pub fn transformed_shape_of(tile: WinogradTile, cout: usize, cin: usize) -> [usize; 4] {
    let a = tile.alpha();
    [a, a * a, cout, cin]
}

/// F(2) weights: `transform_weights_of(WinogradTile::F2, ..)`.
pub fn transform_weights(w: &[f32], cout: usize, cin: usize) -> Result<Vec<f32>> {
    transform_weights_of(WinogradTile::F2, w, cout, cin)
}

/// U = G g G^T along each axis of k3 weights (C_out, C_in, 3, 3, 3), or of their padded rows
/// (C_out, C_in, 3, 3, 4; `conv3d::pad_weight_rows`), in f64, stored f32 in the layout of
/// `transformed_shape_of`: 64 / 27 (F(2)) or 216 / 27 (F(4)) of the weights' memory.
pub fn transform_weights_of(tile: WinogradTile, w: &[f32], cout: usize, cin: usize) -> Result<Vec<f32>> {
    let row = match w.len() {
        n if n == cout * cin * 27 => 3,
        n if n == cout * cin * 36 => 4,
        n => return Err(invalid!("winograd: {n} weight values for ({cout}, {cin}, 3, 3, 3)")),
    };
    let (g, a) = (tile.g(), tile.alpha());
    let mut out = vec![0.0f32; tile.points() * cout * cin];
    // Separable: G along kw, then kh, then kd (f64 throughout).
    let (mut gx, mut gy) = (vec![0.0f64; 9 * a], vec![0.0f64; 3 * a * a]);
    for co in 0..cout {
        for ci in 0..cin {
            let w = &w[(co * cin + ci) * 9 * row..][..9 * row];
            for kdh in 0..9 {
                for c in 0..a {
                    gx[kdh * a + c] = (0..3).map(|kw| g[c][kw] * f64::from(w[kdh * row + kw])).sum();
                }
            }
            for kd in 0..3 {
                for b in 0..a {
                    for c in 0..a {
                        gy[(kd * a + b) * a + c] = (0..3).map(|kh| g[b][kh] * gx[(kd * 3 + kh) * a + c]).sum();
                    }
                }
            }
            for (pa, ga) in g.iter().enumerate() {
                for b in 0..a {
                    for c in 0..a {
                        let u: f64 = (0..3).map(|kd| ga[kd] * gy[(kd * a + b) * a + c]).sum();
                        out[(((pa * a + b) * a + c) * cout + co) * cin + ci] = u as f32;
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Which Winograd weights, if any, a model loaded on `ctx` should store for its stride-1 k3 conv
/// C_in -> C_out on an `extent`^3 grid: the tile the built-in choice table picks for that shape
/// (`conv3d_tune::winograd_builtin_tile`); elsewhere F(2) where the tuner times new shapes
/// (`TuneMode::Tune`) on a device with shuffles (it then offers the fused and the three-stage
/// kernel); nowhere else, since the weights take 64 / 27 (F(2)) or 216 / 27 (F(4)) of the conv's
/// weight memory.
pub fn wanted(ctx: &Context, cin: usize, cout: usize, extent: usize) -> Option<WinogradTile> {
    let info = ctx.info();
    if !info.has_shuffle_kernels() {
        return None;
    }
    crate::ops::conv3d_tune::winograd_builtin_tile(info, cin, cout, extent)
        .or((ctx.tuning().mode() == TuneMode::Tune).then_some(WinogradTile::F2))
}

/// Name under which a model stores the Winograd weights of conv weight `weight`.
pub fn transformed_name(weight: &str) -> String {
    format!("{weight}{TRANSFORMED_SUFFIX}")
}

/// Suffix of `transformed_name`.
pub const TRANSFORMED_SUFFIX: &str = ".winograd";

/// Tiling of the Winograd kernel: `wg` invocations (one output tile each), `tm` output
/// channels a workgroup.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WinogradTiling {
    pub wg: u32,
    pub tm: u32,
}

impl WinogradTiling {
    /// The tiling for `cout` output channels with subgroups of `sg` lanes.
    pub fn for_shape(sg: u32, cout: usize) -> Self {
        WinogradTiling { wg: 8 * sg, tm: (cout.next_power_of_two() as u32).min(16) }
    }
}

/// The extents of a Winograd conv, checked: batch, channels of x and of the skip, output
/// channels, and the (input = output) volume.
pub(crate) struct WinogradShapes {
    pub tile: WinogradTile,
    pub b: usize,
    pub cin1: usize,
    pub cin2: usize,
    pub cout: usize,
    pub dhw: [usize; 3],
}

/// Checks the tensors of `conv3d_winograd` / `conv3d_winograd_gemm` against each other.
pub(crate) fn check_shapes(
    input: ConvInput<'_>,
    transformed: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
) -> Result<WinogradShapes> {
    let x = input.x;
    let [b, cin1, d, h, w] = x.shape[..] else {
        return Err(invalid!("winograd conv: `{}` must be (B, C, D, H, W), found {:?}", x.label(), x.shape));
    };
    if input.upsample {
        return Err(invalid!("winograd conv: `{}` is upsampled; use the folded conv", x.label()));
    }
    let cin2 = match input.x2 {
        None => 0,
        Some(x2) => match x2.shape[..] {
            [b2, c2, d2, h2, w2] if b2 == b && [d2, h2, w2] == [d, h, w] => c2,
            _ => {
                return Err(invalid!(
                    "winograd conv: skip `{}` {:?} does not match `{}` {:?} outside the channel axis",
                    x2.label(),
                    x2.shape,
                    x.label(),
                    x.shape
                ))
            }
        },
    };
    let cin = cin1 + cin2;
    let cout = transformed.shape.get(2).copied().unwrap_or(0);
    let tile = WinogradTile::of_transformed(&transformed.shape).unwrap_or(WinogradTile::F2);
    transformed.expect_shape(&transformed_shape_of(tile, cout, cin))?;
    if transformed.view.f16 {
        return Err(invalid!("winograd conv: weights `{}` must be f32", transformed.label()));
    }
    if cout == 0 || cin1 == 0 || d == 0 || h == 0 || w == 0 {
        return Err(invalid!("winograd conv: empty shape {:?} -> {cout} channels", x.shape));
    }
    out.expect_shape(&[b, cout, d, h, w])?;
    x.expect_f32_len(x.len())?;
    out.expect_f32_len(out.len())?;
    if let Some(x2) = input.x2 {
        x2.expect_f32_len(x2.len())?;
    }
    if let Some(bias) = bias {
        bias.expect_shape(&[cout])?;
    }
    if let Some(r) = residual {
        r.expect_shape(&out.shape)?;
    }
    Ok(WinogradShapes { tile, b, cin1, cin2, cout, dhw: [d, h, w] })
}

/// out = conv3d_k3s1p1(concat(x, x2), weight) + bias + residual, with `transformed` the
/// weights from `transform_weights`.
pub fn conv3d_winograd(
    rec: &mut Recorder,
    input: ConvInput<'_>,
    transformed: &Tensor,
    bias: Option<&Tensor>,
    residual: Option<&Tensor>,
    out: &Tensor,
    tiling: WinogradTiling,
) -> Result<()> {
    let WinogradShapes { tile, b, cin1, cin2, cout, dhw: [d, h, w] } =
        check_shapes(input, transformed, bias, residual, out)?;
    if tile != WinogradTile::F2 {
        return Err(invalid!(
            "winograd conv: the fused kernel takes F(2) weights, `{}` are {tile:?}",
            transformed.label()
        ));
    }
    let cin = cin1 + cin2;
    let x = input.x;
    let info = rec.context().info();
    let sg = info.subgroup_size;
    if !info.subgroup_shuffle {
        return Err(invalid!("winograd conv: needs subgroup shuffles, which the device lacks"));
    }
    let WinogradTiling { wg, tm } = tiling;
    if wg == 0 || wg % sg != 0 || tm == 0 || tm > 32 {
        return Err(invalid!("winograd conv: bad tiling {tiling:?} for subgroup size {sg}"));
    }
    let u = |v: usize, what: &str| spec_u32(v, what);
    let tiles = div_up(d, 2) * div_up(h, 2) * div_up(w, 2);
    // Volumes of fewer tiles than a workgroup (4^3: 8 tiles) get as many subgroups as they fill.
    let wg = wg.min(sg * u32::try_from(div_up(tiles, sg as usize)).unwrap_or(u32::MAX));
    let shape = WinogradShape {
        cin: u(cin, "C_in")?,
        cin1: u(cin1, "C_in")?,
        cout: u(cout, "C_out")?,
        extents: [u(d, "D")?, u(h, "H")?, u(w, "W")?],
        epilogue: u32::from(bias.is_some()) | (u32::from(residual.is_some()) << 1),
    };
    // FLOPs as the direct conv counts them (so that rates compare); bytes: input, weights,
    // output (and residual) once.
    let flops = 2 * (b * cout * d * h * w * cin * 27) as u64;
    let bytes =
        4 * (b * cin * d * h * w + transformed.len() + out.len() * (1 + usize::from(residual.is_some()))) as u64;
    let label = format!(
        "conv3d k3s1 {cin}->{cout} {d}x{h}x{w}{} winograd{}",
        if cin2 > 0 { " concat" } else { "" },
        if residual.is_some() { " +res" } else { "" }
    );
    let groups = |n: usize, what: &str| -> Result<u32> {
        let g = u(n, what)?;
        if g > 65535 {
            return Err(invalid!("winograd conv: {g} {what} exceed 65535 workgroups"));
        }
        Ok(g)
    };
    use slots::conv3d_winograd as s;
    let x2 = input.x2.unwrap_or(x);
    let dispatch = Dispatch::new(KernelId::Conv3dWinograd)
        .spec(s::WG, wg)
        .spec(s::TM, tm)
        .spec(s::SG, sg)
        .spec(s::HAS_SKIP, u32::from(cin2 > 0))
        .push(&shape)
        .bind(s::X1, &x.view)
        .bind(s::SKIP1, &x2.view)
        .bind(s::W1, &transformed.view)
        .bind(s::BIAS, bias.map_or(&x.view, |t| &t.view))
        .bind(s::RESIDUAL, residual.map_or(&x.view, |t| &t.view))
        .bind(s::DST, &out.view)
        .groups(
            groups(div_up(tiles, wg as usize), "tile groups")?,
            groups(div_up(cout, tm as usize), "channel groups")?,
            groups(b, "batch")?,
        );
    rec.dispatch(dispatch.label(label).cost(flops, bytes))
}
