//! `las-vk sample`: generate meshes with an occupancy and an SDF model.

use std::path::{Path, PathBuf};

pub mod record;
pub mod seeds;

use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::mesh::export::write_mesh;
use lasvk_graph::model_file::ModelFile;
use lasvk_graph::pipeline::{generate, Models, Request, Timings};
use lasvk_graph::weights::Precision;

use crate::args::{Category, MeshFormat, PrecisionArg, Stage};
use crate::error::{CliError, Result};
use crate::preview::{contact_sheet, render_mesh, sheet_columns, write_png};
use crate::render::ImageArgs;
use record::{ModelHash, Settings, ShapeRecord, Times};
use seeds::{Seeds, Shard, ShardSpec};

#[derive(Args, Clone)]
pub struct SampleArgs {
    /// Shape category (text-conditioned models).
    #[arg(long, value_enum)]
    category: Option<Category>,
    /// Model files, once per stage (at most two) (occupancy and SDF; each file's metadata says its stage).
    /// Default: the bundled model (trained on procedural shapes; see models/README.md), or
    /// with --sketch / --mix the bundled sketch model.
    #[arg(long = "model", value_name = "FILE", num_args = 1, action = clap::ArgAction::Append)]
    models: Vec<PathBuf>,
    /// Shapes to generate in one batch from --seed (files `<name>_<seed>_<i>.<format>`).
    #[arg(long, default_value_t = 1, value_parser = crate::bounds::count(1, crate::bounds::MAX_NUM), conflicts_with = "seeds")]
    num: usize,
    /// Seed of the --num batch.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    seed: u64,
    /// One shape per seed, each its own batch of one (so a shape depends only on its seed):
    /// A..B (inclusive) or a list 1,5,9; files `<name>_<seed>.<format>`.
    #[arg(long, value_name = "A..B|LIST")]
    seeds: Option<Seeds>,
    /// Make only the seeds s of --seeds with s mod K == I (shard I of K, from 0), so that K
    /// processes share one request; `auto/K` takes I from SLURM_ARRAY_TASK_ID or
    /// JOB_COMPLETION_INDEX. The manifest is then `manifest.shard-I-of-K.jsonl`.
    #[arg(long, value_name = "I/K", requires = "seeds")]
    shard: Option<ShardSpec>,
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
    #[arg(long, value_enum, default_value_t = PrecisionArg::F32)]
    precision: PrecisionArg,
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
    #[arg(long, value_enum, default_value_t = Stage::Full)]
    stage: Stage,
    /// Output folder (meshes, their `.json` settings records, manifest.jsonl).
    #[arg(short, long, default_value = "samples")]
    out: PathBuf,
    /// Mesh format.
    #[arg(long, value_enum, default_value_t = MeshFormat::Glb)]
    format: MeshFormat,
    /// Also render each mesh to a PNG next to it (shaded, by the engine).
    #[arg(long)]
    preview: bool,
    /// Also write a contact sheet of all shapes (`<name>_<seed>_grid.png`; with --seeds
    /// `<name>_<first>-<last>_grid.png`).
    #[arg(long)]
    grid: bool,
    /// Camera of --preview and --grid: three-quarter, front, back, side, top, or
    /// AZIMUTH,ELEVATION (as `render --camera`).
    #[arg(long, default_value = "three-quarter", value_name = "CAMERA")]
    preview_camera: lasvk_graph::render::View,
    /// Print one JSON object per shape on stdout (the settings record; other output goes to
    /// stderr). With `profile`: the profile summary as one JSON object instead.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    image: ImageArgs,
    #[command(flatten)]
    sketch: crate::sketch_input::SketchArgs,
}

impl SampleArgs {
    pub fn json(&self) -> bool {
        self.json
    }

    pub fn seeds_given(&self) -> bool {
        self.seeds.is_some()
    }
}

