//! `Session`: a Vulkan context with its models (and the sketch model's ViT) loaded once and
//! kept across generations. The GIL is released for all GPU work; the progress hook takes it
//! back briefly after every step to call the Python callback and to see Ctrl-C.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use lasvk_engine::{Context, EngineConfig, Error};
use lasvk_graph::conditioning::CATEGORIES;
use lasvk_graph::model_file::ModelFile;
use lasvk_graph::pipeline::{generate, Models, Request};
use lasvk_graph::sketch::condition::{sketch_request_with, SketchImages, SketchInput, VitSource};
use lasvk_graph::vit::VitWeights;
use lasvk_graph::weights::Precision;
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyBytes};

use crate::errors::{self, invalid, LasVkError};
use crate::sketch::{self, Sketch};

/// Shapes per call (the CLI's `--num` bound).
pub const MAX_NUM: usize = 64;
/// Diffusion steps per stage (the official models are trained with 1000).
pub const MAX_STEPS: usize = 1000;

/// Models on the device, with the ViT of a sketch model once a sketch needed it.
struct Loaded {
    models: Models,
    vit: Option<VitWeights>,
}

/// Which models a request uses: the user's files, or one of the bundled pairs.
#[derive(Clone, Copy, PartialEq)]
enum Which {
    Custom,
    BundledCategory,
    BundledSketch,
}

/// One of `lasvk_graph::bundled`'s model sets.
type BundledFiles = fn() -> lasvk_graph::Result<Vec<ModelFile>>;

struct Inner {
    custom: Option<Loaded>,
    bundled_category: Option<Loaded>,
    bundled_sketch: Option<Loaded>,
    vit_path: Option<PathBuf>,
    precision: Precision,
    /// Declared last: dropped after everything that lives on its device.
    ctx: Context,
}

impl Inner {
    fn load_bundled(&mut self, which: Which) -> PyResult<&mut Loaded> {
        let (slot, files): (_, BundledFiles) = match which {
            Which::BundledSketch => (&mut self.bundled_sketch, lasvk_graph::bundled::sketch_models),
            _ => (&mut self.bundled_category, lasvk_graph::bundled::models),
        };
        if slot.is_none() {
            let files = files().map_err(errors::model)?;
            let models = Models::load_with(&self.ctx, &files, self.precision).map_err(errors::model_load)?;
            *slot = Some(Loaded { models, vit: None });
        }
        Ok(slot.as_mut().expect("loaded above"))
    }
}

/// The native session; `las_vk.Session` wraps it.
#[pyclass(module = "las_vk._las_vk", frozen)]
pub struct Session {
    inner: Mutex<Option<Inner>>,
    cancel: AtomicBool,
    device_name: String,
}

fn count(name: &str, v: usize, hi: usize) -> PyResult<()> {
    if !(1..=hi).contains(&v) {
        return Err(invalid(format!("{name} {v}: give 1 to {hi}")));
    }
    Ok(())
}

type MeshBytes<'py> = (Bound<'py, PyBytes>, Bound<'py, PyBytes>, Bound<'py, PyBytes>, usize, usize);

