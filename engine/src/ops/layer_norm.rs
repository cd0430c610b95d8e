//! LayerNorm over the last axis (`glsl/norm/layer_norm.comp`): the ViT's norm_pre, per-block
//! norms and final norm.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::spec_u32;
use crate::record::{Dispatch, Recorder};

/// out = LayerNorm(x) * gamma + beta over the last axis of x (..., C); gamma, beta (C).
pub fn layer_norm(rec: &mut Recorder, eps: f32, x: &Tensor, gamma: &Tensor, beta: &Tensor, out: &Tensor) -> Result<()> {
    let Some(&c) = x.shape.last() else {
        return Err(invalid!("layer_norm: `{}` has no axes", x.label()));
    };
    let rows = x.len() / c.max(1);
    if c == 0 || rows == 0 {
        return Err(invalid!("layer_norm: `{}` {:?} is empty", x.label(), x.shape));
    }
    out.expect_shape(&x.shape)?;
    gamma.expect_shape(&[c])?;
    beta.expect_shape(&[c])?;
    for t in [x, gamma, beta, out] {
        t.expect_f32_len(t.len())?;
    }
    let n = x.len() as u64;
    rec.dispatch(
        Dispatch::new(KernelId::LayerNorm)
            .spec(slots::layer_norm::WG, 64)
            .spec(slots::layer_norm::C, spec_u32(c, "channels")?)
            .spec(slots::layer_norm::EPS, eps.to_bits())
            .bind(slots::layer_norm::X, &x.view)
            .bind(slots::layer_norm::GAMMA, &gamma.view)
            .bind(slots::layer_norm::BETA, &beta.view)
            .bind(slots::layer_norm::DST, &out.view)
            .groups(spec_u32(rows, "rows")?, 1, 1)
            .label(format!("layer_norm {rows}x{c}"))
            .cost(8 * n, 12 * n),
    )
}
