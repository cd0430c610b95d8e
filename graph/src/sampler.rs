//! The official samplers (docs/spec-notes.md section 6) on the GPU. Each stage records three
//! graphs once (initial noise, denoiser forward, step update) and replays them; the host only
//! writes the per-step values (log-SNR, coefficients) into small device tensors. Noise is
//! Philox with counter (element, step): the same seed gives the same result on the same device.
//!
//! Occupancy: self-conditioning on the previous x0, sign truncation below t = 0.7, optional
//! classifier-free guidance with both branches batched into one forward (skipped when w = 1,
//! which gives the identical result). SDF: x0 clamped to [-1, 1], no self-conditioning,
//! DDPM or DDIM.

use crate::ops::sampler::{diffusion_step, gaussian_noise, NoiseSource, StepKind, StepParams};
use lasvk_engine::transfer::StagedWrites;
use lasvk_engine::{CommandGraph, Context, DType, Tensor};

use crate::error::{Error, Result};

use crate::occupancy_unet::{OccupancyForward, OccupancyWeights, SketchSetup, TEXT_DIM};
use crate::schedule::{Schedule, Step};
use crate::sdf_unet::{SdfUnetForward, SdfUnetWeights};
use lasvk_engine::sparse::SparseStructure;

/// The Philox counter word of the initial noise (steps use 0, 1, ...).
pub const INITIAL_NOISE_TAG: u32 = u32::MAX;

/// Options of one sampling run.
#[derive(Clone, Copy, Debug)]
pub struct SampleOptions {
    pub steps: usize,
    pub schedule: Schedule,
    pub seed: u64,
}

fn check_steps(steps: usize) -> Result<()> {
    if steps == 0 {
        return Err(Error::invalid("steps must be at least 1"));
    }
    Ok(())
}

/// Injected noise needs an injecting sampler and steps + 1 arrays.
fn check_noise(noise: Option<InjectedNoise<'_>>, injected: Option<&Tensor>, steps: usize) -> Result<()> {
    match (noise, injected) {
        (None, _) => Ok(()),
        (Some(_), None) => Err(Error::invalid("this sampler was not built for injected noise")),
        (Some(n), Some(t)) if n.len() != steps + 1 || n.iter().any(|v| v.len() != t.len()) => Err(Error::invalid(
            format!("injected noise: expected {} arrays of {} values (initial + one per step)", steps + 1, t.len()),
        )),
        _ => Ok(()),
    }
}

fn step_params(step: &Step, index: usize, seed: u64, guidance: f32, truncate: bool) -> StepParams {
    StepParams {
        x_coef: step.x_coef as f32,
        x0_coef: step.x0_coef as f32,
        noise_std: step.noise_std as f32,
        guidance,
        truncate,
        seed,
        step: index as u32,
    }
}

/// Graphs and buffers of the occupancy stage for `batch` shapes.
pub struct OccupancySampler {
    pub forward: OccupancyForward,
    pub batch: usize,
    pub guidance: f32,
    guided: bool,
    init: CommandGraph,
    step: CommandGraph,
    noise_params: Tensor,
    /// The step noise written by the host (`with_injected_noise`).
    injected: Option<Tensor>,
    /// The per-step log-SNR and step parameters, uploaded together (one submission a step).
    per_step: StagedWrites,
}

/// Noise replayed from a reference run: `[initial, step 0, step 1, ...]`, each one value per
/// element of the (first-half) sample.
pub type InjectedNoise<'a> = &'a [Vec<f32>];

impl OccupancySampler {
    /// `guidance` w: the unconditioned branch is batched in only when w != 1.
    pub fn new(ctx: &Context, w: &OccupancyWeights, batch: usize, guidance: f32) -> Result<Self> {
        Self::build(ctx, w, batch, guidance, false, SketchSetup::default())
    }