#[pymethods]
impl Session {
    /// `models`: None (the bundled models) or two model files (occupancy and SDF, any
    /// order); `vit`: the ViT file of a sketch model given in `models`; `device`: an index
    /// or a name substring; `precision`: "f32" or "f16".
    #[new]
    #[pyo3(signature = (models=None, vit=None, device=None, precision="f32", validation=false, pipeline_cache=None))]
    fn new(
        py: Python<'_>,
        models: Option<Vec<PathBuf>>,
        vit: Option<PathBuf>,
        device: Option<String>,
        precision: &str,
        validation: bool,
        pipeline_cache: Option<PathBuf>,
    ) -> PyResult<Self> {
        let precision = Precision::parse(precision).map_err(invalid)?;
        if let Some(m) = &models {
            if m.len() != 2 {
                return Err(invalid(format!(
                    "{} model files given: give two (one occupancy and one SDF model), or None for the bundled models",
                    m.len()
                )));
            }
        }
        if vit.is_some() && models.is_none() {
            return Err(invalid("vit needs models: the bundled sketch model comes with its own ViT"));
        }
        let config = EngineConfig {
            validation,
            device: device.map(|d| d.parse().expect("infallible")),
            pipeline_cache,
            tuning: Default::default(),
        };
        py.detach(|| {
            let files: Option<Vec<ModelFile>> = models
                .as_ref()
                .map(|m| m.iter().map(|p| ModelFile::open(p).map_err(errors::model)).collect::<PyResult<_>>())
                .transpose()?;
            let ctx = Context::new(&config).map_err(errors::engine)?;
            if precision == Precision::F16 && !ctx.info().texel_f16 {
                return Err(errors::DeviceError::new_err(format!(
                    "precision f16: {} has no 16-bit float texel buffers (use f32)",
                    ctx.info().name
                )));
            }
            let custom = match &files {
                Some(f) => Some(Loaded {
                    models: Models::load_with(&ctx, f, precision).map_err(errors::model_load)?,
                    vit: None,
                }),
                None => None,
            };
            let device_name = ctx.info().name.clone();
            let inner = Inner { custom, bundled_category: None, bundled_sketch: None, vit_path: vit, precision, ctx };
            Ok(Session { inner: Mutex::new(Some(inner)), cancel: AtomicBool::new(false), device_name })
        })
    }

    /// The Vulkan device's name.
    #[getter]
    fn device(&self) -> &str {
        &self.device_name
    }

    /// Asks the generation running now (from another thread) to stop after its current step;
    /// it then raises `Cancelled`.
    fn cancel(&self) {
        self.cancel.store(true, Ordering::SeqCst);
    }

    /// Frees the models and the device; fails if validation messages are pending or GPU
    /// memory is still held. Later calls raise LasVkError.
    fn close(&self, py: Python<'_>) -> PyResult<()> {
        let inner = self.inner.lock().unwrap_or_else(|p| p.into_inner()).take();
        let Some(inner) = inner else { return Ok(()) };
        py.detach(|| {
            let Inner { custom, bundled_category, bundled_sketch, ctx, .. } = inner;
            drop((custom, bundled_category, bundled_sketch));
            ctx.shutdown().map_err(errors::engine)
        })
    }

