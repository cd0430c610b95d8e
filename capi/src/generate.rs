//! Generation: the options (every `las-vk sample` option has a field or a flag here) and
//! `lasvk_generate`.

use std::ffi::{c_char, c_void, CStr};
use std::sync::atomic::Ordering;
use std::sync::Arc;

use lasvk_engine::{Context, Error};
use lasvk_graph::pipeline::{generate, Request};

use crate::context::{context_state, LasvkContext};
use crate::log::{LASVK_LOG_INFO, LASVK_LOG_WARNING};
use crate::models::{models_of, LasvkModels};
use crate::result::{publish_result, LasvkResult, LASVK_OUTPUT_HOST, LASVK_OUTPUT_VULKAN_BUFFERS};
use crate::sketch::{sketch_condition, LasvkSketchImage, LasvkVit, LASVK_MIX_NONE, LASVK_VIEW_NAMED};
use crate::status::{check_struct, fail, guard, opt_str, out_ptr, LasvkStatus, Outcome};

/// `LasvkGenerateOptions.flags`: DDIM instead of DDPM for the SDF stage (`sample --ddim`).
pub const LASVK_GENERATE_DDIM: u32 = 1;
/// `LasvkGenerateOptions.flags`: keep every connected component (`sample --keep-all`).
pub const LASVK_GENERATE_KEEP_ALL: u32 = 2;
/// `LasvkGenerateOptions.flags`: stop after the occupancy stage; the meshes are the occupied
/// voxels as cubes (`sample --stage occupancy`; no SDF model needed).
pub const LASVK_GENERATE_OCCUPANCY_ONLY: u32 = 4;
/// `LasvkGenerateOptions.flags`: leave the meshes in the grid's frame ([-1, 1]^3, the frame
/// a sketch's camera sees) instead of the unit sphere (`sample --grid-frame`).
pub const LASVK_GENERATE_GRID_FRAME: u32 = 8;

/// Called at the start of each stage (step 0) and after each step; `stage` is "occupancy",
/// "handoff", "sdf" or "mesh" (a static string). Return nonzero to cancel. May be NULL.
pub type LasvkProgressFn =
    Option<unsafe extern "C" fn(user: *mut c_void, stage: *const c_char, step: u32, total: u32) -> i32>;

/// What to generate. Start from `lasvk_generate_options_init`.
#[repr(C)]
pub struct LasvkGenerateOptions {
    /// sizeof(LasvkGenerateOptions).
    pub struct_size: u32,
    /// LASVK_OUTPUT_* bits (default LASVK_OUTPUT_HOST).
    pub outputs: u32,
    /// Category for text-conditioned models: "chair", "table", "car", "airplane", "rifle".
    pub category: *const c_char,
    /// The sketch for sketch-conditioned models, instead of `category`: a PNG or JPEG file,
    /// or pixels in memory (one of the two).
    pub sketch_path: *const c_char,
    pub sketch_image: *const LasvkSketchImage,
    /// LASVK_MIX_*: stitch a second sketch's patch features (`mix_path` or `mix_image`) into
    /// the bottom or right half of the first's (default LASVK_MIX_NONE).
    pub mix: u32,
    /// LASVK_VIEW_*: how the sketch's camera is given (default LASVK_VIEW_NAMED).
    pub view_kind: u32,
    pub mix_path: *const c_char,
    pub mix_image: *const LasvkSketchImage,
    /// LASVK_VIEW_NAMED: "left", "side-left", "front", "side-right", "right" (or "0"-"4"),
    /// "none" (view-agnostic attention) or "AZIMUTH,ELEVATION" in degrees.
    pub view: *const c_char,
    /// LASVK_VIEW_FREE: the camera's azimuth and elevation in degrees (elevation strictly
    /// between -90 and 90).
    pub view_azimuth: f64,
    pub view_elevation: f64,
    /// The ViT the sketch model was trained with, loaded once (`lasvk_vit_load`); or
    /// `vit_path`, a file read on every call; neither with the bundled sketch model.
    pub vit: LasvkVit,
    pub vit_path: *const c_char,
    pub seed: u64,
    /// Occupancy diffusion steps (default 50) and SDF diffusion steps (default 20).
    pub steps: u32,
    pub sdf_steps: u32,
    /// Shapes to generate in one batch (default 1, at most 64).
    pub count: u32,
    /// Classifier-free guidance weight (default 1: no unconditioned branch).
    pub guidance: f32,
    /// The sketch view mask's radius in ViT patches (default 4; must exceed 0.657).
    pub kernel_size: f32,
    /// LASVK_GENERATE_* bits (default 0).
    pub flags: u32,
    pub progress: LasvkProgressFn,
    pub progress_user: *mut c_void,
}

