//! Loaded models: from files, from bytes in memory, or the bundled ones.

use std::ffi::c_char;
use std::path::Path;
use std::sync::{Arc, OnceLock};

use lasvk_graph::model_file::{ModelFile, Stage};
use lasvk_graph::pipeline::Models;
use lasvk_graph::vit::VitWeights;
use lasvk_graph::weights::Precision;

use crate::context::{context_state, ContextState, LasvkContext};
use crate::generate::check_validation;
use crate::handles::{self, Object};
use crate::status::{check_struct, fail, guard, opt_str, out_ptr, Failure, LasvkStatus, Outcome};

/// Opaque loaded models (both stages, or the occupancy stage alone).
#[allow(non_camel_case_types)]
pub struct LasvkModels_T {
    _private: [u8; 0],
}
pub type LasvkModels = *mut LasvkModels_T;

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

/// `lasvk_models_load_precision`: every weight f32 (what `lasvk_models_load` does).
pub const LASVK_PRECISION_F32: u32 = 0;
/// `lasvk_models_load_precision`: convolution weights stored as f16.
pub const LASVK_PRECISION_F16: u32 = 1;

pub(crate) struct ModelsState {
    pub(crate) context: Arc<ContextState>,
    pub(crate) models: Models,
    /// The bundled sketch model, whose ViT is bundled too (no `vit` needed).
    pub(crate) bundled_vit: bool,
    /// The bundled ViT on the device, loaded by the first sketch generation.
    pub(crate) bundled_vit_weights: OnceLock<VitWeights>,
}

pub(crate) fn models_of(handle: LasvkModels) -> Outcome<Arc<ModelsState>> {
    match handles::get(handle as u64, "models")? {
        Object::Models(m) => Ok(m),
        _ => unreachable!("kind checked"),
    }
}

pub(crate) fn model_error(e: impl std::fmt::Display) -> Failure {
    Failure(LasvkStatus::LasvkErrorModel, e.to_string())
}

/// Loads models from `count` sources (one per stage, any order; an occupancy model alone
/// serves LASVK_GENERATE_OCCUPANCY_ONLY); `sources` NULL and `count` 0 load the bundled
/// default model.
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
    if precision == Precision::F16 && state.attached && !state.ctx.info().texel_f16 {
        return fail(
            LasvkStatus::LasvkErrorUnsupported,
            "LASVK_PRECISION_F16 on an attached context needs `uniform_texel_buffer_f16` = 1 in \
             LasvkHostDevice.features (R16_SFLOAT / R16G16B16A16_SFLOAT uniform texel buffers)",
        );
    }
    if precision == Precision::F16 && !state.ctx.info().texel_f16 {
        return fail(
            LasvkStatus::LasvkErrorUnsupported,
            format!("LASVK_PRECISION_F16: {} has no 16-bit float texel buffers", state.ctx.info().name),
        );
    }
    let out = out_ptr(out, "models")?;
    // One occupancy file alone: the occupancy stage only (LASVK_GENERATE_OCCUPANCY_ONLY).
    let occupancy_only = files.len() == 1 && files[0].stage == Stage::Occupancy;
    let models = if occupancy_only {
        Models::load_occupancy_with(&state.ctx, files, precision)
    } else {
        Models::load_with(&state.ctx, files, precision)
    };
    // A set of model files the pipeline cannot use (wrong stages, mismatched sizes) is a model
    // error here, whatever the variant says of requests in general.
    let models = models.map_err(|e| match e {
        lasvk_graph::Error::InvalidInput { .. } => model_error(e),
        other => Failure::from(other),
    })?;
    check_validation(&state.ctx)?;
    let id = handles::insert(Object::Models(Arc::new(ModelsState {
        context: state,
        models,
        bundled_vit,
        bundled_vit_weights: OnceLock::new(),
    })));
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
