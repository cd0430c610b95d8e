//! Sparse convolution over the rows of a sparse structure (`glsl/sparse/sparse_conv.comp`):
//! ocnn's OctreeConv (3x3x3, stride 1 or 2, through a kernel map), the nearest upsample fused
//! into the following conv (the `Up` map), and Conv1x1. Features are (rows, channels)
//! row-major, weights (27, C_in, C_out) as ocnn stores them (Conv1x1: nn.Linear's (C_out, C_in)).
//! The epilogue fuses bias, the per-sample time-embedding add and a residual.

use crate::device::{DeviceInfo, DeviceKind};
use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::{Columns, DType, Tensor};
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Pod, Recorder};
use crate::sparse::TAPS;

/// What the convolution reads: `x` (rows, C1), optionally followed by `x2` (rows, C2) along
/// channels (the U-Net's [current, skip] concat, never materialised).
#[derive(Clone, Copy, Debug)]
pub struct SparseInput<'a> {
    pub x: &'a Tensor,
    pub x2: Option<&'a Tensor>,
}

impl<'a> SparseInput<'a> {
    pub fn plain(x: &'a Tensor) -> Self {
        SparseInput { x, x2: None }
    }

    /// Rows and total channels, after checking that both parts agree on rows.
    pub fn shape(&self, op: &str) -> Result<(usize, usize, usize)> {
        let [n, c1] = self.x.shape[..] else {
            return Err(invalid!("{op}: `{}` must be (rows, C), found {:?}", self.x.label(), self.x.shape));
        };
        let c2 = match self.x2 {
            None => 0,
            Some(x2) => match x2.shape[..] {
                [n2, c2] if n2 == n => c2,
                _ => {
                    return Err(invalid!(
                        "{op}: skip `{}` {:?} does not have the {n} rows of `{}`",
                        x2.label(),
                        x2.shape,
                        self.x.label()
                    ))
                }
            },
        };
        self.x.expect_f32_len(n * c1)?;
        if let Some(x2) = self.x2 {
            x2.expect_f32_len(n * c2)?;
        }
        Ok((n, c1, c2))
    }
}

/// Per-sample vector added to every row of that sample (the ResnetBlock's time embedding).
#[derive(Clone, Copy, Debug)]
pub struct SampleAdd<'a> {
    /// C_out columns of a (batch, width) tensor (`Tensor::into()` for a (batch, C_out) one).
    pub values: Columns<'a>,
    /// (rows, 4) coordinates of the output rows; component 0 is the sample.
    pub coords: &'a Tensor,
}

const EPILOGUE_BIAS: u32 = 1;
const EPILOGUE_RESIDUAL: u32 = 2;
const EPILOGUE_SAMPLE_ADD: u32 = 4;
const VISIT_IN_ORDER: u32 = 8;

/// The kernel's push constants (`Shape` in sparse_conv.comp): shapes are runtime values so
/// that one pipeline serves every level (CPU drivers compile each specialization with LLVM).
#[repr(C)]
#[derive(Clone, Copy)]
struct SparseConvShape {
    rows: u32,
    cin: u32,
    cin1: u32,
    cout: u32,
    epilogue: u32,
    /// Row width and first column of the sample-add vectors.
    add_stride: u32,
    add_offset: u32,
}

// SAFETY: repr(C), seven u32 fields: no padding, no pointers.
unsafe impl Pod for SparseConvShape {}

/// Taps and epilogue of one sparse convolution.
#[derive(Clone, Copy, Debug, Default)]
pub struct SparseConv<'a> {
    /// (rows_out, 27) map into the input rows; None: Conv1x1 (the row itself).
    pub map: Option<&'a Tensor>,
    pub bias: Option<&'a Tensor>,
    pub sample_add: Option<SampleAdd<'a>>,
    /// (rows_out, C_out), added last.
    pub residual: Option<&'a Tensor>,
    /// Valid (row, tap) pairs of `map`, when known: the reported FLOPs count only those.
    pub valid_taps: Option<u64>,
    /// (rows_out) u32 permutation: the order in which the rows are computed
    /// (`SparseLevel::conv_order`); the output is the same in any order.
    pub order: Option<&'a Tensor>,
}

/// Outputs (rows x channels) from which a sparse conv on a CPU device takes the wide tile.
const CPU_WIDE_OUTPUTS: usize = 1 << 18;

/// Tiling: a subgroup owns `tm` output channels x (subgroup size * `tj`) rows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SparseTiling {
    pub wg: u32,
    pub tm: u32,
    pub tj: u32,
}

