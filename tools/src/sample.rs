//! `las-vk sample`: generate meshes with an occupancy and an SDF model.

use std::path::{Path, PathBuf};

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::conditioning::CATEGORIES;
use lasvk_graph::mesh::export::write_mesh;
use lasvk_graph::model_file::ModelFile;
use lasvk_graph::pipeline::{generate, Models, Request, Timings};
use lasvk_graph::weights::Precision;

use crate::preview::{contact_sheet, render_mesh, sheet_columns, write_png};
use crate::render::ImageArgs;

#[derive(Args, Clone)]
pub struct SampleArgs {
    /// Shape category (text-conditioned models): chair, table, car, airplane or rifle.
    #[arg(long)]
    category: Option<String>,
    /// Model files, once per stage (at most two) (occupancy and SDF; each file's metadata says its stage).
    /// Default: the bundled model (trained on procedural shapes; see models/README.md), or
    /// with --sketch / --mix the bundled sketch model.
    #[arg(long = "model", value_name = "FILE", num_args = 1, action = clap::ArgAction::Append)]
    models: Vec<PathBuf>,
    /// Shapes to generate (one batch).
    #[arg(long, default_value_t = 1, value_parser = crate::bounds::count(1, crate::bounds::MAX_NUM))]
    num: usize,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Occupancy diffusion steps.
    #[arg(long, default_value_t = 50, value_parser = crate::bounds::count(1, crate::bounds::MAX_STEPS))]
    steps: usize,
    /// SDF diffusion steps.
    #[arg(long, default_value_t = 20, value_parser = crate::bounds::count(1, crate::bounds::MAX_STEPS))]
    sdf_steps: usize,
    /// Classifier-free guidance weight (1: no unconditioned branch).
    #[arg(long, default_value_t = 1.0)]
    guidance: f32,
    /// DDIM instead of DDPM for the SDF stage.
    #[arg(long)]
    ddim: bool,
    /// Weight storage on the device: f32, or f16 (convolution weights as 16-bit floats, half
    /// the memory; activations and arithmetic stay f32; within 1e-2 of f32, see
    /// docs/PERFORMANCE.md). f16 needs 16-bit float texel buffers (`las-vk devices`).
    #[arg(long, default_value = "f32", value_parser = Precision::parse)]
    precision: Precision,
    /// Keep every connected component (default: the largest).
    #[arg(long)]
    keep_all: bool,
    /// Keep the mesh in the grid's frame ([-1, 1]^3: the training data's, and the frame a
    /// sketch's camera sees; what `eval-sketch` needs) instead of normalising it to the unit
    /// sphere.
    #[arg(long)]
    grid_frame: bool,
    /// `occupancy`: stop after the first stage and write the occupied voxels as cubes (the
    /// coarse preview; no SDF model needed).
    #[arg(long, value_parser = ["full", "occupancy"], default_value = "full")]
    stage: String,
    /// Output folder.
    #[arg(long, default_value = "samples")]
    out: PathBuf,
    /// Mesh format.
    #[arg(long, default_value = "glb", value_parser = ["glb", "obj", "ply"])]
    format: String,
    /// Also render each mesh to a PNG next to it (shaded, by the engine).
    #[arg(long)]
    preview: bool,
    /// Also write a contact sheet of all shapes (`<category>_<seed>_grid.png`).
    #[arg(long)]
    grid: bool,
    /// Preview camera: three-quarter, front, back, side, top, or AZIMUTH,ELEVATION (as
    /// `render --view`).
    #[arg(long, default_value = "three-quarter")]
    preview_view: lasvk_engine::render::View,
    #[command(flatten)]
    image: ImageArgs,
    #[command(flatten)]
    sketch: crate::sketch_input::SketchArgs,
}

/// What `las-vk profile` adds to a sampling run.
pub trait Hooks {
    /// The context exists (nothing has run yet).
    fn started(&mut self, _ctx: &Context) -> Result<(), String> {
        Ok(())
    }
    /// Whole unprofiled runs of the request before the one that counts (the profiler's
    /// warm-up: pipelines compiled, memory pools grown).
    fn warmup_runs(&self) -> usize {
        0
    }
    /// The warm-up runs begin (only called when there are any).
    fn warming_up(&mut self, _ctx: &Context) {}
    /// The warm-up runs are done; the counted run begins.
    fn warmed_up(&mut self, _ctx: &Context) {}
    /// A pipeline stage begins.
    fn stage(&mut self, _stage: &str) {}
    /// Generation is done (before the meshes are written).
    fn finished(&mut self, _ctx: &Context, _t: &Timings) -> Result<(), String> {
        Ok(())
    }
}

