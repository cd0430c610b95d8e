//! nn.Linear with optional SiLU on its input and output (`glsl/linear/linear.comp`): the time
//! and text embedding MLPs, the ResnetBlock `time_mlp` / `text_mlp`, and the cross-attention
//! projections. Weights in PyTorch layout (OUT, IN).

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// Activations around one Linear.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Linear {
    /// y = W * SiLU(x) + b (the `nn.Sequential(SiLU(), Linear)` of the ResnetBlock MLPs).
    pub silu_in: bool,
    /// y = SiLU(W * x + b).
    pub silu_out: bool,
}

/// y (M, OUT) = act(act(x) (M, IN) * weight^T + bias), weight (OUT, IN), bias (OUT).
pub fn linear(
    rec: &mut Recorder,
    p: Linear,
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    y: &Tensor,
) -> Result<()> {
    let [m, fin] = x.shape[..] else {
        return Err(invalid!("linear: `{}` must be (M, IN), found {:?}", x.label(), x.shape));
    };
    let fout = weight.shape.first().copied().unwrap_or(0);
    weight.expect_shape(&[fout, fin])?;
    y.expect_shape(&[m, fout])?;
    if m == 0 || fin == 0 || fout == 0 {
        return Err(invalid!("linear: empty shape M={m} IN={fin} OUT={fout}"));
    }
    if let Some(b) = bias {
        b.expect_shape(&[fout])?;
    }
    for t in [x, weight, y] {
        t.expect_f32_len(t.len())?;
    }
    let (wg, rm) = (64u32, 4u32);
    let u = |v: usize, what: &str| spec_u32(v, what);
    rec.dispatch(
        Dispatch::new(KernelId::Linear)
            .spec(slots::linear::LOCAL_SIZE_X, wg)
            .spec(slots::linear::M, u(m, "M")?)
            .spec(slots::linear::IN, u(fin, "IN")?)
            .spec(slots::linear::OUT, u(fout, "OUT")?)
            .spec(slots::linear::SILU_IN, u32::from(p.silu_in))
            .spec(slots::linear::SILU_OUT, u32::from(p.silu_out))
            .spec(slots::linear::HAS_BIAS, u32::from(bias.is_some()))
            .spec(slots::linear::RM, rm)
            .bind(slots::linear::X, &x.view)
            .bind(slots::linear::WEIGHT, &weight.view)
            .bind(slots::linear::BIAS, bias.map_or(&weight.view, |t| &t.view))
            .bind(slots::linear::DST, &y.view)
            .groups(u(div_up(fout, wg as usize), "OUT groups")?, u(div_up(m, rm as usize), "row groups")?, 1)
            .label(format!(
                "linear {}{m}x{fin}->{fout}{}",
                if p.silu_in { "silu+" } else { "" },
                if p.silu_out { "+silu" } else { "" }
            ))
            .cost(2 * (m * fin * fout) as u64, 4 * (m * fin + fin * fout + m * fout) as u64),
    )
}
