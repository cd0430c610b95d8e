//! Sketch conditions through the C ABI: sketches from files or pixels in memory, one or two
//! (mix), the camera (named, free or none), and ViT handles loaded once and reused.

use std::ffi::c_char;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use lasvk_graph::ops::view_mask::MIN_KERNEL_SIZE;
use lasvk_graph::pipeline::SketchRequest;
use lasvk_graph::sketch::condition::{sketch_request_with, SketchImages, SketchInput, Split, VitSource};
use lasvk_graph::sketch::preprocess::{from_pixels, PixelFormat, SketchImage, SIZE};
use lasvk_graph::sketch::view::{SketchView, ViewError};
use lasvk_graph::vit::VitWeights;

use crate::context::{context_state, ContextState, LasvkContext};
use crate::generate::{check_validation, LasvkGenerateOptions};
use crate::handles::{self, Object};
use crate::models::{model_error, LasvkModelSource, ModelsState};
use crate::status::{check_struct, fail, guard, opt_str, out_ptr, Failure, LasvkStatus, Outcome};

/// `LasvkSketchImage.format`: 4 bytes a pixel, straight alpha (composited onto white, as an
/// RGBA PNG is).
pub const LASVK_PIXELS_RGBA8: u32 = 1;
/// `LasvkSketchImage.format`: 3 bytes a pixel.
pub const LASVK_PIXELS_RGB8: u32 = 2;
/// `LasvkSketchImage.format`: 1 byte a pixel (gray, replicated to RGB).
pub const LASVK_PIXELS_GRAY8: u32 = 3;

/// `LasvkGenerateOptions.view_kind`: the camera is the `view` string.
pub const LASVK_VIEW_NAMED: u32 = 0;
/// `LasvkGenerateOptions.view_kind`: a camera at `view_azimuth`, `view_elevation` degrees.
pub const LASVK_VIEW_FREE: u32 = 1;
/// `LasvkGenerateOptions.view_kind`: no camera (view-agnostic, unmasked attention).
pub const LASVK_VIEW_NONE: u32 = 2;

/// `LasvkGenerateOptions.mix`: one sketch.
pub const LASVK_MIX_NONE: u32 = 0;
/// `LasvkGenerateOptions.mix`: the second sketch gives the bottom half of the patch grid.
pub const LASVK_MIX_TOP_BOTTOM: u32 = 1;
/// `LasvkGenerateOptions.mix`: the second sketch gives the right half of the patch grid.
pub const LASVK_MIX_LEFT_RIGHT: u32 = 2;

/// A sketch as pixels in memory, preprocessed exactly as a PNG of the same pixels.
#[repr(C)]
pub struct LasvkSketchImage {
    /// sizeof(LasvkSketchImage).
    pub struct_size: u32,
    /// LASVK_PIXELS_RGBA8, LASVK_PIXELS_RGB8 or LASVK_PIXELS_GRAY8.
    pub format: u32,
    pub width: u32,
    pub height: u32,
    /// Bytes from the start of one row to the next (at least width x bytes per pixel).
    pub stride: u32,
    /// Reserved, must be 0.
    pub reserved: u32,
    /// `height` rows `stride` bytes apart (the last needs only width pixels); read during
    /// the call.
    pub pixels: *const u8,
}

/// Opaque ViT on the device.
#[allow(non_camel_case_types)]
pub struct LasvkVit_T {
    _private: [u8; 0],
}
/// A ViT handle (`lasvk_vit_load`).
pub type LasvkVit = *mut LasvkVit_T;

pub(crate) struct VitState {
    context: Arc<ContextState>,
    weights: VitWeights,
    name: PathBuf,
}

fn vit_of(handle: LasvkVit) -> Outcome<Arc<VitState>> {
    match handles::get(handle as u64, "vit")? {
        Object::Vit(v) => Ok(v),
        _ => unreachable!("kind checked"),
    }
}

