//! GroupNorm (+ SiLU) over (B, C, spatial...) tensors: `glsl/norm/group_norm.comp`.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::spec_u32;
use crate::record::{Dispatch, Recorder};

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

/// out = GN(x) * gamma + beta (then SiLU), x and out of shape (B, C, ...), gamma/beta (C).
pub fn group_norm(
    rec: &mut Recorder,
    p: GroupNorm,
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    out: &Tensor,
) -> Result<()> {
    if x.shape.len() < 2 {
        return Err(invalid!("group_norm: `{}` must be (B, C, ...), found {:?}", x.label(), x.shape));
    }
    let (b, c) = (x.shape[0], x.shape[1]);
    let s: usize = x.shape[2..].iter().product();
    if p.groups == 0 || c % p.groups != 0 {
        return Err(invalid!("group_norm: {} groups do not divide {c} channels of `{}`", p.groups, x.label()));
    }
    out.expect_shape(&x.shape)?;
    gamma.expect_shape(&[c])?;
    beta.expect_shape(&[c])?;
    for t in [x, out] {
        t.expect_f32_len(b * c * s)?;
    }
    let segments = b * p.groups;
    let wg = 256;
    let kernel = if p.silu { KernelId::GroupNormSilu } else { KernelId::GroupNormPlain };
    let n = (b * c * s) as u64;
    rec.dispatch(
        Dispatch::new(kernel)
            .spec(slots::group_norm::WG, wg)
            .spec(slots::group_norm::C, spec_u32(c, "channels")?)
            .spec(slots::group_norm::S, spec_u32(s, "spatial size")?)
            .spec(slots::group_norm::G, spec_u32(p.groups, "groups")?)
            .spec(slots::group_norm::EPS, p.eps.to_bits())
            .bind(slots::group_norm::X, &x.view)
            .bind(slots::group_norm::GAMMA, &gamma.view)
            .bind(slots::group_norm::BETA, &beta.view)
            .bind(slots::group_norm::DST, &out.view)
            .groups(spec_u32(segments, "batch x groups")?, 1, 1)
            .label(format!("group_norm{} {:?} g={}", if p.silu { "+silu" } else { "" }, x.shape, p.groups))
            .cost(8 * n, 16 * n),
    )
}
