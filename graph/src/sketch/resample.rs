//! Pillow's antialiased bicubic resize, bit for bit (`Resample.c`, the same in Pillow 8.3 and
//! 13.0; docs/spec-notes.md section 11): per output pixel a Keys cubic (a = -0.5) widened by
//! the downscale factor, weights normalised then rounded to 22-bit fixed point, each pass
//! rounded and clipped to u8. Horizontal pass first, unless the vertical reduction is more
//! than twice the horizontal one (Pillow 13).
//!
//! Ported, not the `image` crate's CatmullRom resize: that runs the vertical pass first into
//! an unclamped f32 buffer and differs from Pillow by up to 26 levels on binary sketches, where
//! the official preprocessing is Pillow's (docs/spec-notes.md section 11).

const PRECISION_BITS: u32 = 22;

fn bicubic(x: f64) -> f64 {
    const A: f64 = -0.5;
    let x = x.abs();
    if x < 1.0 {
        ((A + 2.0) * x - (A + 3.0)) * x * x + 1.0
    } else if x < 2.0 {
        (((x - 5.0) * x + 8.0) * x - 4.0) * A
    } else {
        0.0
    }
}

/// Per output index: the first input index and the fixed-point weights.
fn coefficients(in_size: usize, out_size: usize) -> Vec<(usize, Vec<i32>)> {
    let scale = in_size as f64 / out_size as f64;
    let filter_scale = scale.max(1.0);
    let support = 2.0 * filter_scale;
    (0..out_size)
        .map(|xx| {
            let center = (xx as f64 + 0.5) * scale;
            // C's (int) cast truncates toward zero; both bounds are clamped into range.
            let xmin = ((center - support + 0.5) as i64).max(0) as usize;
            let xmax = ((center + support + 0.5) as i64).min(in_size as i64) as usize;
            let w: Vec<f64> = (xmin..xmax).map(|x| bicubic((x as f64 - center + 0.5) * (1.0 / filter_scale))).collect();
            let total: f64 = w.iter().sum();
            let fixed = w
                .iter()
                .map(|&v| {
                    let v = if total != 0.0 { v / total } else { v };
                    let scaled = v * f64::from(1u32 << PRECISION_BITS);
                    (if v < 0.0 { scaled - 0.5 } else { scaled + 0.5 }) as i32
                })
                .collect();
            (xmin, fixed)
        })
        .collect()
}

fn clip8(v: i32) -> u8 {
    if v >= (1 << PRECISION_BITS) << 8 {
        255
    } else if v <= 0 {
        0
    } else {
        (v >> PRECISION_BITS) as u8
    }
}

/// One pass along an axis of a channels-last u8 image (w x h x c): `horizontal` resizes
/// the width to `out`, otherwise the height.
fn pass(src: &[u8], w: usize, h: usize, c: usize, out: usize, horizontal: bool) -> Vec<u8> {
    let (len, other) = if horizontal { (w, h) } else { (h, w) };
    let coeffs = coefficients(len, out);
    let (ow, oh) = if horizontal { (out, h) } else { (w, out) };
    let mut dst = vec![0u8; ow * oh * c];
    for o in 0..other {
        for (xx, (xmin, k)) in coeffs.iter().enumerate() {
            for ch in 0..c {
                let mut ss: i32 = 1 << (PRECISION_BITS - 1);
                for (i, &kv) in k.iter().enumerate() {
                    let (x, y) = if horizontal { (xmin + i, o) } else { (o, xmin + i) };
                    ss = ss.wrapping_add(i32::from(src[(y * w + x) * c + ch]).wrapping_mul(kv));
                }
                let (x, y) = if horizontal { (xx, o) } else { (o, xx) };
                dst[(y * ow + x) * c + ch] = clip8(ss);
            }
        }
    }
    dst
}

/// `Image.resize((out_w, out_h), BICUBIC)` of a channels-last u8 image with `c` channels.
pub fn resize_bicubic(src: &[u8], w: usize, h: usize, c: usize, out_w: usize, out_h: usize) -> Vec<u8> {
    assert_eq!(src.len(), w * h * c, "resize_bicubic: {w}x{h}x{c} image has {} bytes", src.len());
    let need_h = out_w != w;
    let need_v = out_h != h;
    let vertical_first = h.saturating_sub(out_h) > 2 * w.saturating_sub(out_w);
    match (need_h, need_v) {
        (false, false) => src.to_vec(),
        (true, false) => pass(src, w, h, c, out_w, true),
        (false, true) => pass(src, w, h, c, out_h, false),
        (true, true) if vertical_first => {
            let tmp = pass(src, w, h, c, out_h, false);
            pass(&tmp, w, out_h, c, out_w, true)
        }
        (true, true) => {
            let tmp = pass(src, w, h, c, out_w, true);
            pass(&tmp, out_w, h, c, out_h, false)
        }
    }
}