/// Loads a ViT (a `las-vk convert-vit` file, or any layout it reads) from a path or from
/// bytes in memory onto the context, for any number of `lasvk_generate` calls
/// (`LasvkGenerateOptions.vit`); `heads` 0: the file's, else width / 80.
///
/// # Safety
/// `source` must be null or point at a LasvkModelSource whose path and data are valid for
/// the call; `out` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_vit_load(
    context: LasvkContext,
    source: *const LasvkModelSource,
    heads: u32,
    out: *mut LasvkVit,
) -> LasvkStatus {
    guard("lasvk_vit_load", || {
        let state = context_state(context)?;
        let out = out_ptr(out, "vit")?;
        // SAFETY: valid struct or null (checked).
        let src = unsafe { check_struct(source, "LasvkModelSource") }?;
        if src.reserved != 0 {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`source.reserved` must be 0");
        }
        let heads = (heads != 0).then_some(heads as usize);
        // SAFETY: strings or null (contract).
        let (path, name) = unsafe { (opt_str(src.path, "source.path")?, opt_str(src.name, "source.name")?) };
        let (weights, name) = match path {
            Some(p) => (VitWeights::open(&state.ctx, Path::new(&p), heads), PathBuf::from(p)),
            None if src.data.is_null() || src.size == 0 => {
                return fail(LasvkStatus::LasvkErrorInvalidArgument, "`source` has neither a path nor data")
            }
            None => {
                let name = PathBuf::from(name.unwrap_or_else(|| "ViT (memory)".into()));
                // SAFETY: `size` readable bytes at `data` (contract); copied by open_bytes.
                let bytes = unsafe { std::slice::from_raw_parts(src.data, src.size) };
                (VitWeights::open_bytes(&state.ctx, bytes, &name, heads), name)
            }
        };
        let weights = weights.map_err(model_error)?;
        let cfg = weights.config;
        if cfg.image_size != SIZE || cfg.tokens() != 257 {
            return fail(
                LasvkStatus::LasvkErrorModel,
                format!("{}: the ViT must see {SIZE} px as 16 x 16 patches", name.display()),
            );
        }
        check_validation(&state.ctx)?;
        let id = handles::insert(Object::Vit(Arc::new(VitState { context: state, weights, name })));
        // SAFETY: checked non-null.
        unsafe { *out = id as LasvkVit };
        Ok(())
    })
}

/// Destroys a ViT handle (generations that used it are unaffected).
///
/// # Safety
/// Any value may be passed as the handle.
#[no_mangle]
pub unsafe extern "C" fn lasvk_vit_destroy(vit: LasvkVit) -> LasvkStatus {
    guard("lasvk_vit_destroy", || {
        handles::remove(vit as u64, "vit", |_| Ok(()))?;
        Ok(())
    })
}

fn invalid<T>(message: impl Into<String>) -> Outcome<T> {
    fail(LasvkStatus::LasvkErrorInvalidArgument, message)
}

/// A sketch given as a path or as pixels, decoded here (files are read by the ViT step).
enum Sketch {
    File(PathBuf),
    Image(SketchImage),
}

impl Sketch {
    fn input(&self) -> SketchInput<'_> {
        match self {
            Sketch::File(p) => SketchInput::File(p),
            Sketch::Image(i) => SketchInput::Image(i),
        }
    }
}

