//! Sampler kernels (`glsl/sampler/`): the per-step update with guidance, clamping, sign
//! truncation and Philox noise; the initial noise; and the occupancy -> SDF handoff (occupied
//! voxels compacted into cells on the GPU).

use lasvk_engine::kernels::slots;
use lasvk_engine::ops::scan::{Scan, SCAN_BLOCK};
use lasvk_engine::ops::{grid_stride_groups, spec_u32};
use lasvk_engine::{Context, DType, Dispatch, KernelId, Recorder, Result, Tensor};

use super::invalid;

/// Per-step values of `diffusion_step`, written into its params tensor before each replay.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepParams {
    pub x_coef: f32,
    pub x0_coef: f32,
    /// 0 on the last step.
    pub noise_std: f32,
    /// Classifier-free guidance weight (used when the step is recorded as guided).
    pub guidance: f32,
    /// x0 = sign(x0) (occupancy steps with t < 0.7).
    pub truncate: bool,
    pub seed: u64,
    /// Step index: the Philox counter's second word.
    pub step: u32,
}

impl StepParams {
    /// The 8 words of the params tensor.
    pub fn words(&self) -> [u32; 8] {
        [
            self.x_coef.to_bits(),
            self.x0_coef.to_bits(),
            self.noise_std.to_bits(),
            self.guidance.to_bits(),
            u32::from(self.truncate),
            self.seed as u32,
            (self.seed >> 32) as u32,
            self.step,
        ]
    }
}

/// Options fixed when the step is recorded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StepKind {
    /// The model output holds [conditioned | unconditioned] halves; x and self_cond are
    /// written to both halves.
    pub guided: bool,
    /// Clamp x0 to [-1, 1] (SDF stage).
    pub clamp: bool,
}

/// Where a step's noise comes from.
#[derive(Clone, Copy, Debug)]
pub enum NoiseSource<'a> {
    /// Philox (counter = element, step).
    Philox,
    /// `n` values the caller writes before each step (replaying a reference run).
    Injected(&'a Tensor),
}

/// x <- step(x, model_out) on the first `n` elements (both halves when guided); `params` is an
/// (8) u32 tensor of [`StepParams::words`]; `self_cond` receives x0 when given.
pub fn diffusion_step(
    rec: &mut Recorder,
    kind: StepKind,
    params: &Tensor,
    x: &Tensor,
    model_out: &Tensor,
    self_cond: Option<&Tensor>,
    noise: NoiseSource<'_>,
) -> Result<()> {
    let halves = if kind.guided { 2 } else { 1 };
    let total = x.len();
    if !total.is_multiple_of(halves) || model_out.len() != total || self_cond.is_some_and(|s| s.len() != total) {
        return Err(invalid!(
            "diffusion_step: `{}` ({total}), `{}` ({}) must match{}",
            x.label(),
            model_out.label(),
            model_out.len(),
            if kind.guided { " and split into two halves" } else { "" }
        ));
    }
    if params.dtype != DType::U32 || params.len() != 8 {
        return Err(invalid!("diffusion_step: params `{}` must be 8 u32 words", params.label()));
    }
    let n = total / halves;
    if let NoiseSource::Injected(t) = noise {
        t.expect_f32_len(n)?;
    }
    use slots::diffusion_step as s;
    rec.dispatch(
        Dispatch::new(KernelId::DiffusionStep)
            .spec(s::WG, 64)
            .spec(s::N, spec_u32(n, "elements")?)
            .spec(s::GUIDED, u32::from(kind.guided))
            .spec(s::CLAMP, u32::from(kind.clamp))
            .spec(s::WRITE_SELF_COND, u32::from(self_cond.is_some()))
            .spec(s::INJECTED_NOISE, u32::from(matches!(noise, NoiseSource::Injected(_))))
            .bind(s::PARAMS, &params.view)
            .bind(s::X, &x.view)
            .bind(s::MODEL_OUT, &model_out.view)
            .bind(s::SELF_COND, &self_cond.unwrap_or(model_out).view)
            .bind(
                s::INJECTED,
                &match noise {
                    NoiseSource::Injected(t) => t,
                    NoiseSource::Philox => model_out,
                }
                .view,
            )
            .groups(grid_stride_groups(n, 64), 1, 1)
            .label(format!(
                "diffusion_step n={n}{}{}",
                if kind.guided { " guided" } else { "" },
                if kind.clamp { " clamp" } else { "" }
            ))
            .cost(8 * n as u64, 16 * n as u64),
    )
}

