//! `las-vk profile`: a sampling run (the options of `sample`) with GPU timestamps around
//! every dispatch: tables per stage, kernel family and layer against the measured peak, and
//! optionally a Chrome / Perfetto trace.

mod collect;
mod report;
mod trace;

use std::path::PathBuf;

use clap::Args;
use lasvk_engine::ops::peak::Peak;
use lasvk_engine::{Context, EngineConfig};
use lasvk_graph::pipeline::Timings;

use crate::error::Result;
use crate::sample::{Hooks, SampleArgs};
use collect::Collector;

#[derive(Args)]
pub struct ProfileArgs {
    #[command(flatten)]
    sample: SampleArgs,
    /// Write the dispatches as a Chrome / Perfetto trace (JSON).
    #[arg(long, value_name = "FILE")]
    trace: Option<PathBuf>,
    /// Rows of the per-layer table.
    #[arg(long, default_value_t = 30, value_parser = crate::bounds::count(1, crate::bounds::MAX_TOP))]
    top: usize,
    /// Skip measuring the device peak (no % of peak columns).
    #[arg(long)]
    no_peak: bool,
    /// Unprofiled runs of the whole request first, so that the profiled run finds its
    /// pipelines compiled (0: profile a first run, shader compiles included).
    #[arg(long, default_value_t = 1, value_name = "N", value_parser = crate::bounds::count(0, crate::bounds::MAX_WARMUP))]
    warmup: usize,
}

struct Profiler<'a> {
    args: &'a ProfileArgs,
    collector: Collector,
    peak: Option<Peak>,
    ctx: Option<Context>,
    /// (stage, pipelines created, creation ns) since the stage began.
    pipelines: Vec<(String, usize, u64)>,
    mark: (usize, u64),
}

impl Profiler<'_> {
    /// Closes the current stage's pipeline count.
    fn close_stage(&mut self) {
        if let (Some(ctx), Some(last)) = (&self.ctx, self.pipelines.last_mut()) {
            let now = (ctx.pipeline_count(), ctx.pipeline_create_ns());
            last.1 += now.0 - self.mark.0;
            last.2 += now.1 - self.mark.1;
            self.mark = now;
        }
    }
}

impl Hooks for Profiler<'_> {
    fn started(&mut self, ctx: &Context) -> Result<()> {
        if !self.args.no_peak {
            self.peak = Some(lasvk_engine::ops::peak::measure(ctx)?);
        }
        ctx.set_run_observer(Some(self.collector.observer()));
        self.mark = (ctx.pipeline_count(), ctx.pipeline_create_ns());
        self.ctx = Some(ctx.clone());
        Ok(())
    }

    fn warmup_runs(&self) -> usize {
        self.args.warmup
    }

    /// Warm-up runs are not profiled: no timestamp reads for them.
    fn warming_up(&mut self, ctx: &Context) {
        ctx.set_run_observer(None);
    }

    fn warmed_up(&mut self, ctx: &Context) {
        ctx.set_run_observer(Some(self.collector.observer()));
        let _ = self.collector.take();
        self.pipelines.clear();
        self.mark = (ctx.pipeline_count(), ctx.pipeline_create_ns());
    }

    fn stage(&mut self, stage: &str) {
        self.close_stage();
        self.pipelines.push((stage.to_string(), 0, 0));
        self.collector.set_stage(stage);
    }

    fn finished(&mut self, ctx: &Context, t: &Timings) -> Result<()> {
        self.close_stage();
        self.ctx = None;
        ctx.set_run_observer(None);
        let runs = self.collector.take()?;
        let device = &ctx.info().name;
        if self.args.sample.json() {
            let summary = report::summary(device, &runs, t, &self.pipelines, self.peak.as_ref(), self.args.top);
            println!("{}", serde_json::to_string_pretty(&summary)?);
        } else {
            println!("device: {device}");
            print!("{}", report::tables(&runs, t, &self.pipelines, self.peak.as_ref(), self.args.top));
        }
        if let Some(path) = &self.args.trace {
            crate::output::write_atomic(path, trace::json(&runs, device, self.peak.as_ref())?.as_bytes())?;
            crate::say!("{}: Chrome / Perfetto trace ({} graph runs)", path.display(), runs.len());
        }
        Ok(())
    }

    /// `--json` prints the profile summary, not the shapes' records.
    fn shape_json(&self) -> bool {
        false
    }
}

pub fn run(config: &EngineConfig, a: &ProfileArgs) -> Result<()> {
    if a.sample.seeds_given() {
        return Err("profile measures one batch: give --num and --seed, not --seeds".into());
    }
    if a.sample.json() {
        crate::ui::summary_to_stderr();
    }
    if let Some(t) = &a.trace {
        if t.extension().and_then(|e| e.to_str()) != Some("json") {
            return Err(format!("{}: the trace must be a .json file", t.display()).into());
        }
    }
    let mut p = Profiler {
        args: a,
        collector: Collector::default(),
        peak: None,
        ctx: None,
        pipelines: Vec::new(),
        mark: (0, 0),
    };
    crate::sample::run_with(config, &a.sample, &mut p)
}