/// # Safety
/// `path` must be null or a string, `image` null or a LasvkSketchImage with valid pixels.
unsafe fn sketch(path: *const c_char, image: *const LasvkSketchImage, what: &str) -> Outcome<Option<Sketch>> {
    // SAFETY: string or null (contract).
    let path = unsafe { opt_str(path, &format!("{what}_path")) }?;
    match (path, image.is_null()) {
        (None, true) => Ok(None),
        (Some(p), true) => Ok(Some(Sketch::File(p.into()))),
        (Some(_), false) => invalid(format!("give `{what}_path` or `{what}_image`, not both")),
        (None, false) => {
            let name = format!("{what}_image");
            // SAFETY: valid struct (contract), size checked.
            let img = unsafe { check_struct(image, &name) }?;
            let format = match img.format {
                LASVK_PIXELS_RGBA8 => PixelFormat::Rgba8,
                LASVK_PIXELS_RGB8 => PixelFormat::Rgb8,
                LASVK_PIXELS_GRAY8 => PixelFormat::Gray8,
                other => {
                    return invalid(format!(
                        "`{name}.format` {other} is not LASVK_PIXELS_RGBA8 (1), _RGB8 (2) or _GRAY8 (3)"
                    ))
                }
            };
            if img.reserved != 0 {
                return invalid(format!("`{name}.reserved` must be 0"));
            }
            if img.pixels.is_null() {
                return invalid(format!("`{name}.pixels` is null"));
            }
            let (w, h, stride) = (img.width as usize, img.height as usize, img.stride as usize);
            let row = w * format.bytes_per_pixel();
            // Only the bytes the layout covers are read; from_pixels checks the layout.
            let len = if w == 0 || h == 0 || stride < row { 0 } else { stride * (h - 1) + row };
            // SAFETY: the host's buffer holds the rows its layout describes (contract).
            let bytes = unsafe { std::slice::from_raw_parts(img.pixels, len) };
            let decoded = from_pixels(bytes, w, h, stride, format, &name).map_err(|e| {
                Failure(
                    LasvkStatus::LasvkErrorInvalidArgument,
                    if len == 0 { format!("{e} (width, height, stride)") } else { e.to_string() },
                )
            })?;
            Ok(Some(Sketch::Image(decoded)))
        }
    }
}

/// The camera of `o` (the CLI's `--view` rules).
///
/// # Safety
/// `o.view` must be null or a string.
unsafe fn view(o: &LasvkGenerateOptions) -> Outcome<SketchView> {
    // SAFETY: string or null (contract).
    let text = unsafe { opt_str(o.view, "view") }?;
    let parse = |e: ViewError| Failure(LasvkStatus::LasvkErrorInvalidArgument, e.to_string());
    match (o.view_kind, text) {
        (LASVK_VIEW_NAMED, Some(t)) => t.parse().map_err(parse),
        (LASVK_VIEW_NAMED, None) => invalid(
            "a sketch needs its `view` (left, side-left, front, side-right, right, 0-4, none or AZIMUTH,ELEVATION), or `view_kind` LASVK_VIEW_FREE / LASVK_VIEW_NONE",
        ),
        (LASVK_VIEW_FREE | LASVK_VIEW_NONE, Some(_)) => {
            invalid("`view` is only read with `view_kind` LASVK_VIEW_NAMED: leave it NULL")
        }
        (LASVK_VIEW_FREE, None) => SketchView::free(o.view_azimuth, o.view_elevation).map_err(parse),
        (LASVK_VIEW_NONE, None) => Ok(SketchView::None),
        (other, _) => invalid(format!(
            "`view_kind` {other} is not LASVK_VIEW_NAMED (0), LASVK_VIEW_FREE (1) or LASVK_VIEW_NONE (2)"
        )),
    }
}

