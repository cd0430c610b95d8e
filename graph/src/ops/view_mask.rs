//! The sketch model's view mask (`glsl/attention/view_mask.comp`): which ViT patches each voxel
//! of the grid may attend to under the sketch's camera projection.

use lasvk_engine::kernels::slots;
use lasvk_engine::ops::{div_up, spec_u32};
use lasvk_engine::{DType, Dispatch, KernelId, Recorder, Result, Tensor};

use super::invalid;

/// Kernel sizes at or below this can leave a voxel with no visible patch (a NaN row in the
/// official code); the largest distance from a projected voxel to its nearest patch centre is
/// 13 sqrt(2) / 28 = 0.6566 (docs/spec-notes.md section 13).
pub const MIN_KERNEL_SIZE: f32 = 0.657;

/// The view mask of an R^3 grid for each sample's 3x4 projection (B, 3, 4): out (B, R^3, 8)
/// u32 bits over the 256 ViT patches, set = blocked. Kernel sizes <= 0.657 are refused (they
/// can block every patch of a voxel, which the official code turns into NaN).
pub fn view_mask(rec: &mut Recorder, projection: &Tensor, r: usize, kernel_size: f32, out: &Tensor) -> Result<()> {
    if kernel_size.is_nan() || kernel_size <= MIN_KERNEL_SIZE {
        return Err(invalid!(
            "view mask: kernel size {kernel_size} must exceed {MIN_KERNEL_SIZE}: smaller kernels can leave a voxel with no visible patch"
        ));
    }
    let [b, 3, 4] = projection.shape[..] else {
        return Err(invalid!("view mask: `{}` must be (B, 3, 4), found {:?}", projection.label(), projection.shape));
    };
    projection.expect_f32_len(b * 12)?;
    out.expect_shape(&[b, r * r * r, 8])?;
    if out.dtype != DType::U32 || r == 0 {
        return Err(invalid!("view mask: `{}` must be u32 bits for a non-empty grid", out.label()));
    }
    let threshold = (f64::from(kernel_size) - 1e-6) as f32;
    let wg = 64u32;
    rec.dispatch(
        Dispatch::new(KernelId::ViewMask)
            .spec(slots::view_mask::LOCAL_SIZE_X, wg)
            .spec(slots::view_mask::B, spec_u32(b, "batch")?)
            .spec(slots::view_mask::R, spec_u32(r, "grid")?)
            .spec(slots::view_mask::THRESHOLD, threshold.to_bits())
            .bind(slots::view_mask::PROJ, &projection.view)
            .bind(slots::view_mask::DST, &out.view)
            .groups(spec_u32(div_up(out.len(), wg as usize), "groups")?, 1, 1)
            .label(format!("view_mask r={r} k={kernel_size} b={b}"))
            .cost(8 * 32 * out.len() as u64, 4 * (out.len() + 12 * b) as u64),
    )
}