    /// A sketch model's sampler: `setup` gives the view mask's kernel size, or no mask
    /// (view-agnostic). The guidance branch uses the white-image feature.
    pub fn with_sketch(
        ctx: &Context,
        w: &OccupancyWeights,
        batch: usize,
        guidance: f32,
        setup: SketchSetup,
    ) -> Result<Self> {
        if !w.config.sketch {
            return Err(Error::invalid("this occupancy model is not sketch-conditioned"));
        }
        Self::build(ctx, w, batch, guidance, false, setup)
    }

    /// The camera of the sketch (sketch models with a view mask): one 3x4 projection for
    /// every sample of the batch.
    pub fn set_projection(&self, ctx: &Context, projection: &[[f64; 4]; 3]) -> Result<()> {
        let Some(p) = self.forward.sketch.as_ref().and_then(|s| s.projection.as_ref()) else {
            return Err(Error::invalid("this sampler has no view mask (not a sketch model, or built without one)"));
        };
        let one: Vec<f32> = projection.iter().flatten().map(|&v| v as f32).collect();
        Ok(ctx.write(p, &one.repeat(p.shape[0]))?)
    }

    /// As `new`, but every noise value comes from the caller (`run_injected`), to replay a
    /// reference run's noise exactly.
    pub fn with_injected_noise(ctx: &Context, w: &OccupancyWeights, batch: usize, guidance: f32) -> Result<Self> {
        Self::build(ctx, w, batch, guidance, true, SketchSetup::default())
    }

    fn build(
        ctx: &Context,
        w: &OccupancyWeights,
        batch: usize,
        guidance: f32,
        inject: bool,
        setup: SketchSetup,
    ) -> Result<Self> {
        if !(guidance.is_finite() && guidance >= 0.0) {
            return Err(Error::invalid(format!("guidance {guidance} must be a finite number >= 0")));
        }
        // At w = 1 the guided prediction is the conditional one: the other branch is skipped
        // (the official sketch sampler computes it anyway; the result differs by rounding).
        let guided = (w.config.text || w.config.sketch) && guidance != 1.0;
        let halves = if guided { 2 } else { 1 };
        let forward = OccupancyForward::record_with(ctx, w, halves * batch, setup)?;
        let params = ctx.tensor(&[8], DType::U32, "occupancy step params")?;
        let noise_params = ctx.tensor(&[3], DType::U32, "occupancy noise params")?;
        let mut rec = ctx.recorder("occupancy init");
        gaussian_noise(&mut rec, &noise_params, &forward.x, halves)?;
        rec.fill(&forward.self_cond.view, 0)?;
        let init = rec.finish()?;
        let r = w.config.image_size;
        let injected = inject.then(|| ctx.tensor(&[batch * r * r * r], DType::F32, "injected noise")).transpose()?;
        let mut rec = ctx.recorder("occupancy step");
        let kind = StepKind { guided, clamp: false };
        let noise = injected.as_ref().map_or(NoiseSource::Philox, NoiseSource::Injected);
        diffusion_step(&mut rec, kind, &params, &forward.x, &forward.output, Some(&forward.self_cond), noise)?;
        let step = rec.finish()?;
        let per_step = ctx.staged_writes(&[&forward.log_snr, &params], "occupancy per-step values")?;
        Ok(OccupancySampler { forward, batch, guidance, guided, init, step, noise_params, injected, per_step })
    }

    /// Runs the whole occupancy sampler. `cond` holds one 768-value text feature per shape
    /// (text models), `uncond` the unconditioned feature; `progress(step)` after each step
    /// (an error from it, such as `lasvk_engine::Error::Cancelled`, stops the run).
    /// The final sample stays on the GPU in `forward.x` (first `batch` rows).
    pub fn run(
        &self,
        ctx: &Context,
        opts: &SampleOptions,
        cond: Option<&[f32]>,
        uncond: Option<&[f32]>,
        progress: impl FnMut(usize) -> lasvk_engine::Result<()>,
    ) -> Result<()> {
        self.run_inner(ctx, opts, cond, uncond, None, progress)
    }

    /// `run` with the noise of a reference run (needs `with_injected_noise`).
    pub fn run_injected(
        &self,
        ctx: &Context,
        opts: &SampleOptions,
        cond: Option<&[f32]>,
        uncond: Option<&[f32]>,
        noise: InjectedNoise<'_>,
    ) -> Result<()> {
        self.run_inner(ctx, opts, cond, uncond, Some(noise), |_| Ok(()))
    }