/// What `las-vk profile` adds to a sampling run.
pub trait Hooks {
    /// The context exists (nothing has run yet).
    fn started(&mut self, _ctx: &Context) -> Result<()> {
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
    fn finished(&mut self, _ctx: &Context, _t: &Timings) -> Result<()> {
        Ok(())
    }
    /// Whether `--json` prints the shapes' records (`profile --json` prints its summary instead).
    fn shape_json(&self) -> bool {
        true
    }
}

struct NoHooks;
impl Hooks for NoHooks {}

pub fn run(config: &EngineConfig, a: &SampleArgs) -> Result<()> {
    run_with(config, a, &mut NoHooks)
}

/// `las-vk tune`: records the request's graphs with tuning on, so that every tuned op of it is
/// timed now and its choice written to the tuning file; the request runs one step a stage into
/// a temporary folder, which is removed.
pub fn tune(config: &EngineConfig, a: &SampleArgs) -> Result<()> {
    let mut config = config.clone();
    config.tuning.mode = Some(lasvk_engine::tuning::TuneMode::Tune);
    let Some(path) = config.tuning.path.clone() else {
        return Err("las-vk tune: no tuning file (give --tuning-file, or set HOME or XDG_CACHE_HOME)".into());
    };
    let dir = std::env::temp_dir().join(format!("las-vk-tune-{}", std::process::id()));
    let mut a = a.clone();
    (a.steps, a.sdf_steps, a.preview, a.grid, a.out, a.json) = (1, 1, false, false, dir.clone(), false);
    // Every seed of --seeds runs as a batch of one: one of them tunes them all.
    if let Some(first) = a.seeds.as_ref().and_then(|s| s.0.first().copied()) {
        (a.seeds, a.shard) = (Some(Seeds(vec![first])), None);
    }
    let mut hooks = TuneHooks { bar: None, counts: (0, 0) };
    let result = run_with(&config, &a, &mut hooks);
    let _ = std::fs::remove_dir_all(&dir);
    result?;
    let (tuned, total) = hooks.counts;
    crate::say!("tuned {tuned} new op shapes; {total} choices in {}", path.display());
    Ok(())
}

/// Shows each op shape as the tuner starts timing it; counts the choices at the end.
struct TuneHooks {
    bar: Option<ProgressBar>,
    counts: (usize, usize),
}

impl Hooks for TuneHooks {
    fn started(&mut self, ctx: &Context) -> Result<()> {
        let bar = crate::ui::spinner(ProgressStyle::with_template("{spinner} tuning [{elapsed}] {pos} shapes: {msg}")?);
        let b = bar.clone();
        ctx.tuning().set_progress(Some(Box::new(move |key: &str| {
            b.inc(1);
            b.set_message(key.to_string());
        })));
        self.bar = Some(bar);
        Ok(())
    }