    /// Generates `num` shapes in one batch; returns ([(vertices, normals, faces, cells,
    /// leaves)], warnings) with the mesh arrays as little-endian bytes.
    #[pyo3(signature = (category, sketch_path, sketch_pixels, view, num, seed, steps, sdf_steps, guidance, ddim, keep_all, kernel_size, progress))]
    #[allow(clippy::too_many_arguments)]
    fn generate<'py>(
        &self,
        py: Python<'py>,
        category: Option<String>,
        sketch_path: Option<PathBuf>,
        sketch_pixels: Option<(Vec<u8>, usize, usize, usize)>,
        view: Option<String>,
        num: usize,
        seed: u64,
        steps: usize,
        sdf_steps: usize,
        guidance: f32,
        ddim: bool,
        keep_all: bool,
        kernel_size: f32,
        progress: Option<Py<PyAny>>,
    ) -> PyResult<(Vec<MeshBytes<'py>>, Vec<String>)> {
        if let Some(c) = &category {
            if !CATEGORIES.contains(&c.as_str()) {
                return Err(invalid(format!("unknown category `{c}` (valid: {})", CATEGORIES.join(", "))));
            }
        }
        count("num", num, MAX_NUM)?;
        count("steps", steps, MAX_STEPS)?;
        count("sdf_steps", sdf_steps, MAX_STEPS)?;
        if !(guidance.is_finite() && guidance >= 0.0) {
            return Err(invalid(format!("guidance {guidance} must be a finite number >= 0")));
        }
        let sketch = sketch::sketch(sketch_path, sketch_pixels)?;
        if sketch.is_some() && category.is_some() {
            return Err(invalid("give a category or a sketch, not both"));
        }
        let view = match &sketch {
            Some(_) => Some(sketch::view(view.as_deref(), kernel_size)?),
            None if view.is_some() => return Err(invalid("view needs a sketch")),
            None => None,
        };
        let (shapes, warnings) = py.detach(|| -> PyResult<_> {
            let mut guard = self.inner.lock().unwrap_or_else(|p| p.into_inner());
            let inner = guard.as_mut().ok_or_else(|| LasVkError::new_err("the session is closed"))?;
            self.cancel.store(false, Ordering::SeqCst);
            let which = match (&inner.custom, &sketch) {
                (Some(_), _) => Which::Custom,
                (None, Some(_)) => Which::BundledSketch,
                (None, None) => Which::BundledCategory,
            };
            if which != Which::Custom {
                inner.load_bundled(which)?;
            }
            let Inner { custom, bundled_category, bundled_sketch, vit_path, ctx, .. } = inner;
            let loaded = match which {
                Which::Custom => custom.as_mut(),
                Which::BundledCategory => bundled_category.as_mut(),
                Which::BundledSketch => bundled_sketch.as_mut(),
            }
            .expect("loaded above");
            let mut warnings = Vec::new();
            let sketch_request = match (&sketch, view) {
                (Some(s), Some(view)) => {
                    if !loaded.models.occupancy.config.sketch {
                        return Err(invalid(
                            "this occupancy model is not sketch-conditioned: a sketch needs a sketch model",
                        ));
                    }
                    let (source, name) = match (which, vit_path.as_deref()) {
                        (Which::BundledSketch, _) => {
                            let s = lasvk_graph::bundled::sketch_vit();
                            (s, s.name().to_path_buf())
                        }
                        (_, Some(p)) => (VitSource::File(p), p.to_path_buf()),
                        (_, None) => {
                            return Err(invalid(
                                "a sketch with these models needs their ViT: Session(models=..., vit=VIT_FILE)",
                            ))
                        }
                    };
                    if loaded.vit.is_none() {
                        loaded.vit = Some(source.open(ctx, None).map_err(errors::model)?);
                    }
                    let input = match s {
                        Sketch::File(p) => SketchInput::File(p),
                        Sketch::Image(i) => SketchInput::Image(i),
                    };
                    let vit = loaded.vit.as_ref().expect("loaded above");
                    let (request, w) = sketch_request_with(
                        ctx,
                        &loaded.models,
                        vit,
                        &name,
                        SketchImages::One(input),
                        view,
                        kernel_size,
                    )
                    .map_err(|e| invalid(e.to_string()))?;
                    warnings.extend(w);
                    Some(request)
                }
                _ => None,
            };
            let req = Request {
                category,
                num,
                seed,
                steps,
                sdf_steps,
                guidance,
                ddim,
                keep_all,
                sketch: sketch_request,
                ..Default::default()
            };
            // What the Python side raised (KeyboardInterrupt from Ctrl-C, or the callback's
            // own exception): it is re-raised once the pipeline has stopped.
            let mut raised: Option<PyErr> = None;
            let cancel = &self.cancel;
            let mut hook = |stage: &str, step: usize, total: usize| -> lasvk_engine::Result<()> {
                if cancel.load(Ordering::SeqCst) {
                    return Err(Error::Cancelled);
                }
                let go_on = Python::attach(|py| -> PyResult<bool> {
                    py.check_signals()?;
                    match &progress {
                        Some(cb) => {
                            let r = cb.call1(py, (stage, step, total))?;
                            let r = r.bind(py);
                            Ok(!r.is_instance_of::<PyBool>() || r.is_truthy()?)
                        }
                        None => Ok(true),
                    }
                });
                match go_on {
                    Ok(true) => Ok(()),
                    Ok(false) => Err(Error::Cancelled),
                    Err(e) => {
                        raised = Some(e);
                        Err(Error::Cancelled)
                    }
                }
            };
            let outcome = generate(ctx, &loaded.models, &req, &mut hook);
            let messages = ctx.take_validation_messages();
            if let Some(e) = raised {
                return Err(e);
            }
            if !messages.is_empty() {
                return Err(LasVkError::new_err(format!(
                    "{} Vulkan validation message(s): {}",
                    messages.len(),
                    messages.join(" | ")
                )));
            }
            let (shapes, _) = outcome.map_err(errors::graph)?;
            Ok((shapes, warnings))
        })?;
        let meshes = shapes
            .iter()
            .map(|s| {
                let (v, n, f) = crate::mesh::to_bytes(py, &s.mesh);
                (v, n, f, s.cells, s.leaves)
            })
            .collect();
        Ok((meshes, warnings))
    }
}