/// x[c * n + i] = N(0, 1) for every copy c (`copies` halves of x); `params` = (seed_lo, seed_hi,
/// tag) u32, the tag keeping initial noise apart from the per-step noise streams.
pub fn gaussian_noise(rec: &mut Recorder, params: &Tensor, x: &Tensor, copies: usize) -> Result<()> {
    if copies == 0 || !x.len().is_multiple_of(copies) || params.dtype != DType::U32 || params.len() != 3 {
        return Err(invalid!("gaussian_noise: bad shapes for `{}` / `{}`", x.label(), params.label()));
    }
    let n = x.len() / copies;
    use slots::gaussian_noise as s;
    rec.dispatch(
        Dispatch::new(KernelId::GaussianNoise)
            .spec(s::WG, 64)
            .spec(s::N, spec_u32(n, "elements")?)
            .spec(s::COPIES, spec_u32(copies, "copies")?)
            .bind(s::PARAMS, &params.view)
            .bind(s::X, &x.view)
            .groups(grid_stride_groups(n, 64), 1, 1)
            .label(format!("gaussian_noise n={n}")),
    )
}

/// The occupied cells of a dense sample, compacted on the GPU.
pub struct OccupiedCells {
    flags: Tensor,
    scan: Scan,
    /// (1) u32: the number of occupied cells, once the graph ran.
    pub count: Tensor,
    /// (B * R^3, 4) u32 capacity; rows [0, count) are (b, x, y, z) in raster order.
    pub cells: Tensor,
    n: usize,
    r: usize,
}

impl OccupiedCells {
    /// Buffers for a (B, 1, R, R, R) grid.
    pub fn new(ctx: &Context, batch: usize, r: usize) -> Result<Self> {
        let n = batch * r * r * r;
        Ok(OccupiedCells {
            flags: ctx.tensor(&[n], DType::U32, "occupied flags")?,
            scan: Scan::new(ctx, n, "occupied")?,
            count: ctx.tensor(&[1], DType::U32, "occupied count")?,
            cells: ctx.tensor(&[n, 4], DType::U32, "occupied cells")?,
            n,
            r,
        })
    }

    /// Records threshold (> 0), scan and compaction of `x` (B, 1, R, R, R).
    pub fn record(&self, rec: &mut Recorder, x: &Tensor) -> Result<()> {
        if x.len() != self.n {
            return Err(invalid!("occupied cells: `{}` has {} elements, expected {}", x.label(), x.len(), self.n));
        }
        let n = spec_u32(self.n, "voxels")?;
        {
            use slots::occupied_cells as s;
            rec.dispatch(
                Dispatch::new(KernelId::OccupiedCells)
                    .spec(s::WG, 64)
                    .spec(s::N, n)
                    .bind(s::X, &x.view)
                    .bind(s::FLAGS, &self.flags.view)
                    .groups(grid_stride_groups(self.n, 64), 1, 1)
                    .label("occupied flags"),
            )?;
        }
        self.scan.record(rec, &self.flags, &self.count, 0, "occupied")?;
        use slots::occupied_emit as s;
        rec.dispatch(
            Dispatch::new(KernelId::OccupiedEmit)
                .spec(s::WG, 64)
                .spec(s::N, n)
                .spec(s::BLOCK, SCAN_BLOCK as u32)
                .spec(s::R, spec_u32(self.r, "resolution")?)
                .bind(s::FLAGS, &self.flags.view)
                .bind(s::PREFIX, &self.scan.prefix.view)
                .bind(s::BLOCK_SUMS, &self.scan.block_sums.view)
                .bind(s::CELLS, &self.cells.view)
                .groups(grid_stride_groups(self.n, 64), 1, 1)
                .label("occupied emit"),
        )
    }

    /// After the graph ran: the (count, 4) cells, or None when nothing is occupied.
    pub fn cells(&self, ctx: &Context) -> Result<Option<Tensor>> {
        let count = ctx.read_u32(&self.count)?[0] as usize;
        if count == 0 {
            return Ok(None);
        }
        self.cells.rows(0, count).map(Some)
    }
}