    fn run_inner(
        &self,
        ctx: &Context,
        opts: &SampleOptions,
        cond: Option<&[f32]>,
        uncond: Option<&[f32]>,
        noise: Option<InjectedNoise<'_>>,
        mut progress: impl FnMut(usize) -> lasvk_engine::Result<()>,
    ) -> Result<()> {
        check_steps(opts.steps)?;
        check_noise(noise, self.injected.as_ref(), opts.steps)?;
        if let Some(text) = &self.forward.text {
            let cond = cond.ok_or_else(|| Error::invalid("a text-conditioned model needs a condition"))?;
            if cond.len() != self.batch * TEXT_DIM {
                return Err(Error::invalid(format!(
                    "condition has {} values, expected {}",
                    cond.len(),
                    self.batch * TEXT_DIM
                )));
            }
            let mut all = cond.to_vec();
            if self.guided {
                let u = uncond.ok_or_else(|| Error::invalid("guidance needs the unconditioned feature"))?;
                for _ in 0..self.batch {
                    all.extend_from_slice(u);
                }
            }
            ctx.write(text, &all)?;
        } else if let Some(sketch) = &self.forward.sketch {
            // cond: the patch features of each sample (or one sketch for all); uncond: the
            // white image's.
            let per = sketch.features.len() / sketch.features.shape[0];
            let cond = cond.ok_or_else(|| Error::invalid("a sketch-conditioned model needs sketch features"))?;
            let mut all = match cond.len() {
                n if n == per => cond.repeat(self.batch),
                n if n == per * self.batch => cond.to_vec(),
                n => {
                    return Err(Error::invalid(format!(
                        "sketch features have {n} values, expected {per} (one sketch) or {} (one per shape)",
                        per * self.batch
                    )))
                }
            };
            if self.guided {
                let u = uncond.ok_or_else(|| Error::invalid("guidance needs the white-image feature"))?;
                if u.len() != per {
                    return Err(Error::invalid(format!(
                        "the white-image feature has {} values, expected {per}",
                        u.len()
                    )));
                }
                all.extend(u.repeat(self.batch));
            }
            ctx.write(&sketch.features, &all)?;
        }
        ctx.upload_u32_into(&self.noise_params, &[opts.seed as u32, (opts.seed >> 32) as u32, INITIAL_NOISE_TAG])?;
        self.init.run()?;
        if let Some(noise) = noise {
            let halves = if self.guided { 2 } else { 1 };
            ctx.write(&self.forward.x, &noise[0].repeat(halves))?;
        }
        let rows = self.forward.log_snr.len();
        for (i, s) in opts.schedule.steps(opts.steps).iter().enumerate() {
            if let (Some(noise), Some(t)) = (noise, &self.injected) {
                ctx.write(t, &noise[i + 1])?;
            }
            self.per_step.set_f32(0, &vec![s.log_snr as f32; rows])?;
            self.per_step.set_u32(1, &step_params(s, i, opts.seed, self.guidance, s.t < 0.7).words())?;
            self.per_step.run()?;
            self.forward.graph.run()?;
            self.step.run()?;
            progress(i + 1)?;
        }
        Ok(())
    }

    /// The final sample (batch x R^3), read back (tests and the coarse preview).
    pub fn final_x(&self, ctx: &Context) -> Result<Vec<f32>> {
        let mut x = ctx.read(&self.forward.x)?;
        x.truncate(x.len() / if self.guided { 2 } else { 1 });
        Ok(x)
    }
}

/// Graphs of the SDF stage over one sparse structure.
pub struct SdfSampler {
    pub forward: SdfUnetForward,
    init: CommandGraph,
    step: CommandGraph,
    noise_params: Tensor,
    injected: Option<Tensor>,
    /// The per-step log-SNR and step parameters, uploaded together (one submission a step).
    per_step: StagedWrites,
}

