//! GroupNorm (+ SiLU) over (B, C, spatial...) tensors: `glsl/norm/group_norm.comp`, with the
//! skip concat and the ResnetBlock modulation fused into its input.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::{Columns, Tensor};
use crate::ops::spec_u32;
use crate::record::{Dispatch, Pod, Recorder};

/// The official models' group count: min(32, C).
pub fn default_groups(channels: usize) -> usize {
    channels.min(32)
}

/// Options of one GroupNorm.
#[derive(Clone, Copy, Debug)]
pub struct GroupNorm {
    pub groups: usize,
    pub eps: f32,
    /// Apply SiLU to the normalised output.
    pub silu: bool,
}

impl GroupNorm {
    /// groups = min(32, C), eps = 1e-5 (the official configuration).
    pub fn official(channels: usize, silu: bool) -> Self {
        GroupNorm { groups: default_groups(channels), eps: 1e-5, silu }
    }
}

/// Per-sample, per-channel modulation applied to the input before the statistics: C columns of
/// (B, width) tensors (`Tensor::into()` for a (B, C) tensor).
#[derive(Clone, Copy, Debug)]
pub enum Modulation<'a> {
    /// h + shift[b, c] (time embedding only).
    Shift(Columns<'a>),
    /// h * scale[b, c] + shift[b, c] (text-conditioned ResnetBlock).
    ScaleShift { scale: Columns<'a>, shift: Columns<'a> },
}

/// Where the modulation vectors sit (`ModulationLayout` in group_norm.comp): push constants, so
/// that blocks reading different columns of one fused time-MLP output share a pipeline.
#[repr(C)]
#[derive(Clone, Copy, Default)]
struct ModulationLayout {
    scale_stride: u32,
    scale_offset: u32,
    shift_stride: u32,
    shift_offset: u32,
}

// SAFETY: repr(C), four u32 fields: no padding, no pointers.
unsafe impl Pod for ModulationLayout {}

/// Inputs of a GroupNorm: `x`, optionally concatenated with `x2` along channels, optionally
/// modulated.
#[derive(Clone, Copy, Debug)]
pub struct NormInput<'a> {
    pub x: &'a Tensor,
    pub x2: Option<&'a Tensor>,
    pub modulation: Option<Modulation<'a>>,
}

impl<'a> NormInput<'a> {
    pub fn plain(x: &'a Tensor) -> Self {
        NormInput { x, x2: None, modulation: None }
    }
}

/// out = GN(x) * gamma + beta (then SiLU), x and out of shape (B, C, ...), gamma/beta (C).
pub fn group_norm(
    rec: &mut Recorder,
    p: GroupNorm,
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    out: &Tensor,
) -> Result<()> {
    group_norm_fused(rec, p, NormInput::plain(x), gamma, beta, out)
}

/// out = GN(modulate(concat(x, x2))) * gamma + beta (then SiLU).
pub fn group_norm_fused(
    rec: &mut Recorder,
    p: GroupNorm,
    input: NormInput<'_>,
    gamma: &Tensor,
    beta: &Tensor,
    out: &Tensor,
) -> Result<()> {
    let x = input.x;
    if x.shape.len() < 2 {
        return Err(invalid!("group_norm: `{}` must be (B, C, ...), found {:?}", x.label(), x.shape));
    }
    let (b, c1) = (x.shape[0], x.shape[1]);
    let spatial = &x.shape[2..];
    let s: usize = spatial.iter().product();
    let c2 = match input.x2 {
        Some(x2) if x2.shape.len() == x.shape.len() && x2.shape[0] == b && &x2.shape[2..] == spatial => x2.shape[1],
        Some(x2) => {
            return Err(invalid!(
                "group_norm: skip `{}` {:?} does not match `{}` {:?} outside the channel axis",
                x2.label(),
                x2.shape,
                x.label(),
                x.shape
            ))
        }
        None => 0,
    };
    let c = c1 + c2;
    if p.groups == 0 || c % p.groups != 0 {
        return Err(invalid!("group_norm: {} groups do not divide {c} channels of `{}`", p.groups, x.label()));
    }
    let mut out_shape = x.shape.clone();
    out_shape[1] = c;
    out.expect_shape(&out_shape)?;
    gamma.expect_shape(&[c])?;
    beta.expect_shape(&[c])?;
    x.expect_f32_len(b * c1 * s)?;
    out.expect_f32_len(b * c * s)?;
    let (mode, scale, shift) = match input.modulation {
        None => (0, None, None),
        Some(Modulation::Shift(shift)) => (1, None, Some(shift)),
        Some(Modulation::ScaleShift { scale, shift }) => (2, Some(scale), Some(shift)),
    };
    let mut layout = ModulationLayout::default();
    if let Some(sh) = shift {
        layout.shift_stride = spec_u32(sh.width_for(b, c)?, "modulation width")?;
        layout.shift_offset = spec_u32(sh.start, "modulation column")?;
    }
    if let Some(sc) = scale {
        layout.scale_stride = spec_u32(sc.width_for(b, c)?, "modulation width")?;
        layout.scale_offset = spec_u32(sc.start, "modulation column")?;
    }
    let (scale, shift) = (scale.map_or(x, |v| v.tensor), shift.map_or(x, |v| v.tensor));
    let segments = b * p.groups;
    let x2 = input.x2.unwrap_or(x);
    let vec4 =
        s.is_multiple_of(4) && [x.view.offset, x2.view.offset, out.view.offset].iter().all(|o| o.is_multiple_of(16));
    // One invocation per (vector) voxel of a channel up to 256: small volumes (4^3, 8^3) would
    // leave most of a 256-wide workgroup idle and pay its full reduction.
    let per_channel = if vec4 { s / 4 } else { s };
    let wg = spec_u32(per_channel.next_power_of_two().clamp(16, 256), "workgroup size")?;
    let kernel = if p.silu { KernelId::GroupNormSilu } else { KernelId::GroupNormPlain };
    let n = (b * c * s) as u64;
    rec.dispatch(
        Dispatch::new(kernel)
            .spec(slots::group_norm::WG, wg)
            .spec(slots::group_norm::C, spec_u32(c, "channels")?)
            .spec(slots::group_norm::S, spec_u32(s, "spatial size")?)
            .spec(slots::group_norm::G, spec_u32(p.groups, "groups")?)
            .spec(slots::group_norm::EPS, p.eps.to_bits())
            .spec(slots::group_norm::C1, spec_u32(c1, "channels")?)
            .spec(slots::group_norm::MODULATE, mode)
            .spec(slots::group_norm::VEC4, u32::from(vec4))
            .bind(slots::group_norm::X1, &x.view)
            .bind(slots::group_norm::X4, &x.view)
            .bind(slots::group_norm::SKIP1, &x2.view)
            .bind(slots::group_norm::SKIP4, &x2.view)
            .bind(slots::group_norm::GAMMA, &gamma.view)
            .bind(slots::group_norm::BETA, &beta.view)
            .bind(slots::group_norm::SCALE, &scale.view)
            .bind(slots::group_norm::SHIFT, &shift.view)
            .bind(slots::group_norm::DST, &out.view)
            .bind(slots::group_norm::DST4, &out.view)
            .push(&layout)
            .groups(spec_u32(segments, "batch x groups")?, 1, 1)
            .label(format!(
                "group_norm{}{} {:?}{} g={}",
                ["", "+shift", "+scale_shift"][mode as usize],
                if p.silu { "+silu" } else { "" },
                x.shape,
                if c2 > 0 { format!("+{c2}ch") } else { String::new() },
                p.groups
            ))
            .cost(10 * n, 16 * n),
    )
}