    fn finished(&mut self, ctx: &Context, _t: &Timings) -> Result<()> {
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

/// The batches of a request: (seed, shapes). `--seeds`: one shape per seed of the shard.
fn batches(a: &SampleArgs, shard: Option<Shard>) -> Vec<(u64, usize)> {
    match (&a.seeds, shard) {
        (Some(seeds), Some(s)) => ShardSpec::select(s, seeds).into_iter().map(|v| (v, 1)).collect(),
        (Some(seeds), None) => seeds.0.iter().map(|&v| (v, 1)).collect(),
        (None, _) => vec![(a.seed, a.num)],
    }
}

/// The model files of a request and their hashes.
fn model_files(a: &SampleArgs) -> Result<(Vec<ModelFile>, Vec<ModelHash>)> {
    if a.models.is_empty() && a.sketch.given() {
        crate::say!(
            "using the bundled sketch model (trained on procedural shapes' synthetic sketches; see models/README.md)"
        );
        return Ok((lasvk_graph::bundled::sketch_models()?, ModelHash::bundled_sketch()));
    }
    if a.models.is_empty() {
        crate::say!("using the bundled model (trained on procedural shapes, not ShapeNet; see models/README.md)");
        return Ok((lasvk_graph::bundled::models()?, ModelHash::bundled_category()));
    }
    let files: Vec<ModelFile> = a.models.iter().map(|p| ModelFile::open(p)).collect::<Result<_, _>>()?;
    let mut hashes: Vec<ModelHash> =
        a.models.iter().zip(&files).map(|(p, m)| ModelHash::of_file(m.stage.name(), p)).collect::<Result<_, _>>()?;
    if let Some(vit) = a.sketch.vit_file() {
        hashes.push(ModelHash::of_file("vit", vit)?);
    }
    Ok((files, hashes))
}

pub fn run_with(config: &EngineConfig, a: &SampleArgs, hooks: &mut dyn Hooks) -> Result<()> {
    if !(a.guidance.is_finite() && a.guidance >= 0.0) {
        return Err(format!("--guidance {} must be a finite number >= 0", a.guidance).into());
    }
    if a.models.len() > 2 {
        return Err(
            format!("{} --model files given: at most two (one occupancy and one SDF model)", a.models.len()).into()
        );
    }
    if a.models.len() == 1 && a.stage == Stage::Full {
        return Err("one --model given: pass both stages (--model OCCUPANCY.safetensors --model SDF.safetensors), or none for the bundled model".into());
    }
    let shard = a.shard.map(|s| s.resolve(|n| std::env::var(n).ok())).transpose()?;
    let batches = batches(a, shard);
    let json = a.json && hooks.shape_json();
    if json {
        crate::ui::summary_to_stderr();
    }
    let opts = a.image.options(a.preview_camera);
    opts.check()?;
    std::fs::create_dir_all(&a.out).map_err(|e| CliError::io(&a.out, e))?;
    // Removed when dropped; unique per process, so concurrent runs into one folder coexist.
    let probe = lasvk_engine::files::TempFile::new(&a.out.join(".las-vk-write-test"));
    std::fs::write(probe.path(), b"")
        .map_err(|e| format!("{}: output folder is not writable: {e}", a.out.display()))?;
    drop(probe);
    let Some(&(first_seed, first_num)) = batches.first() else {
        let s = shard.map_or_else(String::new, |s| format!("shard {s}: "));
        crate::say!("{s}no seed of --seeds falls in this shard: nothing to make");
        return Ok(());
    };
    let bundled = a.models.is_empty();
    let (files, hashes) = model_files(a)?;
    let ctx = Context::new(config)?;
    for w in ctx.tuning().take_warnings() {
        eprintln!("{w}");
    }
    if a.preview || a.grid {
        a.image.check_device(&ctx)?;
    }
    hooks.started(&ctx)?;
    let occupancy_only = a.stage == Stage::Occupancy;
    let precision = a.precision.precision();
    if precision == Precision::F16 && !ctx.info().texel_f16 {
        return Err(format!("--precision f16: {} has no 16-bit float texel buffers (use f32)", ctx.info().name).into());
    }
    let models = if occupancy_only {
        Models::load_occupancy_with(&ctx, &files, precision)
    } else {
        Models::load_with(&ctx, &files, precision)
    };
    let models = models?;
    let (params, derived) = models.occupancy.bytes();
    crate::say!(
        "weights on the device: occupancy U-Net {:.1} MB, and {:.1} MB derived at load (upsample convs folded; Winograd weights where the built-in table or the tuner uses them)",
        params as f64 / 1e6,
        derived as f64 / 1e6
    );
    let sketch = crate::sketch_input::request(&ctx, &a.sketch, &models, bundled)?;
    let mut req = Request {
        sketch,
        category: a.category.map(|c| c.name().to_string()),
        num: first_num,
        seed: first_seed,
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
        let b = crate::ui::bar(1, warmup_style.clone()).with_prefix(format!("warm-up {}", run + 1));
        let mut stage_only = |stage: &str, _: usize, _: usize| {
            b.set_message(stage.to_string());
            Ok(())
        };
        generate(&ctx, &models, &req, &mut stage_only).map_err(|e| CliError::context("warm-up run", e))?;
        b.inc(1);
        b.finish();
    }
    hooks.warmed_up(&ctx);
    let name = a.category.map(|c| c.name().to_string()).or_else(|| a.sketch.name()).unwrap_or_else(|| "shape".into());
    let settings = Settings {
        steps: a.steps,
        sdf_steps: a.sdf_steps,
        guidance: a.guidance,
        ddim: a.ddim,
        precision: a.precision,
        stage: a.stage,
        keep_all: a.keep_all,
        grid_frame: a.grid_frame,
        format: a.format.extension(),
    };
    let manifest = record::manifest_path(&a.out, shard);
    let device = ctx.info().name.clone();
    let mut images = Vec::new();
    for &(seed, num) in &batches {
        (req.seed, req.num) = (seed, num);
        let mut bar: Option<(String, ProgressBar)> = None;
        let mut progress = |stage: &str, step: usize, total: usize| {
            if bar.as_ref().is_none_or(|(s, _)| s != stage) {
                hooks.stage(stage);
                if let Some((_, b)) = bar.take() {
                    b.finish();
                }
                let b = crate::ui::bar(total as u64, style.clone()).with_prefix(stage.to_string());
                bar = Some((stage.to_string(), b));
            }
            if let Some((_, b)) = &bar {
                b.set_position(step as u64);
            }
            Ok(())
        };
        let (shapes, t) = generate(&ctx, &models, &req, &mut progress)?;
        hooks.finished(&ctx, &t)?;
        if let Some((_, b)) = bar.take() {
            b.finish();
        }
        let peak = ctx.peak_memory();
        for (i, s) in shapes.iter().enumerate() {
            let ext = a.format.extension();
            let file = if a.seeds.is_some() {
                format!("{name}_{seed:04}.{ext}")
            } else {
                format!("{name}_{seed:04}_{i}.{ext}")
            };
            let path: PathBuf = Path::new(&a.out).join(file);
            write_mesh(&s.mesh, &path)?;
            crate::say!(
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
            let mut preview = None;
            if a.preview || a.grid {
                let image = render_mesh(&ctx, &s.mesh, &opts)?;
                if a.preview {
                    let png = path.with_extension("png");
                    write_png(&image, &png)?;
                    crate::say!("{}: preview", png.display());
                    preview = Some(png.display().to_string());
                }
                images.push(image);
            }
            let record = ShapeRecord {
                las_vk_version: env!("CARGO_PKG_VERSION"),
                file: path.display().to_string(),
                preview,
                seed,
                index: i,
                batch_size: shapes.len(),
                shard: shard.map(|s| s.to_string()),
                category: a.category.map(Category::name),
                sketch: a.sketch.record(),
                settings: settings.clone(),
                models: hashes.clone(),
                device: device.clone(),
                triangles: s.mesh.indices.len(),
                vertices: s.mesh.positions.len(),
                cells: s.cells,
                leaves: s.leaves,
                times_s: Times { occupancy: t.occupancy_s, handoff: t.handoff_s, sdf: t.sdf_s, mesh: t.mesh_s },
            };
            let line = record.line()?;
            crate::output::write_atomic(&ShapeRecord::sidecar_path(&path), format!("{line}\n").as_bytes())?;
            record::append_line(&manifest, &line)?;
            if json {
                println!("{line}");
            }
        }
    }
    if a.grid {
        let stem = match batches.as_slice() {
            [_] if a.seeds.is_none() => format!("{first_seed:04}"),
            _ => format!("{first_seed:04}-{:04}", batches.last().map_or(first_seed, |b| b.0)),
        };
        let png = Path::new(&a.out).join(format!("{name}_{stem}_grid.png"));
        write_png(&contact_sheet(&images, sheet_columns(images.len()), 8), &png)?;
        crate::say!("{}: contact sheet of {} shapes", png.display(), images.len());
    }
    drop(models);
    Ok(ctx.shutdown()?)
}
