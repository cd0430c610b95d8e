//! Models, generation and its results (host arrays, or Vulkan buffers on an attached device).

use std::ffi::{c_char, c_void, CStr};
use std::path::Path;
use std::sync::atomic::Ordering;
use std::sync::Arc;

use ash::vk;
use lasvk_engine::{Context, Error, Tensor};
use lasvk_graph::model_file::ModelFile;
use lasvk_graph::pipeline::{generate, Models, Request};
use lasvk_graph::sketch::condition::{sketch_request, SketchImages, VitSource};
use lasvk_graph::sketch::view::SketchView;
use lasvk_graph::weights::Precision;

use crate::context::{context_state, ContextState, LasvkContext};
use crate::handles::{self, Object};
use crate::status::{check_struct, fail, guard, opt_str, out_ptr, Failure, LasvkStatus, Outcome};
use crate::vk_types::{VkBuffer, VkFence};

/// Opaque loaded models (both stages).
#[allow(non_camel_case_types)]
pub struct LasvkModels_T {
    _private: [u8; 0],
}
pub type LasvkModels = *mut LasvkModels_T;

/// Opaque generation result.
#[allow(non_camel_case_types)]
pub struct LasvkResult_T {
    _private: [u8; 0],
}
pub type LasvkResult = *mut LasvkResult_T;

/// One model file: a path, or bytes in memory (`data`, `size`, with `name` for messages).
#[repr(C)]
pub struct LasvkModelSource {
    /// sizeof(LasvkModelSource).
    pub struct_size: u32,
    /// Reserved, must be 0.
    pub reserved: u32,
    /// A .safetensors model file (las-vk's format, from `las-vk convert`); or NULL to use
    /// `data`.
    pub path: *const c_char,
    /// The file's bytes (copied during the call) when `path` is NULL.
    pub data: *const u8,
    pub size: usize,
    /// Name used in error messages for `data` (may be NULL).
    pub name: *const c_char,
}

/// Host arrays in every result (`lasvk_result_mesh`).
pub const LASVK_OUTPUT_HOST: u32 = 1;

/// `lasvk_models_load_precision`: every weight f32 (what `lasvk_models_load` does).
pub const LASVK_PRECISION_F32: u32 = 0;
/// `lasvk_models_load_precision`: convolution weights stored as f16.
pub const LASVK_PRECISION_F16: u32 = 1;
/// Vulkan vertex and index buffers on the host's device (`lasvk_result_buffers`; attached
/// contexts only).
pub const LASVK_OUTPUT_VULKAN_BUFFERS: u32 = 2;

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
    /// Sketch image (PNG or JPEG) for sketch-conditioned models, instead of `category`.
    pub sketch_path: *const c_char,
    /// The sketch's view: "left", "side-left", "front", "side-right", "right" (or "0"-"4"),
    /// "none" (view-agnostic attention) or "AZIMUTH,ELEVATION" in degrees.
    pub view: *const c_char,
    /// The ViT file the sketch model was trained with (`las-vk convert-vit` output), read
    /// on every call with a sketch; NULL with the bundled sketch model.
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
    /// Reserved, must be 0.
    pub reserved: u32,
    pub progress: LasvkProgressFn,
    pub progress_user: *mut c_void,
}

/// One generated mesh as host arrays, owned by the result.
#[repr(C)]
pub struct LasvkMesh {
    /// sizeof(LasvkMesh), set by the caller.
    pub struct_size: u32,
    pub vertex_count: u32,
    /// 3 per triangle.
    pub index_count: u32,
    /// Occupied 64^3 cells and SDF leaves the shape was made from.
    pub cells: u32,
    pub leaves: u32,
    pub reserved: u32,
    /// vertex_count x 3 floats (x, y, z), inside the unit sphere, y up.
    pub positions: *const f32,
    /// vertex_count x 3 floats, unit length.
    pub normals: *const f32,
    /// index_count indices, counter-clockwise triangles.
    pub indices: *const u32,
}

