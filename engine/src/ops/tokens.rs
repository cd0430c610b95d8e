//! Layout changes around the sketch cross-attention (`glsl/attention/tokens.comp`): a voxel
//! grid (B, C, spatial...) to query tokens (B, N, C) plus the position encoding, patch
//! features plus their encoding, and attention output tokens back to the grid.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{grid_stride_groups, spec_u32};
use crate::record::{Dispatch, Recorder};

/// (B, N, C) of a layout change.
type Dims = (usize, usize, usize);

fn dispatch(
    rec: &mut Recorder,
    mode: u32,
    (b, n, c): Dims,
    x: &Tensor,
    pe: Option<&Tensor>,
    out: &Tensor,
) -> Result<()> {
    for t in [x, out] {
        t.expect_f32_len(b * n * c)?;
    }
    if let Some(pe) = pe {
        pe.expect_shape(&[n, c])?;
    }
    let len = b * n * c;
    let wg = 256;
    rec.dispatch(
        Dispatch::new(KernelId::Tokens)
            .spec(slots::tokens::WG, wg)
            .spec(slots::tokens::MODE, mode)
            .spec(slots::tokens::B, spec_u32(b, "batch")?)
            .spec(slots::tokens::NTOK, spec_u32(n, "tokens")?)
            .spec(slots::tokens::C, spec_u32(c, "channels")?)
            .bind(slots::tokens::X, &x.view)
            .bind(slots::tokens::PE, &pe.unwrap_or(x).view)
            .bind(slots::tokens::DST, &out.view)
            .groups(grid_stride_groups(len, wg), 1, 1)
            .label(format!("tokens mode {mode} {b}x{n}x{c}"))
            .cost(len as u64, 12 * len as u64),
    )
}

/// out (B, N, C) = x (B, C, spatial...) as tokens + pe (N, C), N = the spatial size.
pub fn grid_to_tokens(rec: &mut Recorder, x: &Tensor, pe: &Tensor, out: &Tensor) -> Result<()> {
    let [b, c, ..] = x.shape[..] else {
        return Err(invalid!("grid_to_tokens: `{}` must be (B, C, ...), found {:?}", x.label(), x.shape));
    };
    let n = x.shape[2..].iter().product();
    out.expect_shape(&[b, n, c])?;
    dispatch(rec, 0, (b, n, c), x, Some(pe), out)
}

/// out (B, N, C) = x (B, N, C) + pe (N, C).
pub fn add_position(rec: &mut Recorder, x: &Tensor, pe: &Tensor, out: &Tensor) -> Result<()> {
    let [b, n, c] = x.shape[..] else {
        return Err(invalid!("add_position: `{}` must be (B, N, C), found {:?}", x.label(), x.shape));
    };
    out.expect_shape(&x.shape)?;
    dispatch(rec, 1, (b, n, c), x, Some(pe), out)
}

/// out (B, C, spatial...) = tokens x (B, N, C) put back on the grid.
pub fn tokens_to_grid(rec: &mut Recorder, x: &Tensor, out: &Tensor) -> Result<()> {
    let [b, n, c] = x.shape[..] else {
        return Err(invalid!("tokens_to_grid: `{}` must be (B, N, C), found {:?}", x.label(), x.shape));
    };
    if out.shape.len() < 3 || out.shape[0] != b || out.shape[1] != c || out.shape[2..].iter().product::<usize>() != n {
        return Err(invalid!("tokens_to_grid: `{}` {:?} does not hold {b} x {c} x {n}", out.label(), out.shape));
    }
    dispatch(rec, 2, (b, n, c), x, None, out)
}