impl SdfSampler {
    pub fn new(ctx: &Context, w: &SdfUnetWeights, s: &SparseStructure) -> Result<Self> {
        Self::build(ctx, w, s, false)
    }

    /// As `new`, with the noise from the caller (`run_injected`).
    pub fn with_injected_noise(ctx: &Context, w: &SdfUnetWeights, s: &SparseStructure) -> Result<Self> {
        Self::build(ctx, w, s, true)
    }

    fn build(ctx: &Context, w: &SdfUnetWeights, s: &SparseStructure, inject: bool) -> Result<Self> {
        let forward = SdfUnetForward::record(ctx, w, s)?;
        let params = ctx.tensor(&[8], DType::U32, "sdf step params")?;
        let noise_params = ctx.tensor(&[3], DType::U32, "sdf noise params")?;
        let mut rec = ctx.recorder("sdf init");
        gaussian_noise(&mut rec, &noise_params, &forward.input, 1)?;
        let init = rec.finish()?;
        let injected = inject.then(|| ctx.tensor(&[s.levels[0].count], DType::F32, "injected noise")).transpose()?;
        let mut rec = ctx.recorder("sdf step");
        let noise = injected.as_ref().map_or(NoiseSource::Philox, NoiseSource::Injected);
        let kind = StepKind { guided: false, clamp: true };
        diffusion_step(&mut rec, kind, &params, &forward.input, &forward.output, None, noise)?;
        let step = rec.finish()?;
        let per_step = ctx.staged_writes(&[&forward.log_snr, &params], "sdf per-step values")?;
        Ok(SdfSampler { forward, init, step, noise_params, injected, per_step })
    }

    /// Runs the SDF sampler (DDPM, or DDIM with `ddim`); the leaf values stay in
    /// `forward.input` (leaves, 1), in the structure's row order.
    pub fn run(
        &self,
        ctx: &Context,
        opts: &SampleOptions,
        ddim: bool,
        progress: impl FnMut(usize) -> lasvk_engine::Result<()>,
    ) -> Result<()> {
        self.run_inner(ctx, opts, ddim, None, progress)
    }

    /// `run` with the noise of a reference run, in the structure's row order (needs
    /// `with_injected_noise`).
    pub fn run_injected(
        &self,
        ctx: &Context,
        opts: &SampleOptions,
        ddim: bool,
        noise: InjectedNoise<'_>,
    ) -> Result<()> {
        self.run_inner(ctx, opts, ddim, Some(noise), |_| Ok(()))
    }

    fn run_inner(
        &self,
        ctx: &Context,
        opts: &SampleOptions,
        ddim: bool,
        noise: Option<InjectedNoise<'_>>,
        mut progress: impl FnMut(usize) -> lasvk_engine::Result<()>,
    ) -> Result<()> {
        check_steps(opts.steps)?;
        check_noise(noise, self.injected.as_ref(), opts.steps)?;
        ctx.upload_u32_into(&self.noise_params, &[opts.seed as u32, (opts.seed >> 32) as u32, INITIAL_NOISE_TAG])?;
        self.init.run()?;
        if let Some(noise) = noise {
            ctx.write(&self.forward.input, &noise[0])?;
        }
        let rows = self.forward.log_snr.len();
        let steps = opts.schedule.steps(opts.steps);
        for (i, s) in steps.iter().enumerate() {
            if let (Some(noise), Some(t)) = (noise, &self.injected) {
                ctx.write(t, &noise[i + 1])?;
            }
            let s = if ddim { opts.schedule.ddim_step(s.t, s.t_next) } else { *s };
            self.per_step.set_f32(0, &vec![s.log_snr as f32; rows])?;
            self.per_step.set_u32(1, &step_params(&s, i, opts.seed, 1.0, false).words())?;
            self.per_step.run()?;
            self.forward.graph.run()?;
            self.step.run()?;
            progress(i + 1)?;
        }
        Ok(())
    }

    /// The final leaf values, read back.
    pub fn leaves(&self, ctx: &Context) -> Result<Vec<f32>> {
        Ok(ctx.read(&self.forward.input)?)
    }
}