/// One generated mesh as Vulkan buffers on the host's device, owned by the result.
#[repr(C)]
pub struct LasvkMeshBuffers {
    /// sizeof(LasvkMeshBuffers), set by the caller.
    pub struct_size: u32,
    pub vertex_count: u32,
    pub index_count: u32,
    pub reserved: u32,
    /// Tightly packed float3 positions and normals, and uint32 indices, from offset 0;
    /// usable as vertex, index, storage and transfer-source buffers.
    pub positions: VkBuffer,
    pub normals: VkBuffer,
    pub indices: VkBuffer,
    /// Signalled once the buffers hold the mesh: wait on it before the first use (do not
    /// reset or destroy it).
    pub ready: VkFence,
}

pub(crate) struct ModelsState {
    pub(crate) context: Arc<ContextState>,
    pub(crate) models: Models,
    /// The bundled sketch model, whose ViT is bundled too (`vit_path` may be NULL).
    pub(crate) bundled_vit: bool,
}

struct HostMesh {
    positions: Vec<f32>,
    normals: Vec<f32>,
    indices: Vec<u32>,
    cells: u32,
    leaves: u32,
}

/// The meshes' device copies and the fence that says when they are ready.
struct DeviceMeshes {
    ctx: Context,
    meshes: Vec<[Tensor; 3]>,
    ready: vk::Fence,
}

impl Drop for DeviceMeshes {
    fn drop(&mut self) {
        // SAFETY: the fence was created signalled on this device and never submitted, so
        // the GPU does not use it; the buffers are freed by their own drop.
        unsafe { self.ctx.raw_device().destroy_fence(self.ready, None) };
    }
}

pub(crate) struct ResultState {
    /// Keeps the context alive (and `lasvk_context_destroy` refusing) while the result lives.
    _context: Arc<ContextState>,
    meshes: Vec<HostMesh>,
    device: Option<DeviceMeshes>,
}

fn models_of(handle: LasvkModels) -> Outcome<Arc<ModelsState>> {
    match handles::get(handle as u64, "models")? {
        Object::Models(m) => Ok(m),
        _ => unreachable!("kind checked"),
    }
}

fn result_of(handle: LasvkResult) -> Outcome<Arc<ResultState>> {
    match handles::get(handle as u64, "result")? {
        Object::Result(r) => Ok(r),
        _ => unreachable!("kind checked"),
    }
}

fn model_error(e: impl std::fmt::Display) -> Failure {
    Failure(LasvkStatus::LasvkErrorModel, e.to_string())
}

/// Loads models from `count` sources (one per stage, any order); `sources` NULL and `count`
/// 0 load the bundled default model.
///
/// # Safety
/// `sources` must be null or point at `count` LasvkModelSource values whose paths and data
/// are valid for the call; `out` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_models_load(
    context: LasvkContext,
    sources: *const LasvkModelSource,
    count: u32,
    out: *mut LasvkModels,
) -> LasvkStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe { models_load("lasvk_models_load", context, sources, count, LASVK_PRECISION_F32, out) }
}

/// `lasvk_models_load` with a weight precision: LASVK_PRECISION_F32, or LASVK_PRECISION_F16
/// (convolution weights stored as 16-bit floats, half the memory, results within 1e-2 of
/// f32; needs 16-bit float texel buffers, else LASVK_ERROR_UNSUPPORTED).
///
/// # Safety
/// As `lasvk_models_load`.
#[no_mangle]
pub unsafe extern "C" fn lasvk_models_load_precision(
    context: LasvkContext,
    sources: *const LasvkModelSource,
    count: u32,
    precision: u32,
    out: *mut LasvkModels,
) -> LasvkStatus {
    // SAFETY: the caller's contract is this function's.
    unsafe { models_load("lasvk_models_load_precision", context, sources, count, precision, out) }
}

/// Loads the bundled sketch model (its occupancy stage and the bundled SDF stage) at
/// `precision` (as `lasvk_models_load_precision`); `lasvk_generate` with these models takes a
/// sketch with `vit_path` NULL (the bundled ViT) or none.
///
/// # Safety
/// `out` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_models_load_bundled_sketch(
    context: LasvkContext,
    precision: u32,
    out: *mut LasvkModels,
) -> LasvkStatus {
    guard("lasvk_models_load_bundled_sketch", || {
        let precision = parse_precision(precision)?;
        let state = context_state(context)?;
        let files = lasvk_graph::bundled::sketch_models().map_err(model_error)?;
        finish_load(state, &files, precision, true, out)
    })
}

