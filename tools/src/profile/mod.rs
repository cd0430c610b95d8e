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
    #[arg(long, default_value_t = 30)]
    top: usize,
    /// Skip measuring the device peak (no % of peak columns).
    #[arg(long)]
    no_peak: bool,
}

struct Profiler<'a> {
    args: &'a ProfileArgs,
    collector: Collector,
    peak: Option<Peak>,
}

impl Hooks for Profiler<'_> {
    fn started(&mut self, ctx: &Context) -> Result<(), String> {
        if !self.args.no_peak {
            self.peak = Some(lasvk_engine::ops::peak::measure(ctx).map_err(|e| e.to_string())?);
        }
        ctx.set_run_observer(Some(self.collector.observer()));
        Ok(())
    }

    fn stage(&mut self, stage: &str) {
        self.collector.set_stage(stage);
    }

    fn finished(&mut self, ctx: &Context, t: &Timings) -> Result<(), String> {
        ctx.set_run_observer(None);
        let runs = self.collector.take()?;
        println!("device: {}", ctx.info().name);
        print!("{}", report::tables(&runs, t, self.peak.as_ref(), self.args.top));
        if let Some(path) = &self.args.trace {
            trace::write(path, &trace::json(&runs, &ctx.info().name))?;
            println!("{}: Chrome / Perfetto trace ({} graph runs)", path.display(), runs.len());
        }
        Ok(())
    }
}

pub fn run(config: &EngineConfig, a: &ProfileArgs) -> Result<(), String> {
    if let Some(t) = &a.trace {
        if t.extension().and_then(|e| e.to_str()) != Some("json") {
            return Err(format!("{}: the trace must be a .json file", t.display()));
        }
    }
    let mut p = Profiler { args: a, collector: Collector::default(), peak: None };
    crate::sample::run_with(config, &a.sample, &mut p)
}
