//! Sinusoidal embeddings: the learned time embedding of the log-SNR
//! (`glsl/embedding/time_embedding.comp`) and the fixed position encodings of the
//! cross-attention (`position_encoding.comp`).

use crate::error::{invalid, Result};
use crate::kernels::{slots, KernelId};
use crate::memory::Tensor;
use crate::ops::{div_up, spec_u32};
use crate::record::{Dispatch, Recorder};

/// out (B, 2H + 1) = [s, sin(2 pi s w), cos(2 pi s w)] for s = log_snr (B), w = weights (H).
pub fn time_embedding(rec: &mut Recorder, log_snr: &Tensor, weights: &Tensor, out: &Tensor) -> Result<()> {
    let [b] = log_snr.shape[..] else {
        return Err(invalid!("time_embedding: `{}` must be (B), found {:?}", log_snr.label(), log_snr.shape));
    };
    let [half] = weights.shape[..] else {
        return Err(invalid!("time_embedding: `{}` must be (H), found {:?}", weights.label(), weights.shape));
    };
    if b == 0 || half == 0 {
        return Err(invalid!("time_embedding: empty shape B={b} H={half}"));
    }
    out.expect_shape(&[b, 2 * half + 1])?;
    let wg = 64u32;
    rec.dispatch(
        Dispatch::new(KernelId::TimeEmbedding)
            .spec(slots::time_embedding::LOCAL_SIZE_X, wg)
            .spec(slots::time_embedding::B, spec_u32(b, "batch")?)
            .spec(slots::time_embedding::HALF, spec_u32(half, "frequencies")?)
            .bind(slots::time_embedding::LOG_SNR, &log_snr.view)
            .bind(slots::time_embedding::FREQ, &weights.view)
            .bind(slots::time_embedding::DST, &out.view)
            .groups(spec_u32(div_up(out.len(), wg as usize), "groups")?, 1, 1)
            .label(format!("time_embedding {b}x{}", 2 * half + 1))
            .cost(30 * out.len() as u64, 4 * (b + half + out.len()) as u64),
    )
}

/// out (LEN, C) = the official sinusoidal encoding (sin on even channels, cos on odd).
pub fn position_encoding(rec: &mut Recorder, out: &Tensor) -> Result<()> {
    let [len, c] = out.shape[..] else {
        return Err(invalid!("position_encoding: `{}` must be (LEN, C), found {:?}", out.label(), out.shape));
    };
    if len == 0 || c == 0 || c % 2 != 0 {
        return Err(invalid!("position_encoding: `{}` needs an even, non-zero channel count, found {c}", out.label()));
    }
    let wg = 64u32;
    let neg_log_over_c = (-(10000f64.ln()) / c as f64) as f32;
    rec.dispatch(
        Dispatch::new(KernelId::PositionEncoding)
            .spec(slots::position_encoding::LOCAL_SIZE_X, wg)
            .spec(slots::position_encoding::LEN, spec_u32(len, "length")?)
            .spec(slots::position_encoding::C, spec_u32(c, "channels")?)
            .spec(slots::position_encoding::NEG_LOG_BASE_OVER_C, neg_log_over_c.to_bits())
            .bind(slots::position_encoding::DST, &out.view)
            .groups(spec_u32(div_up(len * c, wg as usize), "groups")?, 1, 1)
            .label(format!("position_encoding {len}x{c}"))
            .cost(40 * (len * c) as u64, 4 * (len * c) as u64),
    )
}
