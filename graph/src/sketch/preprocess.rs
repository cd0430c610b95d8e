//! Sketch preprocessing exactly as the official code (docs/spec-notes.md section 11):
//! `png_fill_color` (only RGBA is composited onto white, with PIL's DIV255 rounding; gray+alpha
//! and palette images lose their transparency, as PIL's convert("RGB") drops it), the short
//! side to 224 with PIL's antialiased bicubic, a centre crop with Python's round-half-even
//! offsets, then ToTensor + CLIP Normalize in f32.

use std::path::Path;

use super::error::SketchError;
use super::resample::resize_bicubic;

/// Side of the ViT input.
pub const SIZE: usize = 224;
/// CLIP normalisation (OPENAI_CLIP_MEAN / STD), with the official digits (rounded to f32 as
/// torch rounds them).
pub const MEAN: [f32; 3] = [0.481_454_66, 0.457_827_5, 0.408_210_73];
#[allow(clippy::excessive_precision)]
pub const STD: [f32; 3] = [0.268_629_54, 0.261_302_58, 0.275_777_11];

/// A decoded sketch: RGB u8 channels-last, after the white composite.
pub struct SketchImage {
    pub width: usize,
    pub height: usize,
    pub rgb: Vec<u8>,
    /// What was done to the image that a user may not expect (one line each).
    pub warnings: Vec<String>,
}

/// PIL's paste-with-mask onto white: round((s a + 255 (255 - a)) / 255) via DIV255.
fn over_white(s: u8, a: u8) -> u8 {
    let x = u32::from(s) * u32::from(a) + 255 * (255 - u32::from(a)) + 128;
    (((x >> 8) + x) >> 8) as u8
}

/// PNG colour type from the IHDR chunk (0 gray, 2 RGB, 3 palette, 4 gray+alpha, 6 RGBA).
fn png_color_type(bytes: &[u8]) -> Option<u8> {
    (bytes.len() > 25 && bytes.starts_with(b"\x89PNG\r\n\x1a\n") && &bytes[12..16] == b"IHDR").then(|| bytes[25])
}

/// Largest sketch file read.
pub const MAX_FILE_BYTES: u64 = 256 << 20;
/// Longest image side accepted (the official sketches are 224).
pub const MAX_SIDE: u32 = 8192;
/// Most pixels accepted (checked from the header, before anything is decoded).
pub const MAX_PIXELS: u64 = 1 << 24;
/// Largest ratio of the long side to the short one: the short side is scaled to 224, so this
/// bounds the resized image (at most 224 x 3584).
pub const MAX_ASPECT: u32 = 16;

/// Reads a PNG or JPEG sketch and applies `png_fill_color` + convert("RGB").
pub fn load(path: &Path) -> Result<SketchImage, SketchError> {
    let bytes = lasvk_engine::files::read_limited(path, MAX_FILE_BYTES)
        .map_err(|error| SketchError::Read { name: path.display().to_string(), error })?;
    decode(&bytes, &path.display().to_string())
}

/// Whether a JPEG stream ends: an end-of-image marker after its last scan header (neither
/// marker can occur inside entropy-coded data, where 0xFF is always followed by 0x00 or a
/// restart marker). The decoder fills a cut-off image with grey instead of failing.
fn jpeg_complete(bytes: &[u8]) -> bool {
    let last_scan = bytes.windows(2).rposition(|w| w == [0xFF, 0xDA]);
    last_scan.is_some_and(|at| bytes[at..].windows(2).any(|w| w == [0xFF, 0xD9]))
}

/// `load` from bytes; `name` is used in messages. The size is checked from the header before
/// any pixel is decoded, and the decoder's own allocations are limited too.
pub fn decode(bytes: &[u8], name: &str) -> Result<SketchImage, SketchError> {
    let unreadable = |error| SketchError::Unreadable { name: name.to_string(), error };
    let read = |error| SketchError::Read { name: name.to_string(), error };
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(read)?;
    let format = reader.format();
    let (w, h) = reader.into_dimensions().map_err(unreadable)?;
    let (name, width, height) = (name.to_string(), w as usize, h as usize);
    if w == 0 || h == 0 {
        return Err(SketchError::Empty { name, size: None });
    }
    if w > MAX_SIDE || h > MAX_SIDE || u64::from(w) * u64::from(h) > MAX_PIXELS {
        return Err(SketchError::TooLarge { name, width, height });
    }
    if w.max(h) / w.min(h) > MAX_ASPECT {
        return Err(SketchError::Aspect { name, width, height });
    }
    if format == Some(image::ImageFormat::Jpeg) && !jpeg_complete(bytes) {
        return Err(SketchError::TruncatedJpeg { name });
    }
    let mut reader = image::ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(read)?;
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    // RGBA16 at the largest size, with room for the decoder's buffers.
    limits.max_alloc = Some(MAX_PIXELS * 8 * 2);
    reader.limits(limits);
    let img = reader.decode().map_err(unreadable)?;
    let (width, height) = (img.width() as usize, img.height() as usize);
    let mut warnings = Vec::new();
    let color = png_color_type(bytes);
    let sixteen = matches!(
        img.color(),
        image::ColorType::L16 | image::ColorType::La16 | image::ColorType::Rgb16 | image::ColorType::Rgba16
    );
    if sixteen {
        warnings.push(format!("{name}: 16 bits per channel, reduced to 8 (PIL may round differently)"));
    }
    let rgba = img.to_rgba8();
    let rgb: Vec<u8> = match color {
        Some(6) => rgba.pixels().flat_map(|p| [0, 1, 2].map(|c| over_white(p[c], p[3]))).collect(),
        Some(4) | Some(3) => {
            if rgba.pixels().any(|p| p[3] != 255) {
                let kind = if color == Some(4) { "a gray+alpha" } else { "a palette" };
                warnings.push(format!(
                    "{name}: {kind} PNG: like the official code, its transparency is dropped, not composited \
                     onto white (transparent pixels keep their colour, often black); save it as RGBA or RGB"
                ));
            }
            rgba.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect()
        }
        _ => rgba.pixels().flat_map(|p| [p[0], p[1], p[2]]).collect(),
    };
    Ok(SketchImage { width, height, rgb, warnings })
}