struct NoHooks;
impl Hooks for NoHooks {}

pub fn run(config: &EngineConfig, a: &SampleArgs) -> Result<(), String> {
    run_with(config, a, &mut NoHooks)
}

/// `las-vk tune`: records the request's graphs with tuning on, so that every tuned op of it is
/// timed now and its choice written to the tuning file; the request runs one step a stage into
/// a temporary folder, which is removed.
pub fn tune(config: &EngineConfig, a: &SampleArgs) -> Result<(), String> {
    let mut config = config.clone();
    config.tuning.mode = Some(lasvk_engine::tuning::TuneMode::Tune);
    let Some(path) = config.tuning.path.clone() else {
        return Err("las-vk tune: no tuning file (give --tuning-file, or set HOME or XDG_CACHE_HOME)".into());
    };
    let dir = std::env::temp_dir().join(format!("las-vk-tune-{}", std::process::id()));
    let mut a = a.clone();
    (a.steps, a.sdf_steps, a.preview, a.grid, a.out) = (1, 1, false, false, dir.clone());
    let mut hooks = TuneHooks { bar: None, counts: (0, 0) };
    let result = run_with(&config, &a, &mut hooks);
    let _ = std::fs::remove_dir_all(&dir);
    result?;
    let (tuned, total) = hooks.counts;
    println!("tuned {tuned} new op shapes; {total} choices in {}", path.display());
    Ok(())
}

/// Shows each op shape as the tuner starts timing it; counts the choices at the end.
struct TuneHooks {
    bar: Option<ProgressBar>,
    counts: (usize, usize),
}

impl Hooks for TuneHooks {
    fn started(&mut self, ctx: &Context) -> Result<(), String> {
        let bar = ProgressBar::new_spinner();
        bar.set_style(
            ProgressStyle::with_template("{spinner} tuning [{elapsed}] {pos} shapes: {msg}")
                .map_err(|e| e.to_string())?,
        );
        let b = bar.clone();
        ctx.tuning().set_progress(Some(Box::new(move |key: &str| {
            b.inc(1);
            b.set_message(key.to_string());
        })));
        self.bar = Some(bar);
        Ok(())
    }

    fn finished(&mut self, ctx: &Context, _t: &Timings) -> Result<(), String> {
        ctx.tuning().set_progress(None);
        if let Some(bar) = self.bar.take() {
            bar.finish_and_clear();
        }
        self.counts = (ctx.tuning().tuned_count(), ctx.tuning().entries().len());
        for w in ctx.tuning().take_warnings() {
            eprintln!("{w}");
        }
        Ok(())
    }
}

