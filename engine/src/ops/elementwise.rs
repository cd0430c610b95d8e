//! Elementwise add, mul (`glsl/elementwise/binary.comp`), SiLU and GELU (`unary.comp`).

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{grid_stride_groups, spec_u32};
use crate::record::{Dispatch, Recorder};

const WG: u32 = 256;

/// Two-input elementwise ops.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinaryOp {
    Add,
    Mul,
}

/// One-input elementwise ops.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnaryOp {
    Silu,
    /// GELU with the exact erf (PyTorch's default `GELU()`).
    Gelu,
}

/// out = x (op) y, all of the same shape.
pub fn binary(rec: &mut Recorder, op: BinaryOp, x: &Tensor, y: &Tensor, out: &Tensor) -> Result<()> {
    let n = x.len();
    if y.shape != x.shape || out.shape != x.shape {
        return Err(invalid!(
            "{op:?}: shapes differ: `{}` {:?}, `{}` {:?}, `{}` {:?}",
            x.label(),
            x.shape,
            y.label(),
            y.shape,
            out.label(),
            out.shape
        ));
    }
    for t in [x, y, out] {
        t.expect_f32_len(n)?;
    }
    let kernel = match op {
        BinaryOp::Add => KernelId::BinaryAdd,
        BinaryOp::Mul => KernelId::BinaryMul,
    };
    rec.dispatch(
        Dispatch::new(kernel)
            .spec(slots::binary::WG, WG)
            .spec(slots::binary::N, spec_u32(n, "element count")?)
            .bind(slots::binary::X, &x.view)
            .bind(slots::binary::Y, &y.view)
            .bind(slots::binary::DST, &out.view)
            .groups(grid_stride_groups(n, WG), 1, 1)
            .cost(n as u64, 12 * n as u64),
    )
}

/// out = f(x), same shape.
pub fn unary(rec: &mut Recorder, op: UnaryOp, x: &Tensor, out: &Tensor) -> Result<()> {
    let n = x.len();
    if out.shape != x.shape {
        return Err(invalid!("{op:?}: `{}` {:?} into `{}` {:?}", x.label(), x.shape, out.label(), out.shape));
    }
    x.expect_f32_len(n)?;
    out.expect_f32_len(n)?;
    let kernel = match op {
        UnaryOp::Silu => KernelId::UnarySilu,
        UnaryOp::Gelu => KernelId::UnaryGelu,
    };
    rec.dispatch(
        Dispatch::new(kernel)
            .spec(slots::unary::WG, WG)
            .spec(slots::unary::N, spec_u32(n, "element count")?)
            .bind(slots::unary::X, &x.view)
            .bind(slots::unary::DST, &out.view)
            .groups(grid_stride_groups(n, WG), 1, 1)
            .cost(4 * n as u64, 8 * n as u64),
    )
}
