//! Dense 3D convolution with PyTorch semantics (`glsl/conv/conv3d_direct.comp`):
//! kernel 1 or 3, stride 1 or 2, zero padding, optional bias, any channel counts, batch >= 1.

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// Geometry of one convolution.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv3d {
    pub kernel: usize,
    pub stride: usize,
    pub pad: usize,
}

impl Conv3d {
    /// Output extent along one axis.
    pub fn out_size(&self, n: usize) -> usize {
        (n + 2 * self.pad - self.kernel) / self.stride + 1
    }
}

/// out = conv3d(x, weight) + bias; shapes: x (B, Cin, D, H, W), weight (Cout, Cin, k, k, k).
pub fn conv3d(
    rec: &mut Recorder,
    p: Conv3d,
    x: &Tensor,
    weight: &Tensor,
    bias: Option<&Tensor>,
    out: &Tensor,
) -> Result<()> {
    let [b, cin, d, h, w] = x.shape[..] else {
        return Err(invalid!("conv3d: `{}` must be (B, C, D, H, W), found {:?}", x.label(), x.shape));
    };
    let cout = weight.shape.first().copied().unwrap_or(0);
    let k = p.kernel;
    weight.expect_shape(&[cout, cin, k, k, k])?;
    if cout == 0 || k == 0 || p.stride == 0 || d + 2 * p.pad < k || h + 2 * p.pad < k || w + 2 * p.pad < k {
        return Err(invalid!("conv3d: invalid geometry {p:?} for `{}` {:?}", x.label(), x.shape));
    }
    let (od, oh, ow) = (p.out_size(d), p.out_size(h), p.out_size(w));
    out.expect_shape(&[b, cout, od, oh, ow])?;
    x.expect_f32_len(x.len())?;
    weight.expect_f32_len(weight.len())?;
    out.expect_f32_len(out.len())?;
    if let Some(bias) = bias {
        bias.expect_shape(&[cout])?;
    }
    let (wg, cot) = (64u32, 4u32);
    let osize = od * oh * ow;
    let flops = 2 * (b * cout * osize * cin * k * k * k) as u64;
    let bytes = 4 * (x.len() + weight.len() + out.len()) as u64;
    let u = |v: usize, what: &str| spec_u32(v, what);
    rec.dispatch(
        Dispatch::new(KernelId::Conv3dDirect)
            .spec(slots::conv3d_direct::LOCAL_SIZE_X, wg)
            .spec(slots::conv3d_direct::CIN, u(cin, "C_in")?)
            .spec(slots::conv3d_direct::COUT, u(cout, "C_out")?)
            .spec(slots::conv3d_direct::D, u(d, "D")?)
            .spec(slots::conv3d_direct::H, u(h, "H")?)
            .spec(slots::conv3d_direct::W, u(w, "W")?)
            .spec(slots::conv3d_direct::OD, u(od, "OD")?)
            .spec(slots::conv3d_direct::OH, u(oh, "OH")?)
            .spec(slots::conv3d_direct::OW, u(ow, "OW")?)
            .spec(slots::conv3d_direct::KS, u(k, "kernel")?)
            .spec(slots::conv3d_direct::STRIDE, u(p.stride, "stride")?)
            .spec(slots::conv3d_direct::PAD, u(p.pad, "pad")?)
            .spec(slots::conv3d_direct::COT, cot)
            .spec(slots::conv3d_direct::HAS_BIAS, u32::from(bias.is_some()))
            .bind(slots::conv3d_direct::X, &x.view)
            .bind(slots::conv3d_direct::WEIGHT, &weight.view)
            .bind(slots::conv3d_direct::BIAS, bias.map_or(&x.view, |t| &t.view))
            .bind(slots::conv3d_direct::DST, &out.view)
            .groups(
                u(div_up(osize, wg as usize), "output groups")?,
                u(div_up(cout, cot as usize), "channel groups")?,
                u(b, "batch")?,
            )
            .label(format!("conv3d k{k}s{} {cin}->{cout} {d}x{h}x{w}", p.stride))
            .cost(flops, bytes),
    )
}
