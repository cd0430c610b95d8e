//! The whole generation: occupancy sampling, the GPU handoff (threshold, compaction, sparse
//! structure build), SDF sampling on the leaves, and a mesh per shape.

use std::time::Instant;

use crate::ops::sampler::OccupiedCells;
use lasvk_engine::sparse::SparseStructure;
use lasvk_engine::Context;

use crate::conditioning::{text_feature, UNCONDITIONAL};
use crate::error::{Error, Result};
use crate::mesh::grid::SdfGrid;
use crate::mesh::marching_cubes::marching_cubes;
use crate::mesh::Mesh;
use crate::model_file::ModelFile;
use crate::occupancy_unet::{OccupancyWeights, SketchSetup};
use crate::sampler::{OccupancySampler, SampleOptions, SdfSampler};
use crate::schedule::Schedule;
use crate::sdf_unet::{SdfUnetWeights, LEVELS};
use crate::weights::Precision;

/// What to generate.
#[derive(Clone, Debug)]
pub struct Request {
    /// Category for text-conditioned models; None for unconditional ones.
    pub category: Option<String>,
    pub num: usize,
    pub seed: u64,
    pub steps: usize,
    pub sdf_steps: usize,
    pub guidance: f32,
    pub ddim: bool,
    pub keep_all: bool,
    /// Leave the mesh in the grid's frame ([-1, 1]^3, the frame of the training data and of
    /// a sketch's camera) instead of centring it and scaling it to the unit sphere.
    pub grid_frame: bool,
    /// Stop after the occupancy stage and mesh the occupied voxels as cubes.
    pub occupancy_only: bool,
    /// The sketch condition (sketch-conditioned models).
    pub sketch: Option<SketchRequest>,
}

impl Default for Request {
    /// One shape, seed 0, the official 50 + 20 DDPM steps, guidance 1, no condition.
    fn default() -> Self {
        Request {
            category: None,
            num: 1,
            seed: 0,
            steps: 50,
            sdf_steps: 20,
            guidance: 1.0,
            ddim: false,
            keep_all: false,
            grid_frame: false,
            occupancy_only: false,
            sketch: None,
        }
    }
}

/// A sketch as the occupancy stage sees it.
#[derive(Clone, Debug)]
pub struct SketchRequest {
    /// (256, ViT width) patch features of the sketch (forward_features without the class token).
    pub features: Vec<f32>,
    /// The same for a white image: the guidance's unconditioned input.
    pub white: Vec<f32>,
    /// The sketch's camera, or None for view-agnostic attention.
    pub projection: Option<[[f64; 4]; 3]>,
    /// The view mask's radius in patches (official default 4).
    pub kernel_size: f32,
}

/// Both stages, loaded and checked against each other.
pub struct Models {
    pub occupancy: OccupancyWeights,
    /// None when only the occupancy stage was loaded (`Models::load_occupancy`).
    pub sdf: Option<SdfUnetWeights>,
    pub occ_schedule: Schedule,
    pub sdf_schedule: Schedule,
    pub sdf_base_size: usize,
    pub clip: f32,
    /// Sketch models trained with `elevation_zero`: the predefined views sit at elevation 0.
    pub elevation_zero: bool,
}

impl Models {
    /// Loads only the occupancy model of `files` (the coarse preview).
    pub fn load_occupancy(ctx: &Context, files: &[ModelFile]) -> Result<Self> {
        Self::load_occupancy_with(ctx, files, Precision::F32)
    }

    /// `load_occupancy` with a weight precision.
    pub fn load_occupancy_with(ctx: &Context, files: &[ModelFile], precision: Precision) -> Result<Self> {
        let occ = files
            .iter()
            .find(|m| m.stage == crate::model_file::Stage::Occupancy)
            .ok_or_else(|| Error::invalid("no occupancy model file given"))?;
        let schedule = occ.config.get("noise_schedule").map_or(Ok(Schedule::Linear), |s| s.parse())?;
        Ok(Models {
            occupancy: OccupancyWeights::from_model(ctx, occ, precision)?,
            sdf: None,
            occ_schedule: schedule,
            sdf_schedule: Schedule::Linear,
            sdf_base_size: 0,
            clip: 0.05,
            elevation_zero: elevation_zero(occ),
        })
    }

    /// Loads one occupancy and one SDF model file, in any order; rejects mismatched stages
    /// before any GPU work.
    pub fn load(ctx: &Context, files: &[ModelFile]) -> Result<Self> {
        Self::load_with(ctx, files, Precision::F32)
    }

