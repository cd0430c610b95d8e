//! The profile as a Chrome / Perfetto trace (JSON "traceEvents", complete events in us): one
//! track per stage, dispatches at their GPU timestamps.

use serde::Serialize;

use super::collect::Run;
use super::report::family;
use crate::error::Result;

#[derive(Serialize)]
struct Trace<'a> {
    #[serde(rename = "displayTimeUnit")]
    display_time_unit: &'static str,
    /// The device and its measured peak (tools/bench/roofline.py plots against them).
    #[serde(rename = "otherData")]
    other_data: OtherData<'a>,
    #[serde(rename = "traceEvents")]
    trace_events: Vec<Event<'a>>,
}

#[derive(Serialize)]
struct OtherData<'a> {
    device: &'a str,
    #[serde(skip_serializing_if = "Option::is_none")]
    peak_fma_gflops: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    peak_copy_gbs: Option<f64>,
}

#[derive(Serialize)]
#[serde(untagged)]
enum Event<'a> {
    /// A process or thread name ("ph": "M").
    Meta {
        name: &'static str,
        ph: &'static str,
        pid: u32,
        #[serde(skip_serializing_if = "Option::is_none")]
        tid: Option<usize>,
        args: NameArg,
    },
    /// A dispatch ("ph": "X").
    Complete {
        name: &'a str,
        cat: &'static str,
        ph: &'static str,
        pid: u32,
        tid: usize,
        ts: f64,
        dur: f64,
        args: DispatchArgs<'a>,
    },
}

#[derive(Serialize)]
struct NameArg {
    name: String,
}

#[derive(Serialize)]
struct DispatchArgs<'a> {
    graph: &'a str,
    flops: u64,
    bytes: u64,
}

/// Microseconds from nanoseconds, to the nanosecond.
fn us(ns: f64) -> f64 {
    (ns / 1e3 * 1e3).round() / 1e3
}

/// `peak`: the device's measured FMA throughput and copy bandwidth, stored in `otherData`.
pub fn json(runs: &[Run], device: &str, peak: Option<&lasvk_engine::ops::peak::Peak>) -> Result<String> {
    let mut stages: Vec<&str> = Vec::new();
    for r in runs {
        if !stages.contains(&r.stage.as_str()) {
            stages.push(&r.stage);
        }
    }
    let origin = runs.iter().flat_map(|r| &r.dispatches).map(|d| d.start_ns).fold(f64::INFINITY, f64::min);
    let mut events = vec![Event::Meta {
        name: "process_name",
        ph: "M",
        pid: 1,
        tid: None,
        args: NameArg { name: format!("las-vk GPU: {device}") },
    }];
    for (i, st) in stages.iter().enumerate() {
        events.push(Event::Meta {
            name: "thread_name",
            ph: "M",
            pid: 1,
            tid: Some(i + 1),
            args: NameArg { name: st.to_string() },
        });
    }
    for r in runs {
        let tid = stages.iter().position(|s| *s == r.stage).unwrap_or(0) + 1;
        for d in &r.dispatches {
            events.push(Event::Complete {
                name: &d.label,
                cat: family(d),
                ph: "X",
                pid: 1,
                tid,
                ts: us(d.start_ns - origin),
                dur: us(d.ns),
                args: DispatchArgs { graph: &r.graph, flops: d.flops, bytes: d.bytes },
            });
        }
    }
    let trace = Trace {
        display_time_unit: "ms",
        other_data: OtherData {
            device,
            peak_fma_gflops: peak.map(|p| p.fma_gflops),
            peak_copy_gbs: peak.map(|p| p.bandwidth_gbs),
        },
        trace_events: events,
    };
    Ok(serde_json::to_string(&trace)? + "\n")
}