impl SparseTiling {
    /// The tiling for `rows` output rows of `cout` channels on this device.
    pub fn for_shape(info: &DeviceInfo, rows: usize, cout: usize) -> Self {
        let tm = (cout.next_power_of_two() as u32).clamp(1, 16);
        match info.kind {
            // CPU devices: up to 32 channels x 4 rows per lane where the conv has at least
            // `CPU_WIDE_OUTPUTS` outputs or 128 channels (the official SDF U-Net: 32 x 4 is
            // 10-18 % faster than 16 x 4 on every level, `sparse --only-sweep`), 8 x 4 below.
            // Each tile size is a set of pipelines (one to two seconds of LLVM each on a first
            // run), and small convs gain little from the wider tile: the bundled model's 16- to
            // 64-channel levels have at most 1410 rows and its leaves 8 channels, so its SDF
            // stage compiles only 8-wide tiles. The tile does not change the order of any
            // output's FMAs.
            DeviceKind::Cpu => {
                let wide = (cout.next_power_of_two() as u32).clamp(1, 32);
                let tm = if cout >= 128 || rows * cout >= CPU_WIDE_OUTPUTS { wide } else { tm.min(8) };
                SparseTiling { wg: 8 * info.subgroup_size, tm, tj: 4 }
            }
            _ => SparseTiling { wg: 4 * info.subgroup_size, tm: tm.min(16), tj: 1 },
        }
    }
}

/// out = conv(input) through `conv.map` (weights (27, C_in, C_out)), or Conv1x1 without a map
/// (weights (C_out, C_in)), plus the epilogue. Tiling from [`SparseTiling::for_shape`].
pub fn sparse_conv(
    rec: &mut Recorder,
    conv: &SparseConv<'_>,
    input: SparseInput<'_>,
    weight: &Tensor,
    out: &Tensor,
) -> Result<()> {
    let (rows, cout) = (out.shape.first().copied().unwrap_or(0), out.shape.get(1).copied().unwrap_or(0));
    let tiling = SparseTiling::for_shape(rec.context().info(), rows, cout);
    sparse_conv_tiled(rec, conv, input, weight, out, tiling)
}