/// Fills `options` (whose struct_size the caller sets) with the defaults.
///
/// # Safety
/// `options` must be null or point at a LasvkGenerateOptions.
#[no_mangle]
pub unsafe extern "C" fn lasvk_generate_options_init(options: *mut LasvkGenerateOptions) -> LasvkStatus {
    guard("lasvk_generate_options_init", || {
        // SAFETY: valid struct or null (checked).
        unsafe { check_struct(options.cast_const(), "LasvkGenerateOptions") }?;
        let defaults = LasvkGenerateOptions {
            struct_size: size_of::<LasvkGenerateOptions>() as u32,
            outputs: LASVK_OUTPUT_HOST,
            category: std::ptr::null(),
            sketch_path: std::ptr::null(),
            sketch_image: std::ptr::null(),
            mix: LASVK_MIX_NONE,
            view_kind: LASVK_VIEW_NAMED,
            mix_path: std::ptr::null(),
            mix_image: std::ptr::null(),
            view: std::ptr::null(),
            view_azimuth: 0.0,
            view_elevation: 0.0,
            vit: std::ptr::null_mut(),
            vit_path: std::ptr::null(),
            kernel_size: 4.0,
            flags: 0,
            seed: 0,
            steps: 50,
            sdf_steps: 20,
            count: 1,
            guidance: 1.0,
            progress: None,
            progress_user: std::ptr::null_mut(),
        };
        // SAFETY: checked non-null with the right size.
        unsafe { options.write(defaults) };
        Ok(())
    })
}

fn stage_name(stage: &str) -> &'static CStr {
    match stage {
        "occupancy" => c"occupancy",
        "handoff" => c"handoff",
        "sdf" => c"sdf",
        _ => c"mesh",
    }
}

pub(crate) fn check_validation(ctx: &Context) -> Outcome {
    let messages = ctx.take_validation_messages();
    if messages.is_empty() {
        Ok(())
    } else {
        Err(Error::Validation(messages).into())
    }
}

