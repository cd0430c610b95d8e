//! The profile as a Chrome / Perfetto trace (JSON "traceEvents", complete events in us): one
//! track per stage, dispatches at their GPU timestamps.

use std::fmt::Write as _;

use super::collect::Run;
use super::report::family;

fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out
}

/// `peak`: the device's measured FMA throughput and copy bandwidth, stored in `otherData`
/// (tools/bench/roofline.py plots against them).
pub fn json(runs: &[Run], device: &str, peak: Option<&lasvk_engine::ops::peak::Peak>) -> String {
    let stages: Vec<&str> = {
        let mut v: Vec<&str> = Vec::new();
        for r in runs {
            if !v.contains(&r.stage.as_str()) {
                v.push(&r.stage);
            }
        }
        v
    };
    let origin = runs.iter().flat_map(|r| &r.dispatches).map(|d| d.start_ns).fold(f64::INFINITY, f64::min);
    let mut events = Vec::new();
    events.push(format!(
        "{{\"name\":\"process_name\",\"ph\":\"M\",\"pid\":1,\"args\":{{\"name\":\"las-vk GPU: {}\"}}}}",
        escape(device)
    ));
    for (i, st) in stages.iter().enumerate() {
        events.push(format!(
            "{{\"name\":\"thread_name\",\"ph\":\"M\",\"pid\":1,\"tid\":{},\"args\":{{\"name\":\"{}\"}}}}",
            i + 1,
            escape(st)
        ));
    }
    for r in runs {
        let tid = stages.iter().position(|s| *s == r.stage).unwrap_or(0) + 1;
        for d in &r.dispatches {
            events.push(format!(
                "{{\"name\":\"{}\",\"cat\":\"{}\",\"ph\":\"X\",\"pid\":1,\"tid\":{tid},\"ts\":{:.3},\"dur\":{:.3},\"args\":{{\"graph\":\"{}\",\"flops\":{},\"bytes\":{}}}}}",
                escape(&d.label),
                family(d),
                (d.start_ns - origin) / 1e3,
                d.ns / 1e3,
                escape(&r.graph),
                d.flops,
                d.bytes
            ));
        }
    }
    let other = match peak {
        Some(p) => format!(
            "{{\"device\":\"{}\",\"peak_fma_gflops\":{:.3},\"peak_copy_gbs\":{:.3}}}",
            escape(device),
            p.fma_gflops,
            p.bandwidth_gbs
        ),
        None => format!("{{\"device\":\"{}\"}}", escape(device)),
    };
    format!("{{\"displayTimeUnit\":\"ms\",\"otherData\":{other},\"traceEvents\":[\n{}\n]}}\n", events.join(",\n"))
}