/// [`sparse_conv`] with an explicit tiling (benchmarks sweep it).
pub fn sparse_conv_tiled(
    rec: &mut Recorder,
    conv: &SparseConv<'_>,
    input: SparseInput<'_>,
    weight: &Tensor,
    out: &Tensor,
    tiling: SparseTiling,
) -> Result<()> {
    let (n_in, cin1, cin2) = input.shape("sparse_conv")?;
    let cin = cin1 + cin2;
    let [n, cout] = out.shape[..] else {
        return Err(invalid!("sparse_conv: `{}` must be (rows, C_out), found {:?}", out.label(), out.shape));
    };
    out.expect_f32_len(n * cout)?;
    let taps = match conv.map {
        Some(map) => {
            if map.dtype != DType::U32 || map.shape != [n, TAPS] {
                return Err(invalid!(
                    "sparse_conv: map `{}` must be ({n}, 27) u32 for output `{}`, found {:?} {:?}",
                    map.label(),
                    out.label(),
                    map.shape,
                    map.dtype
                ));
            }
            weight.expect_shape(&[TAPS, cin, cout])?;
            TAPS
        }
        None => {
            if n_in != n {
                return Err(invalid!("sparse_conv: Conv1x1 output `{}` needs the {n_in} input rows", out.label()));
            }
            weight.expect_shape(&[cout, cin])?;
            1
        }
    };
    if n == 0 || cin == 0 || cout == 0 {
        return Err(invalid!("sparse_conv: empty shape rows={n} C_in={cin} C_out={cout}"));
    }
    weight.expect_float_len(weight.len())?;
    if let Some(b) = conv.bias {
        b.expect_shape(&[cout])?;
    }
    if let Some(r) = conv.residual {
        r.expect_shape(&[n, cout])?;
    }
    if let Some(o) = conv.order {
        if o.dtype != DType::U32 || o.shape != [n] {
            return Err(invalid!(
                "sparse_conv: order `{}` must be ({n}) u32, found {:?} {:?}",
                o.label(),
                o.shape,
                o.dtype
            ));
        }
    }
    let mut add_stride = 0;
    if let Some(a) = conv.sample_add {
        let batch = a.values.tensor.shape.first().copied().unwrap_or(0);
        add_stride = a.values.width_for(batch, cout)?;
        if a.coords.shape != [n, 4] {
            return Err(invalid!(
                "sparse_conv: coords `{}` must be ({n}, 4), found {:?}",
                a.coords.label(),
                a.coords.shape
            ));
        }
    }
    let info = rec.context().info();
    let sg = info.subgroup_size;
    if !info.subgroup_shuffle {
        return Err(invalid!("sparse_conv needs subgroup shuffles, which {} lacks", info.name));
    }
    let SparseTiling { wg, tm, tj } = tiling;
    if wg % sg != 0 || tm == 0 || tj == 0 {
        return Err(invalid!("sparse_conv: bad tiling {tiling:?} for subgroup size {sg}"));
    }
    let vec4_x = cin1.is_multiple_of(4) && cin2.is_multiple_of(4) && sg.is_multiple_of(4);
    let vec4_w = taps == TAPS && cout % 4 == 0 && tm % 4 == 0;
    let rows_per_group = (wg * tj) as usize;
    let pairs = conv.valid_taps.unwrap_or((n * taps) as u64);
    let flops = 2 * pairs * (cin * cout) as u64;
    let bytes = 4 * (pairs * cin as u64 + weight.len() as u64 + (n * cout) as u64);
    let u = |v: usize, what: &str| spec_u32(v, what);
    let x2 = input.x2.unwrap_or(input.x);
    let any = &input.x.view;
    let flag = |on: bool, bit: u32| if on { bit } else { 0 };
    let epilogue = flag(conv.bias.is_some(), EPILOGUE_BIAS)
        | flag(conv.residual.is_some(), EPILOGUE_RESIDUAL)
        | flag(conv.sample_add.is_some(), EPILOGUE_SAMPLE_ADD)
        | flag(conv.order.is_some(), VISIT_IN_ORDER);
    let shape = SparseConvShape {
        rows: u(n, "rows")?,
        cin: u(cin, "C_in")?,
        cin1: u(cin1, "C_in")?,
        cout: u(cout, "C_out")?,
        epilogue,
        add_stride: u(add_stride, "sample-add width")?,
        add_offset: u(conv.sample_add.map_or(0, |a| a.values.start), "sample-add column")?,
    };
    let full_slices = cin1.is_multiple_of(sg as usize) && cin2.is_multiple_of(sg as usize);
    use slots::sparse_conv as s;
    rec.dispatch(
        Dispatch::new(KernelId::SparseConv)
            .spec(s::WG, wg)
            .spec(s::TAPS, taps as u32)
            .spec(s::HAS_SKIP, u32::from(cin2 > 0))
            .spec(s::FULL_SLICES, u32::from(full_slices))
            .spec(s::TM, tm)
            .spec(s::TJ, tj)
            .spec(s::SG, sg)
            .spec(s::TORCH_WEIGHT, u32::from(taps == 1))
            .spec(s::VEC4_X, u32::from(vec4_x))
            .spec(s::VEC4_W, u32::from(vec4_w))
            .spec(s::FLAT_TAPS, u32::from(taps == TAPS && cin == 1))
            .spec(s::VEC4_OUT, u32::from(cout % 4 == 0 && tm % 4 == 0))
            .push(&shape)
            .bind(s::X1, &input.x.view)
            .bind(s::X4, &input.x.view)
            .bind(s::SKIP1, &x2.view)
            .bind(s::SKIP4, &x2.view)
            .bind(s::W1, &weight.view)
            .bind(s::W4, &weight.view)
            .bind(s::BIAS, conv.bias.map_or(any, |t| &t.view))
            .bind(s::RESIDUAL, conv.residual.map_or(any, |t| &t.view))
            .bind(s::SAMPLE_ADD, conv.sample_add.map_or(any, |a| &a.values.tensor.view))
            .bind(s::COORDS, conv.sample_add.map_or(any, |a| &a.coords.view))
            .bind(s::MAP, conv.map.map_or(any, |t| &t.view))
            .bind(s::ORDER, conv.order.map_or(any, |t| &t.view))
            .bind(s::DST, &out.view)
            .bind(s::DST4, &out.view)
            .bind(s::RESIDUAL4, conv.residual.map_or(any, |t| &t.view))
            .groups(u(div_up(n, rows_per_group), "row groups")?, u(div_up(cout, tm as usize), "channel groups")?, 1)
            .label(format!(
                "sparse_conv {}{cin}->{cout} n={n}{}{}{}",
                if taps == 1 { "1x1 " } else { "" },
                if cin2 > 0 { " concat" } else { "" },
                if conv.sample_add.is_some() { " +temb" } else { "" },
                if conv.residual.is_some() { " +res" } else { "" }
            ))
            .cost(flops, bytes),
    )
}
