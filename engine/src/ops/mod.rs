//! One module per generic op: parameter checks, variant choice, spec constants, workgroup
//! counts. Model-specific units (the diffusion step, the official self-attention block, the
//! sketch view mask, the mesh preview) live in `lasvk-graph` and record through the same
//! public API: [`crate::Recorder`], [`crate::Dispatch`], [`crate::KernelId`] with
//! [`crate::kernels::slots`], and the helpers below.

pub mod attention;
pub mod conv3d;
pub mod conv3d_tune;
pub mod conv3d_winograd;
pub mod conv3d_winograd_gemm;
pub mod elementwise;
pub mod embedding;
pub mod gemm;
pub mod group_norm;
pub mod layer_norm;
pub mod linear;
pub mod patch_embed;
pub mod peak;
pub mod scan;
pub mod sparse_conv;
pub mod sparse_norm;
pub mod tokens;

/// Ceiling division (workgroup counts).
pub fn div_up(a: usize, b: usize) -> usize {
    a.div_ceil(b)
}

/// Groups for a grid-stride loop of `n` items in workgroups of `wg`, capped at the 65535
/// guaranteed minimum of `maxComputeWorkGroupCount`: the kernel loops over the rest.
pub fn grid_stride_groups(n: usize, wg: u32) -> u32 {
    div_up(n.max(1), wg as usize).min(65535) as u32
}

/// A spec-constant value that must fit in 32 bits; the error names `what` and the value.
pub fn spec_u32(v: usize, what: &str) -> crate::Result<u32> {
    u32::try_from(v).map_err(|_| crate::error::invalid!("{what} = {v} does not fit in 32 bits"))
}