    /// `load` with a weight precision (`Precision::F16`: convolution weights stored as f16).
    pub fn load_with(ctx: &Context, files: &[ModelFile], precision: Precision) -> Result<Self> {
        use crate::model_file::Stage;
        // Exactly one file per stage: the CLI (`--model` twice) and the C ABI (`count` 2)
        // accept the same sets, and a third file is never ignored silently.
        let occ = files.iter().find(|m| m.stage == Stage::Occupancy);
        let sdf = files.iter().find(|m| m.stage == Stage::Sdf);
        let (Some(occ), Some(sdf), 2) = (occ, sdf, files.len()) else {
            return Err(Error::invalid(format!(
                "exactly one occupancy and one SDF model file are needed, {} given (las-vk sample: --model twice)",
                files.len()
            )));
        };
        let image_size = occ.config_usize("image_size")?;
        let base_size = sdf.config_usize("base_size")?;
        if base_size != image_size {
            return Err(Error::invalid(format!(
                "the SDF model's base_size {base_size} does not match the occupancy grid {image_size}"
            )));
        }
        let schedule = |m: &ModelFile| -> Result<Schedule> {
            m.config.get("noise_schedule").map_or(Ok(Schedule::Linear), |s| s.parse())
        };
        let clip = sdf.config.get("sdf_clip_value").and_then(|v| v.parse().ok()).unwrap_or(0.05);
        Ok(Models {
            occupancy: OccupancyWeights::from_model(ctx, occ, precision)?,
            sdf: Some(SdfUnetWeights::from_model(ctx, sdf, precision)?),
            occ_schedule: schedule(occ)?,
            sdf_schedule: schedule(sdf)?,
            sdf_base_size: base_size,
            clip,
            elevation_zero: elevation_zero(occ),
        })
    }
}

/// Whether a sketch model was trained with `elevation_zero` (its predefined views at elevation 0).
pub fn elevation_zero(occ: &ModelFile) -> bool {
    occ.config
        .get("elevation_zero")
        .or_else(|| occ.info.get("elevation_zero"))
        .is_some_and(|v| v == "true" || v == "True" || v == "1")
}

/// One generated shape and what it took.
pub struct Shape {
    pub mesh: Mesh,
    pub cells: usize,
    pub leaves: usize,
}

/// Stage timings of a run.
#[derive(Default, Debug)]
pub struct Timings {
    pub occupancy_s: f64,
    pub handoff_s: f64,
    pub sdf_s: f64,
    pub mesh_s: f64,
}

/// Progress callbacks: (stage name, step, total); each stage first reports step 0 when it
/// begins ("occupancy", "handoff", "sdf", "mesh"). An error (`lasvk_engine::Error::Cancelled` to
/// cancel) stops the run after the current step and is returned by `generate`, wrapped in
/// `Error::Engine`.
pub type Progress<'a> = &'a mut dyn FnMut(&str, usize, usize) -> lasvk_engine::Result<()>;