/// Generates `options.count` shapes. Blocks until done, cancelled or failed; one generation
/// at a time per context (a second concurrent call returns LASVK_ERROR_IN_USE).
///
/// # Safety
/// `options` must be null or point at a LasvkGenerateOptions whose strings are valid for
/// the call; `out` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_generate(
    context: LasvkContext,
    models: LasvkModels,
    options: *const LasvkGenerateOptions,
    out: *mut LasvkResult,
) -> LasvkStatus {
    guard("lasvk_generate", || {
        let state = context_state(context)?;
        let models = models_of(models)?;
        if !Arc::ptr_eq(&models.context, &state) {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "the models were loaded on another context");
        }
        let out = out_ptr(out, "result")?;
        // SAFETY: valid struct or null (checked).
        let o = unsafe { check_struct(options, "LasvkGenerateOptions") }?;
        // SAFETY: string or null (contract).
        let category = unsafe { opt_str(o.category, "category") }?;
        let all =
            LASVK_GENERATE_DDIM | LASVK_GENERATE_KEEP_ALL | LASVK_GENERATE_OCCUPANCY_ONLY | LASVK_GENERATE_GRID_FRAME;
        if o.flags & !all != 0 {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                format!("`flags` {:#x} has bits that are not LASVK_GENERATE_* flags", o.flags),
            );
        }
        let occupancy_only = o.flags & LASVK_GENERATE_OCCUPANCY_ONLY != 0;
        if !occupancy_only && models.models.sdf.is_none() {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                "these models have only the occupancy stage: set LASVK_GENERATE_OCCUPANCY_ONLY, or load an SDF model too",
            );
        }
        let known = LASVK_OUTPUT_HOST | LASVK_OUTPUT_VULKAN_BUFFERS;
        if o.outputs & !known != 0 || o.outputs == 0 {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                format!("`outputs` {:#x} is not a set of LASVK_OUTPUT_* bits", o.outputs),
            );
        }
        let want_buffers = o.outputs & LASVK_OUTPUT_VULKAN_BUFFERS != 0;
        if want_buffers && !state.attached {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                "LASVK_OUTPUT_VULKAN_BUFFERS needs a context attached to the host's device (lasvk_context_attach)",
            );
        }
        if !(1..=64).contains(&o.count) {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, format!("`count` is {}; give 1 to 64", o.count));
        }
        if o.steps == 0 || o.sdf_steps == 0 {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`steps` and `sdf_steps` must be at least 1");
        }
        if !o.guidance.is_finite() || o.guidance < 0.0 {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                format!("`guidance` {} must be finite and >= 0", o.guidance),
            );
        }
        let Ok(mut stats) = state.work.try_lock() else {
            return fail(LasvkStatus::LasvkErrorInUse, "a generation is already running on this context");
        };
        state.cancel.store(false, Ordering::SeqCst);
        // SAFETY: the options' strings, images and handles follow the contract.
        let sketch = match unsafe { sketch_condition(&state, &models, o) }? {
            Some((request, warnings)) => {
                for w in warnings {
                    state.log(LASVK_LOG_WARNING, &w);
                }
                Some(request)
            }
            None => None,
        };
        let req = Request {
            category,
            num: o.count as usize,
            seed: o.seed,
            steps: o.steps as usize,
            sdf_steps: o.sdf_steps as usize,
            guidance: o.guidance,
            ddim: o.flags & LASVK_GENERATE_DDIM != 0,
            keep_all: o.flags & LASVK_GENERATE_KEEP_ALL != 0,
            grid_frame: o.flags & LASVK_GENERATE_GRID_FRAME != 0,
            occupancy_only,
            sketch,
        };
        let (callback, user) = (o.progress, o.progress_user);
        let cancel = &state.cancel;
        let log_state = state.clone();
        let mut progress = |stage: &str, step: usize, total: usize| {
            if cancel.load(Ordering::SeqCst) {
                return Err(Error::Cancelled);
            }
            if step == 0 {
                log_state.log(
                    LASVK_LOG_INFO,
                    &format!("{stage}: {total} {}", if stage == "mesh" { "shapes" } else { "steps" }),
                );
            }
            if let Some(cb) = callback {
                // SAFETY: the host's callback with its own user pointer (contract).
                let stop = unsafe { cb(user, stage_name(stage).as_ptr(), step as u32, total as u32) };
                if stop != 0 {
                    return Err(Error::Cancelled);
                }
            }
            Ok(())
        };
        let ctx = &state.ctx;
        ctx.reset_peak_memory();
        let outcome = generate(ctx, &models.models, &req, &mut progress);
        // Messages from a failed run are reported with it.
        check_validation(ctx)?;
        let (shapes, t) = outcome?;
        stats.generations += 1;
        stats.occupancy_ms = t.occupancy_s * 1e3;
        stats.handoff_ms = t.handoff_s * 1e3;
        stats.sdf_ms = t.sdf_s * 1e3;
        stats.mesh_ms = t.mesh_s * 1e3;
        stats.peak_gpu_bytes = ctx.peak_memory();

        state.log(
            LASVK_LOG_INFO,
            &format!(
                "{} shapes in {:.1} s (occupancy {:.1} s, handoff {:.2} s, sdf {:.1} s, mesh {:.2} s)",
                shapes.len(),
                t.occupancy_s + t.handoff_s + t.sdf_s + t.mesh_s,
                t.occupancy_s,
                t.handoff_s,
                t.sdf_s,
                t.mesh_s
            ),
        );
        publish_result(&state, shapes, want_buffers, out)?;
        Ok(())
    })
}