pub fn run_with(config: &EngineConfig, a: &SampleArgs, hooks: &mut dyn Hooks) -> Result<(), String> {
    if let Some(c) = &a.category {
        if !CATEGORIES.contains(&c.as_str()) {
            return Err(format!("unknown category `{c}` (valid: {})", CATEGORIES.join(", ")));
        }
    }
    if a.steps == 0 || a.sdf_steps == 0 {
        return Err("--steps and --sdf-steps must be at least 1".into());
    }
    if !(a.guidance.is_finite() && a.guidance >= 0.0) {
        return Err(format!("--guidance {} must be a finite number >= 0", a.guidance));
    }
    if a.models.len() > 2 {
        return Err(format!("{} --model files given: at most two (one occupancy and one SDF model)", a.models.len()));
    }
    if a.models.len() == 1 && a.stage == "full" {
        return Err("one --model given: pass both stages (--model OCCUPANCY.safetensors --model SDF.safetensors), or none for the bundled model".into());
    }
    let opts = a.image.options(a.preview_view);
    opts.check().map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    // Removed when dropped; unique per process, so concurrent runs into one folder coexist.
    let probe = lasvk_engine::files::TempFile::new(&a.out.join(".las-vk-write-test"));
    std::fs::write(probe.path(), b"")
        .map_err(|e| format!("{}: output folder is not writable: {e}", a.out.display()))?;
    drop(probe);
    let bundled = a.models.is_empty();
    let files: Vec<ModelFile> = if bundled && a.sketch.given() {
        println!(
            "using the bundled sketch model (trained on procedural shapes' synthetic sketches; see models/README.md)"
        );
        lasvk_graph::bundled::sketch_models()?
    } else if bundled {
        println!("using the bundled model (trained on procedural shapes, not ShapeNet; see models/README.md)");
        lasvk_graph::bundled::models()?
    } else {
        a.models.iter().map(|p| ModelFile::open(p).map_err(|e| e.to_string())).collect::<Result<_, _>>()?
    };
    let ctx = Context::new(config).map_err(|e| e.to_string())?;
    for w in ctx.tuning().take_warnings() {
        eprintln!("{w}");
    }
    if a.preview || a.grid {
        a.image.check_device(&ctx)?;
    }
    hooks.started(&ctx)?;
    let occupancy_only = a.stage == "occupancy";
    if a.precision == Precision::F16 && !ctx.info().texel_f16 {
        return Err(format!("--precision f16: {} has no 16-bit float texel buffers (use f32)", ctx.info().name));
    }
    let models = if occupancy_only {
        Models::load_occupancy_with(&ctx, &files, a.precision)
    } else {
        Models::load_with(&ctx, &files, a.precision)
    };
    let models = models.map_err(|e| e.to_string())?;
    let (params, derived) = models.occupancy.bytes();
    println!(
        "weights on the device: occupancy U-Net {:.1} MB, and {:.1} MB derived at load (upsample convs folded; Winograd weights when tuning)",
        params as f64 / 1e6,
        derived as f64 / 1e6
    );
    let sketch = crate::sketch_input::request(&ctx, &a.sketch, &models, bundled)?;
    let req = Request {
        sketch,
        category: a.category.clone(),
        num: a.num,
        seed: a.seed,
        steps: a.steps,
        sdf_steps: a.sdf_steps,
        guidance: a.guidance,
        ddim: a.ddim,
        keep_all: a.keep_all,
        grid_frame: a.grid_frame,
        occupancy_only,
    };
    let style =
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} {elapsed}").unwrap().progress_chars("=> ");
    let warmup_style = ProgressStyle::with_template("{prefix:>10} {msg} {elapsed}").unwrap();
    if hooks.warmup_runs() > 0 {
        hooks.warming_up(&ctx);
    }
    for run in 0..hooks.warmup_runs() {
        let b = ProgressBar::new(1).with_style(warmup_style.clone()).with_prefix(format!("warm-up {}", run + 1));
        let mut quiet = |stage: &str, _: usize, _: usize| {
            b.set_message(stage.to_string());
            Ok(())
        };
        generate(&ctx, &models, &req, &mut quiet).map_err(|e| format!("warm-up run: {e}"))?;
        b.inc(1);
        b.finish();
    }
    hooks.warmed_up(&ctx);
    let mut bar: Option<(String, ProgressBar)> = None;
    let mut progress = |stage: &str, step: usize, total: usize| {
        if bar.as_ref().is_none_or(|(s, _)| s != stage) {
            hooks.stage(stage);
            if let Some((_, b)) = bar.take() {
                b.finish();
            }
            let b = ProgressBar::new(total as u64).with_style(style.clone()).with_prefix(stage.to_string());
            bar = Some((stage.to_string(), b));
        }
        if let Some((_, b)) = &bar {
            b.set_position(step as u64);
        }
        Ok(())
    };
    let (shapes, t) = generate(&ctx, &models, &req, &mut progress).map_err(|e| e.to_string())?;
    hooks.finished(&ctx, &t)?;
    if let Some((_, b)) = bar.take() {
        b.finish();
    }
    let peak = ctx.peak_memory();
    let name = a.category.clone().or_else(|| a.sketch.name()).unwrap_or_else(|| "shape".into());
    let mut images = Vec::new();
    for (i, s) in shapes.iter().enumerate() {
        let path: PathBuf = Path::new(&a.out).join(format!("{name}_{:04}_{i}.{}", a.seed, a.format));
        write_mesh(&s.mesh, &path)?;
        println!(
            "{}: {} cells, {} leaves, {} triangles; occupancy {:.1} s, handoff {:.2} s, sdf {:.1} s, mesh {:.2} s (batch of {}), peak GPU memory {:.0} MB",
            path.display(),
            s.cells,
            s.leaves,
            s.mesh.indices.len(),
            t.occupancy_s,
            t.handoff_s,
            t.sdf_s,
            t.mesh_s,
            shapes.len(),
            peak as f64 / 1e6
        );
        if a.preview || a.grid {
            let image = render_mesh(&ctx, &s.mesh, &opts)?;
            if a.preview {
                let png = path.with_extension("png");
                write_png(&image, &png)?;
                println!("{}: preview", png.display());
            }
            images.push(image);
        }
    }
    if a.grid {
        let png = Path::new(&a.out).join(format!("{name}_{:04}_grid.png", a.seed));
        write_png(&contact_sheet(&images, sheet_columns(images.len()), 8), &png)?;
        println!("{}: contact sheet of {} shapes", png.display(), images.len());
    }
    drop(models);
    ctx.shutdown().map_err(|e| e.to_string())
}