/// A LASVK_PRECISION_* value.
fn parse_precision(precision: u32) -> Outcome<Precision> {
    match precision {
        LASVK_PRECISION_F32 => Ok(Precision::F32),
        LASVK_PRECISION_F16 => Ok(Precision::F16),
        other => fail(
            LasvkStatus::LasvkErrorInvalidArgument,
            format!("`precision` {other} is not LASVK_PRECISION_F32 (0) or LASVK_PRECISION_F16 (1)"),
        ),
    }
}

/// # Safety
/// As `lasvk_models_load`.
unsafe fn models_load(
    call: &'static str,
    context: LasvkContext,
    sources: *const LasvkModelSource,
    count: u32,
    precision: u32,
    out: *mut LasvkModels,
) -> LasvkStatus {
    guard(call, || {
        let precision = parse_precision(precision)?;
        let state = context_state(context)?;
        let files = if sources.is_null() {
            if count != 0 {
                return fail(
                    LasvkStatus::LasvkErrorInvalidArgument,
                    format!("`sources` is null but `count` is {count}"),
                );
            }
            lasvk_graph::bundled::models().map_err(model_error)?
        } else {
            let mut files = Vec::new();
            for i in 0..count as usize {
                // SAFETY: `count` readable entries (contract).
                let src = unsafe { check_struct(sources.add(i), &format!("sources[{i}]")) }?;
                // SAFETY: the entry's strings and data are valid (contract).
                files.push(unsafe { load_source(src, i) }?);
            }
            files
        };
        finish_load(state, &files, precision, false, out)
    })
}

/// Loads `files` on the context into a new models handle written to `out`.
fn finish_load(
    state: Arc<ContextState>,
    files: &[ModelFile],
    precision: Precision,
    bundled_vit: bool,
    out: *mut LasvkModels,
) -> Outcome<()> {
    if precision == Precision::F16 && !state.ctx.info().texel_f16 {
        return fail(
            LasvkStatus::LasvkErrorUnsupported,
            format!("LASVK_PRECISION_F16: {} has no 16-bit float texel buffers", state.ctx.info().name),
        );
    }
    let out = out_ptr(out, "models")?;
    let models = Models::load_with(&state.ctx, files, precision).map_err(|e| {
        if let Error::Invalid(m) = e {
            model_error(m)
        } else {
            e.into()
        }
    })?;
    check_validation(&state.ctx)?;
    let id = handles::insert(Object::Models(Arc::new(ModelsState { context: state, models, bundled_vit })));
    // SAFETY: checked non-null.
    unsafe { *out = id as LasvkModels };
    Ok(())
}

/// # Safety
/// `src`'s strings and data must be valid (the caller's contract).
unsafe fn load_source(src: &LasvkModelSource, i: usize) -> Outcome<ModelFile> {
    if src.reserved != 0 {
        return fail(LasvkStatus::LasvkErrorInvalidArgument, format!("`sources[{i}].reserved` must be 0"));
    }
    // SAFETY: string or null (contract).
    if let Some(path) = unsafe { opt_str(src.path, "path") }? {
        return ModelFile::open(Path::new(&path)).map_err(model_error);
    }
    if src.data.is_null() || src.size == 0 {
        return fail(LasvkStatus::LasvkErrorInvalidArgument, format!("`sources[{i}]` has neither a path nor data"));
    }
    // SAFETY: as above.
    let name = unsafe { opt_str(src.name, "name") }?.unwrap_or_else(|| format!("sources[{i}] (memory)"));
    // SAFETY: `size` readable bytes at `data` (contract); copied before returning.
    let bytes = unsafe { std::slice::from_raw_parts(src.data, src.size) };
    ModelFile::parse(bytes, Path::new(&name)).map_err(model_error)
}