/// The sketch condition `o` asks for, with the preprocessing warnings; None without a sketch.
///
/// # Safety
/// `o`'s strings, images and handles follow `lasvk_generate`'s contract.
pub(crate) unsafe fn sketch_condition(
    state: &Arc<ContextState>,
    models: &ModelsState,
    o: &LasvkGenerateOptions,
) -> Outcome<Option<(SketchRequest, Vec<String>)>> {
    // SAFETY: (block) the options' pointers follow the contract.
    let (first, second, vit_path) = unsafe {
        (
            sketch(o.sketch_path, o.sketch_image, "sketch")?,
            sketch(o.mix_path, o.mix_image, "mix")?,
            opt_str(o.vit_path, "vit_path")?,
        )
    };
    let split = match o.mix {
        LASVK_MIX_NONE => None,
        LASVK_MIX_TOP_BOTTOM => Some(Split::TopBottom),
        LASVK_MIX_LEFT_RIGHT => Some(Split::LeftRight),
        other => {
            return invalid(format!(
                "`mix` {other} is not LASVK_MIX_NONE (0), LASVK_MIX_TOP_BOTTOM (1) or LASVK_MIX_LEFT_RIGHT (2)"
            ))
        }
    };
    let Some(first) = first else {
        if second.is_some() || split.is_some() {
            return invalid("`mix` needs the first sketch too (`sketch_path` or `sketch_image`)");
        }
        if !o.view.is_null() || o.view_kind != LASVK_VIEW_NAMED || !o.vit.is_null() || vit_path.is_some() {
            return invalid(
                "`view`, `view_kind`, `vit` and `vit_path` need a sketch (`sketch_path` or `sketch_image`)",
            );
        }
        return Ok(None);
    };
    if !o.category.is_null() {
        return invalid("give `category` or a sketch, not both");
    }
    let images = match (split, &second) {
        (None, None) => SketchImages::One(first.input()),
        (Some(s), Some(b)) => SketchImages::Mix(first.input(), b.input(), s),
        (None, Some(_)) => {
            return invalid("a second sketch (`mix_path` / `mix_image`) needs `mix` TOP_BOTTOM or LEFT_RIGHT")
        }
        (Some(_), None) => return invalid("`mix` needs the second sketch: `mix_path` or `mix_image`"),
    };
    // SAFETY: as above.
    let view = unsafe { view(o) }?;
    if !models.models.occupancy.config.sketch {
        return invalid("this occupancy model is not sketch-conditioned: a sketch needs a sketch model");
    }
    let k = o.kernel_size;
    if view != SketchView::None && !(k.is_finite() && k > MIN_KERNEL_SIZE) {
        return invalid(format!(
            "`kernel_size` {k} is too small or not finite: it must exceed {MIN_KERNEL_SIZE} (at or below it a voxel can see no patch)"
        ));
    }
    let handle = if o.vit.is_null() { None } else { Some(vit_of(o.vit)?) };
    let (file_vit, bundled_source);
    let (weights, name): (&VitWeights, &Path) = match (&handle, &vit_path, models.bundled_vit) {
        (Some(_), Some(_), _) => return invalid("give `vit` or `vit_path`, not both"),
        (Some(_), None, true) | (None, Some(_), true) => {
            return invalid("the bundled sketch model comes with its own ViT: leave `vit` and `vit_path` NULL")
        }
        (Some(v), None, false) => {
            if !Arc::ptr_eq(&v.context, state) {
                return invalid("the ViT was loaded on another context");
            }
            (&v.weights, &v.name)
        }
        (None, Some(p), false) => {
            file_vit = VitSource::File(Path::new(p)).open(&state.ctx, None).map_err(model_error)?;
            (&file_vit, Path::new(p))
        }
        (None, None, true) => {
            bundled_source = lasvk_graph::bundled::sketch_vit();
            let w = match models.bundled_vit_weights.get() {
                Some(w) => w,
                None => {
                    let w = bundled_source.open(&state.ctx, None).map_err(model_error)?;
                    models.bundled_vit_weights.get_or_init(|| w)
                }
            };
            (w, bundled_source.name())
        }
        (None, None, false) => {
            return invalid("a sketch with these models needs their ViT: `vit` (lasvk_vit_load) or `vit_path`")
        }
    };
    let (request, warnings) =
        sketch_request_with(&state.ctx, &models.models, weights, name, images, view, o.kernel_size)
            .map_err(|e| Failure(LasvkStatus::LasvkErrorInvalidArgument, e.to_string()))?;
    Ok(Some((request, warnings)))
}