/// The layout of a sketch's pixels in memory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PixelFormat {
    /// 4 bytes a pixel, straight (not premultiplied) alpha: composited onto white as an RGBA PNG.
    Rgba8,
    /// 3 bytes a pixel.
    Rgb8,
    /// 1 byte a pixel, replicated to RGB as PIL's convert("RGB") does.
    Gray8,
}

impl PixelFormat {
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            PixelFormat::Rgba8 => 4,
            PixelFormat::Rgb8 => 3,
            PixelFormat::Gray8 => 1,
        }
    }
}

/// A sketch from pixels in memory (`height` rows, `stride` bytes apart), made into what
/// `decode` gives for a PNG of the same pixels and colour type; `name` is used in messages.
pub fn from_pixels(
    pixels: &[u8],
    width: usize,
    height: usize,
    stride: usize,
    format: PixelFormat,
    name: &str,
) -> Result<SketchImage, SketchError> {
    let (bpp, name) = (format.bytes_per_pixel(), name.to_string());
    if width == 0 || height == 0 {
        return Err(SketchError::Empty { name, size: Some((width, height)) });
    }
    let row = width.checked_mul(bpp).ok_or_else(|| SketchError::Width { name: name.clone(), width })?;
    if stride < row {
        return Err(SketchError::Stride { name, stride, pixel_bytes: bpp, row });
    }
    let needed = stride.checked_mul(height - 1).and_then(|n| n.checked_add(row));
    if needed.is_none_or(|n| pixels.len() < n) {
        return Err(SketchError::ShortPixels { name, bytes: pixels.len(), height, stride });
    }
    let mut rgb = Vec::with_capacity(width * height * 3);
    for y in 0..height {
        let line = &pixels[y * stride..y * stride + row];
        match format {
            PixelFormat::Rgba8 => {
                rgb.extend(line.chunks_exact(4).flat_map(|p| [0, 1, 2].map(|c| over_white(p[c], p[3]))))
            }
            PixelFormat::Rgb8 => rgb.extend_from_slice(line),
            PixelFormat::Gray8 => rgb.extend(line.iter().flat_map(|&g| [g, g, g])),
        }
    }
    Ok(SketchImage { width, height, rgb, warnings: Vec::new() })
}

/// Round half to even, as Python's round().
fn round_half_even(v: f64) -> i64 {
    v.round_ties_even() as i64
}

/// torchvision Resize(224) (short side to 224, long side truncated; identity at that size)
/// and CenterCrop(224): the 224 x 224 RGB u8 input of the ViT, channels-last.
pub fn resize_and_crop(img: &SketchImage) -> Vec<u8> {
    let (w, h) = (img.width, img.height);
    let (nw, nh) = if w <= h {
        (SIZE, (SIZE as f64 * h as f64 / w as f64) as usize)
    } else {
        ((SIZE as f64 * w as f64 / h as f64) as usize, SIZE)
    };
    let resized = if (nw, nh) == (w, h) { img.rgb.clone() } else { resize_bicubic(&img.rgb, w, h, 3, nw, nh) };
    let top = round_half_even((nh as f64 - SIZE as f64) / 2.0) as usize;
    let left = round_half_even((nw as f64 - SIZE as f64) / 2.0) as usize;
    let mut out = Vec::with_capacity(SIZE * SIZE * 3);
    for y in top..top + SIZE {
        out.extend_from_slice(&resized[(y * nw + left) * 3..(y * nw + left + SIZE) * 3]);
    }
    out
}

/// ToTensor + Normalize in f32, as torch computes it: (u8 / 255 - mean) / std, CHW.
pub fn normalize(rgb224: &[u8]) -> Vec<f32> {
    let mut out = vec![0f32; 3 * SIZE * SIZE];
    for (i, px) in rgb224.chunks_exact(3).enumerate() {
        for c in 0..3 {
            out[c * SIZE * SIZE + i] = (f32::from(px[c]) / 255.0 - MEAN[c]) / STD[c];
        }
    }
    out
}

/// The whole preprocessing: the ViT input (3, 224, 224) and the warnings.
pub fn preprocess(path: &Path) -> Result<(Vec<f32>, Vec<String>), SketchError> {
    let img = load(path)?;
    Ok((normalize(&resize_and_crop(&img)), img.warnings))
}