/// Destroys loaded models.
///
/// # Safety
/// Any value may be passed as the handle.
#[no_mangle]
pub unsafe extern "C" fn lasvk_models_destroy(models: LasvkModels) -> LasvkStatus {
    guard("lasvk_models_destroy", || {
        handles::remove(models as u64, "models", |_| Ok(()))?;
        Ok(())
    })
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
            view: std::ptr::null(),
            vit_path: std::ptr::null(),
            kernel_size: 4.0,
            reserved: 0,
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

fn check_validation(ctx: &Context) -> Outcome {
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
        // SAFETY: strings or null (contract).
        let (category, sketch, view, vit) = unsafe {
            (
                opt_str(o.category, "category")?,
                opt_str(o.sketch_path, "sketch_path")?,
                opt_str(o.view, "view")?,
                opt_str(o.vit_path, "vit_path")?,
            )
        };
        if o.reserved != 0 {
            return fail(LasvkStatus::LasvkErrorInvalidArgument, "`reserved` must be 0");
        }
        let sketch_parts = match (&sketch, &view, &vit) {
            (None, None, None) => None,
            (Some(s), Some(v), vit) if vit.is_some() != models.bundled_vit => {
                if category.is_some() {
                    return fail(LasvkStatus::LasvkErrorInvalidArgument, "give `category` or `sketch_path`, not both");
                }
                let view: SketchView =
                    v.parse().map_err(|e: String| Failure(LasvkStatus::LasvkErrorInvalidArgument, e))?;
                Some((s.clone(), view, vit.clone()))
            }
            (_, _, Some(_)) if models.bundled_vit => {
                return fail(
                    LasvkStatus::LasvkErrorInvalidArgument,
                    "the bundled sketch model comes with its own ViT: leave `vit_path` NULL",
                )
            }
            _ if models.bundled_vit => {
                return fail(LasvkStatus::LasvkErrorInvalidArgument, "a sketch needs both `sketch_path` and `view`")
            }
            _ => {
                return fail(
                    LasvkStatus::LasvkErrorInvalidArgument,
                    "a sketch needs all three of `sketch_path`, `view` and `vit_path`",
                )
            }
        };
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
        let sketch = match sketch_parts {
            None => None,
            Some((path, view, vit)) => {
                let images = SketchImages::One(Path::new(&path));
                let vit = match &vit {
                    Some(p) => VitSource::File(Path::new(p)),
                    None => lasvk_graph::bundled::sketch_vit(),
                };
                let (request, _warnings) =
                    sketch_request(&state.ctx, &models.models, vit, None, images, view, o.kernel_size)
                        .map_err(|e| Failure(LasvkStatus::LasvkErrorInvalidArgument, e))?;
                Some(request)
            }
        };
        let req = Request {
            category,
            num: o.count as usize,
            seed: o.seed,
            steps: o.steps as usize,
            sdf_steps: o.sdf_steps as usize,
            guidance: o.guidance,
            ddim: false,
            keep_all: false,
            grid_frame: false,
            occupancy_only: false,
            sketch,
        };
        let (callback, user) = (o.progress, o.progress_user);
        let cancel = &state.cancel;
        let mut progress = |stage: &str, step: usize, total: usize| {
            if cancel.load(Ordering::SeqCst) {
                return Err(Error::Cancelled);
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

        let meshes: Vec<HostMesh> = shapes
            .into_iter()
            .map(|s| HostMesh {
                positions: s.mesh.positions.iter().flatten().copied().collect(),
                normals: s.mesh.normals.iter().flatten().copied().collect(),
                indices: s.mesh.indices.iter().flatten().copied().collect(),
                cells: s.cells as u32,
                leaves: s.leaves as u32,
            })
            .collect();
        let device = if want_buffers { Some(upload(ctx, &meshes)?) } else { None };
        check_validation(ctx)?;
        let result = ResultState { _context: state.clone(), meshes, device };
        let id = handles::insert(Object::Result(Arc::new(result)));
        // SAFETY: checked non-null.
        unsafe { *out = id as LasvkResult };
        Ok(())
    })
}

/// Device copies of the meshes, and a fence that is signalled once they are complete (the
/// uploads finish before this returns, so it is created signalled).
fn upload(ctx: &Context, meshes: &[HostMesh]) -> Outcome<DeviceMeshes> {
    let mut out = Vec::new();
    for (i, m) in meshes.iter().enumerate() {
        let n = m.positions.len() / 3;
        // Empty meshes still get (minimum-size) buffers, so every handle is valid.
        let positions = ctx.upload(&m.positions, &[n, 3], &format!("mesh {i} positions"))?;
        let normals = ctx.upload(&m.normals, &[n, 3], &format!("mesh {i} normals"))?;
        let indices = ctx.upload_u32(&m.indices, &[m.indices.len()], &format!("mesh {i} indices"))?;
        out.push([positions, normals, indices]);
    }
    let info = vk::FenceCreateInfo::default().flags(vk::FenceCreateFlags::SIGNALED);
    // SAFETY: plain creation on the context's live device; destroyed in DeviceMeshes::drop.
    let ready = unsafe { ctx.raw_device().create_fence(&info, None) }
        .map_err(|result| Failure::from(Error::Vulkan { call: "vkCreateFence", result }))?;
    Ok(DeviceMeshes { ctx: ctx.clone(), meshes: out, ready })
}

/// The number of meshes in `result`.
///
/// # Safety
/// `count` must be null or writable.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_count(result: LasvkResult, count: *mut u32) -> LasvkStatus {
    guard("lasvk_result_count", || {
        let r = result_of(result)?;
        let count = out_ptr(count, "count")?;
        // SAFETY: checked non-null.
        unsafe { *count = r.meshes.len() as u32 };
        Ok(())
    })
}

