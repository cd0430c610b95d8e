//! nn.Linear with optional SiLU on its input and output (`glsl/linear/linear.comp`): the time
//! and text embedding MLPs, the ResnetBlock `time_mlp` / `text_mlp`, and the cross-attention
//! projections. Weights in PyTorch layout (OUT, IN). `linear_subgroup.comp` where the device
//! has subgroup shuffles, `linear.comp` (no subgroup operations) elsewhere.

use crate::device::DeviceInfo;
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

/// Which kernel runs a Linear.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LinearKernel {
    /// `linear.comp`: no subgroup operations (any device).
    Portable,
    /// `linear_subgroup.comp`: shuffles of x, vec4 weights through texel buffers.
    Subgroup,
}

impl LinearKernel {
    /// The subgroup kernel wherever the device has shuffles in subgroups of at most 64 lanes.
    pub fn for_device(info: &DeviceInfo) -> Self {
        if info.has_shuffle_kernels() {
            LinearKernel::Subgroup
        } else {
            LinearKernel::Portable
        }
    }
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
    let kernel = LinearKernel::for_device(rec.context().info());
    linear_with(rec, kernel, p, x, weight, bias, y)
}

/// [`linear`] with a chosen kernel.
pub fn linear_with(
    rec: &mut Recorder,
    kernel: LinearKernel,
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
    let u = |v: usize, what: &str| spec_u32(v, what);
    let label = format!(
        "linear {}{m}x{fin}->{fout}{}",
        if p.silu_in { "silu+" } else { "" },
        if p.silu_out { "+silu" } else { "" }
    );
    let cost = (2 * (m * fin * fout) as u64, 4 * (m * fin + fin * fout + m * fout) as u64);
    let info = rec.context().info();
    let sg = info.subgroup_size;
    if kernel == LinearKernel::Subgroup && !info.has_shuffle_kernels() {
        return Err(invalid!("linear: linear_subgroup needs subgroup shuffles in subgroups of at most 64 lanes"));
    }
    // Spec constants and bindings both kernels have (same names in each file).
    macro_rules! shared {
        ($dispatch:expr, $s:ident, $rm:expr) => {{
            use slots::$s as s;
            $dispatch
                .spec(s::M, u(m, "M")?)
                .spec(s::IN, u(fin, "IN")?)
                .spec(s::OUT, u(fout, "OUT")?)
                .spec(s::SILU_IN, u32::from(p.silu_in))
                .spec(s::SILU_OUT, u32::from(p.silu_out))
                .spec(s::HAS_BIAS, u32::from(bias.is_some()))
                .spec(s::RM, $rm)
                .bind(s::BIAS, bias.map_or(&weight.view, |t| &t.view))
                .bind(s::DST, &y.view)
        }};
    }
    let dispatch = if kernel == LinearKernel::Subgroup {
        // linear_subgroup: RM rows x SG * OPL outputs a subgroup (fewer for small M / OUT).
        use slots::linear_subgroup as s;
        let rm = (m.next_power_of_two() as u32).min(8);
        let opl = if fout >= 4 * sg as usize { 4 } else { 1 };
        let wg = sg * (div_up(fout, (sg * opl) as usize) as u32).min(8);
        let w_vec4 = fin.is_multiple_of(sg as usize) && fin.is_multiple_of(4) && weight.view.offset.is_multiple_of(16);
        shared!(Dispatch::new(KernelId::LinearSubgroup), linear_subgroup, rm)
            .spec(s::WG, wg)
            .spec(s::SG, sg)
            .spec(s::OPL, opl)
            .spec(s::W_VEC4, u32::from(w_vec4))
            .bind(s::X1, &x.view)
            .bind(s::W1, &weight.view)
            .bind(s::W4, &weight.view)
            .groups(u(div_up(fout, (wg * opl) as usize), "OUT groups")?, u(div_up(m, rm as usize), "row groups")?, 1)
    } else {
        use slots::linear as s;
        let (wg, rm) = (64u32, 4u32);
        shared!(Dispatch::new(KernelId::Linear), linear, rm)
            .spec(s::LOCAL_SIZE_X, wg)
            .bind(s::X, &x.view)
            .bind(s::WEIGHT, &weight.view)
            .groups(u(div_up(fout, wg as usize), "OUT groups")?, u(div_up(m, rm as usize), "row groups")?, 1)
    };
    rec.dispatch(dispatch.label(label).cost(cost.0, cost.1))
}