/// Runs the whole pipeline for `req.num` shapes in one batch.
pub fn generate(
    ctx: &Context,
    models: &Models,
    req: &Request,
    progress: Progress<'_>,
) -> Result<(Vec<Shape>, Timings)> {
    if req.num == 0 {
        return Err(Error::invalid("--num must be at least 1"));
    }
    let cfg = &models.occupancy.config;
    let (cond, uncond) = match (&req.category, &req.sketch, cfg.text, cfg.sketch) {
        (Some(c), None, true, _) => {
            let f = text_feature(c)?;
            (Some(f.repeat(req.num)), Some(text_feature(UNCONDITIONAL)?))
        }
        (None, Some(s), _, true) => (Some(s.features.clone()), Some(s.white.clone())),
        (_, _, true, _) => return Err(Error::invalid("this occupancy model is text-conditioned: give --category")),
        (_, _, _, true) => return Err(Error::invalid("this occupancy model is sketch-conditioned: give --sketch")),
        (Some(c), _, false, false) => {
            return Err(Error::invalid(format!("this occupancy model is unconditional: --category {c} cannot be used")))
        }
        (None, Some(_), false, false) => {
            return Err(Error::invalid("this occupancy model is not sketch-conditioned: --sketch cannot be used"))
        }
        (None, None, false, false) => (None, None),
    };
    let mut t = Timings::default();
    let t0 = Instant::now();
    progress("occupancy", 0, req.steps)?;
    let occ = match &req.sketch {
        Some(s) => {
            let setup = SketchSetup { kernel_size: s.kernel_size, masked: s.projection.is_some() };
            let sampler = OccupancySampler::with_sketch(ctx, &models.occupancy, req.num, req.guidance, setup)?;
            if let Some(p) = &s.projection {
                sampler.set_projection(ctx, p)?;
            }
            sampler
        }
        None => OccupancySampler::new(ctx, &models.occupancy, req.num, req.guidance)?,
    };
    let opts = SampleOptions { steps: req.steps, schedule: models.occ_schedule, seed: req.seed };
    occ.run(ctx, &opts, cond.as_deref(), uncond.as_deref(), |s| progress("occupancy", s, req.steps))?;
    t.occupancy_s = t0.elapsed().as_secs_f64();
    let r = cfg.image_size;
    if req.occupancy_only {
        let t0 = Instant::now();
        progress("mesh", 0, req.num)?;
        let x = occ.final_x(ctx)?;
        let r3 = r * r * r;
        let shapes = (0..req.num)
            .map(|b| {
                let occupied: Vec<bool> = x[b * r3..(b + 1) * r3].iter().map(|&v| v > 0.0).collect();
                let cells = occupied.iter().filter(|&&o| o).count();
                progress("mesh", b + 1, req.num)?;
                Ok(Shape { mesh: crate::mesh::cubes::occupancy_cubes(&occupied, r), cells, leaves: 0 })
            })
            .collect::<Result<_>>()?;
        t.mesh_s = t0.elapsed().as_secs_f64();
        return Ok((shapes, t));
    }

    let t0 = Instant::now();
    progress("handoff", 0, 1)?;
    let handoff = OccupiedCells::new(ctx, req.num, r)?;
    let x = occ.forward.x.rows(0, req.num)?;
    let mut rec = ctx.recorder("handoff");
    handoff.record(&mut rec, &x)?;
    rec.finish()?.run()?;
    let cells = handoff
        .cells(ctx)?
        .ok_or_else(|| Error::invalid("the occupancy stage produced no occupied cell: nothing to mesh"))?;
    let s = SparseStructure::build(ctx, &cells, r, req.num, LEVELS)?;
    drop(occ);
    t.handoff_s = t0.elapsed().as_secs_f64();
    progress("handoff", 1, 1)?;

    let t0 = Instant::now();
    progress("sdf", 0, req.sdf_steps)?;
    let sdf_w = models.sdf.as_ref().ok_or_else(|| Error::invalid("no SDF model loaded"))?;
    let sdf = SdfSampler::new(ctx, sdf_w, &s)?;
    // Another Philox key for the second stage, so its noise is independent of the first's.
    let sdf_opts =
        SampleOptions { steps: req.sdf_steps, schedule: models.sdf_schedule, seed: req.seed ^ 0x5DF0_5DF0_5DF0_5DF0 };
    sdf.run(ctx, &sdf_opts, req.ddim, |st| progress("sdf", st, req.sdf_steps))?;
    let values = sdf.leaves(ctx)?;
    t.sdf_s = t0.elapsed().as_secs_f64();

    let t0 = Instant::now();
    progress("mesh", 0, req.num)?;
    let coords = ctx.read_u32(&s.levels[0].coords)?;
    let cell_counts = ctx.read_u32(&cells)?;
    let mut shapes = Vec::new();
    for b in 0..req.num {
        let leaves = coords
            .chunks_exact(4)
            .zip(&values)
            .filter(|(c, _)| c[0] as usize == b)
            .map(|(c, &v)| ([c[1], c[2], c[3]], v));
        let grid = SdfGrid::from_leaves(2 * models.sdf_base_size, leaves, models.clip);
        let mut mesh = marching_cubes(&grid);
        if !req.keep_all {
            mesh = mesh.largest_component();
        }
        if !req.grid_frame {
            mesh.normalise();
        }
        let ncells = cell_counts.chunks_exact(4).filter(|c| c[0] as usize == b).count();
        shapes.push(Shape { mesh, cells: ncells, leaves: s.levels[0].sample_rows[b] });
        progress("mesh", b + 1, req.num)?;
    }
    t.mesh_s = t0.elapsed().as_secs_f64();
    Ok((shapes, t))
}