fn mesh_index(r: &ResultState, index: u32) -> Outcome<usize> {
    if index as usize >= r.meshes.len() {
        return fail(
            LasvkStatus::LasvkErrorInvalidArgument,
            format!("mesh {index} of a result with {}", r.meshes.len()),
        );
    }
    Ok(index as usize)
}

/// Mesh `index` of `result` as host arrays (valid until the result is destroyed).
///
/// # Safety
/// `mesh` must be null or point at a LasvkMesh.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_mesh(result: LasvkResult, index: u32, mesh: *mut LasvkMesh) -> LasvkStatus {
    guard("lasvk_result_mesh", || {
        let r = result_of(result)?;
        // SAFETY: valid struct or null (checked).
        unsafe { check_struct(mesh.cast_const(), "LasvkMesh") }?;
        let m = &r.meshes[mesh_index(&r, index)?];
        let out = LasvkMesh {
            struct_size: size_of::<LasvkMesh>() as u32,
            vertex_count: (m.positions.len() / 3) as u32,
            index_count: m.indices.len() as u32,
            cells: m.cells,
            leaves: m.leaves,
            reserved: 0,
            positions: m.positions.as_ptr(),
            normals: m.normals.as_ptr(),
            indices: m.indices.as_ptr(),
        };
        // SAFETY: checked; the arrays live in the result, which the table keeps alive.
        unsafe { mesh.write(out) };
        Ok(())
    })
}

/// Mesh `index` of `result` as Vulkan buffers (results generated with
/// LASVK_OUTPUT_VULKAN_BUFFERS); valid until the result is destroyed.
///
/// # Safety
/// `buffers` must be null or point at a LasvkMeshBuffers.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_buffers(
    result: LasvkResult,
    index: u32,
    buffers: *mut LasvkMeshBuffers,
) -> LasvkStatus {
    guard("lasvk_result_buffers", || {
        let r = result_of(result)?;
        // SAFETY: valid struct or null (checked).
        unsafe { check_struct(buffers.cast_const(), "LasvkMeshBuffers") }?;
        let i = mesh_index(&r, index)?;
        let Some(device) = &r.device else {
            return fail(
                LasvkStatus::LasvkErrorInvalidArgument,
                "this result was generated without LASVK_OUTPUT_VULKAN_BUFFERS",
            );
        };
        let [p, n, ix] = &device.meshes[i];
        let out = LasvkMeshBuffers {
            struct_size: size_of::<LasvkMeshBuffers>() as u32,
            vertex_count: (r.meshes[i].positions.len() / 3) as u32,
            index_count: r.meshes[i].indices.len() as u32,
            reserved: 0,
            positions: p.view.buffer.raw_handle(),
            normals: n.view.buffer.raw_handle(),
            indices: ix.view.buffer.raw_handle(),
            ready: device.ready,
        };
        // SAFETY: checked non-null with the right size.
        unsafe { buffers.write(out) };
        Ok(())
    })
}

/// Destroys a result: its host arrays, and its buffers and fence. The host must have
/// finished every GPU use of the buffers first (las-vk does not wait for the host's work).
///
/// # Safety
/// Any value may be passed as the handle.
#[no_mangle]
pub unsafe extern "C" fn lasvk_result_destroy(result: LasvkResult) -> LasvkStatus {
    guard("lasvk_result_destroy", || {
        handles::remove(result as u64, "result", |_| Ok(()))?;
        Ok(())
    })
}
