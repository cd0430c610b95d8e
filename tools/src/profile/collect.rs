//! Collects every command-graph run of a sampling run (GPU timestamps per dispatch and the
//! host wall time), tagged with the pipeline stage it belongs to.

use std::sync::{Arc, Mutex};

use lasvk_engine::{DispatchTiming, RunObserver};

use crate::error::Result;

/// One graph run.
pub struct Run {
    pub stage: String,
    pub graph: String,
    pub wall_ns: f64,
    pub dispatches: Vec<DispatchTiming>,
}

#[derive(Default)]
struct State {
    stage: String,
    runs: Vec<Run>,
    errors: Vec<String>,
}

/// Shared between the engine's run observer and the profile command.
#[derive(Clone, Default)]
pub struct Collector(Arc<Mutex<State>>);

impl Collector {
    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    pub fn set_stage(&self, stage: &str) {
        self.state().stage = stage.to_string();
    }

    /// The observer to install with `Context::set_run_observer`.
    pub fn observer(&self) -> RunObserver {
        let me = self.clone();
        Arc::new(move |graph, wall_ns| {
            let timings = graph.timings();
            let mut st = me.state();
            match timings {
                Ok(dispatches) => {
                    let stage = if st.stage.is_empty() { "setup".to_string() } else { st.stage.clone() };
                    st.runs.push(Run { stage, graph: graph.label().to_string(), wall_ns, dispatches });
                }
                Err(e) => st.errors.push(format!("graph `{}`: {e}", graph.label())),
            }
        })
    }

    /// Everything collected; fails if a timestamp read failed.
    pub fn take(&self) -> Result<Vec<Run>> {
        let mut st = self.state();
        if let Some(e) = st.errors.first() {
            return Err(format!("reading GPU timestamps: {e}").into());
        }
        Ok(std::mem::take(&mut st.runs))
    }
}
