//! The profile tables: per stage, per kernel family and per layer, against the measured peak.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use lasvk_engine::ops::peak::Peak;
use lasvk_graph::pipeline::Timings;

use super::collect::Run;

/// Kernel family: the kernel's source file stem (variants together).
pub fn family(t: &lasvk_engine::DispatchTiming) -> &'static str {
    let src = t.kernel.info().source;
    let file = src.rsplit('/').next().unwrap_or(src);
    file.strip_suffix(".comp").unwrap_or(file)
}

/// Layer: the dispatch label without per-call detail after " @" (graphs label dispatches
/// "<layer> @ <detail>" where they have a layer name), else the whole label.
pub fn layer(label: &str) -> &str {
    label.split(" @").next().unwrap_or(label)
}

#[derive(Default, Clone)]
struct Total {
    calls: usize,
    ns: f64,
    flops: u64,
    bytes: u64,
}

impl Total {
    fn add(&mut self, t: &lasvk_engine::DispatchTiming) {
        self.calls += 1;
        self.ns += t.ns;
        self.flops += t.flops;
        self.bytes += t.bytes;
    }
}

fn rows(s: &mut String, title: &str, totals: BTreeMap<String, Total>, all_ns: f64, peak: Option<&Peak>, limit: usize) {
    let mut v: Vec<(String, Total)> = totals.into_iter().collect();
    v.sort_by(|a, b| b.1.ns.total_cmp(&a.1.ns));
    let _ = writeln!(
        s,
        "\n{title:<44} {:>7} {:>10} {:>6} {:>9} {:>8} {:>8} {:>7} {:>6} {:>6}",
        "calls", "total ms", "%", "GFLOP", "GB", "GFLOP/s", "GB/s", "%FMA", "%BW"
    );
    let shown = v.len().min(limit);
    for (name, t) in v.iter().take(limit) {
        let (gf, gb) = (t.flops as f64 / 1e9, t.bytes as f64 / 1e9);
        let (rate, bw) = if t.ns > 0.0 { (t.flops as f64 / t.ns, t.bytes as f64 / t.ns) } else { (0.0, 0.0) };
        let pct = |x: f64, p: f64| if p > 0.0 && x > 0.0 { format!("{:.1}", 100.0 * x / p) } else { "-".into() };
        let name: String =
            if name.chars().count() > 44 { name.chars().take(43).chain(['~']).collect() } else { name.clone() };
        let _ = writeln!(
            s,
            "{name:<44} {:>7} {:>10.2} {:>6.1} {:>9.3} {:>8.3} {:>8.1} {:>7.1} {:>6} {:>6}",
            t.calls,
            t.ns / 1e6,
            100.0 * t.ns / all_ns.max(1.0),
            gf,
            gb,
            rate,
            bw,
            peak.map_or("-".into(), |p| pct(rate, p.fma_gflops)),
            peak.map_or("-".into(), |p| pct(bw, p.bandwidth_gbs)),
        );
    }
    if v.len() > shown {
        let rest: f64 = v[shown..].iter().map(|(_, t)| t.ns).sum();
        let _ = writeln!(
            s,
            "{:<44} {:>7} {:>10.2} {:>6.1}",
            format!("({} more)", v.len() - shown),
            "",
            rest / 1e6,
            100.0 * rest / all_ns.max(1.0)
        );
    }
}

/// All tables as text.
/// `pipelines`: (stage, pipelines created, creation ns) per stage.
pub fn tables(
    runs: &[Run],
    timings: &Timings,
    pipelines: &[(String, usize, u64)],
    peak: Option<&Peak>,
    limit: usize,
) -> String {
    let mut s = String::new();
    let all_ns: f64 = runs.iter().flat_map(|r| &r.dispatches).map(|d| d.ns).sum();
    let stage_wall = [
        ("occupancy", timings.occupancy_s),
        ("handoff", timings.handoff_s),
        ("sdf", timings.sdf_s),
        ("mesh", timings.mesh_s),
    ];
    let _ = writeln!(
        s,
        "{:<10} {:>6} {:>10} {:>12} {:>12} {:>10} {:>9} {:>10} {:>12}",
        "stage", "runs", "dispatches", "GPU ms", "graph ms", "stage ms", "GPU/stage", "pipelines", "compile ms"
    );
    for (stage, wall_s) in stage_wall {
        let rs: Vec<&Run> = runs.iter().filter(|r| r.stage == stage).collect();
        let gpu: f64 = rs.iter().flat_map(|r| &r.dispatches).map(|d| d.ns).sum::<f64>().max(0.0);
        let graph: f64 = rs.iter().map(|r| r.wall_ns).sum();
        let n: usize = rs.iter().map(|r| r.dispatches.len()).sum();
        let ratio = if wall_s > 0.0 && n > 0 { format!("{:.1}%", 100.0 * gpu / (wall_s * 1e9)) } else { "-".into() };
        let (np, pns) = pipelines.iter().filter(|p| p.0 == stage).fold((0, 0), |a, p| (a.0 + p.1, a.1 + p.2));
        let _ = writeln!(
            s,
            "{stage:<10} {:>6} {n:>10} {:>12.2} {:>12.2} {:>10.2} {ratio:>9} {np:>10} {:>12.2}",
            rs.len(),
            gpu / 1e6,
            graph / 1e6,
            wall_s * 1e3,
            pns as f64 / 1e6
        );
    }
    let _ = writeln!(
        s,
        "GPU ms: sum of the dispatches' times (each from the previous command's end timestamp to its own: its barrier wait and launch included); graph ms: host wall time of the graph runs (submit to fence); stage ms: the stage's wall time including graph recording, pipeline creation (compile ms: the driver compiling shaders; after --warmup runs the pipelines come from memory) and host work (mesh: marching cubes on the CPU, no dispatches)."
    );
    let mut by_family: BTreeMap<String, Total> = BTreeMap::new();
    let mut by_layer: BTreeMap<String, Total> = BTreeMap::new();
    let mut by_stage_family: BTreeMap<String, Total> = BTreeMap::new();
    for r in runs {
        for d in &r.dispatches {
            by_family.entry(family(d).to_string()).or_default().add(d);
            by_layer.entry(format!("{}: {}", r.stage, layer(&d.label))).or_default().add(d);
            by_stage_family.entry(format!("{}: {}", r.stage, family(d))).or_default().add(d);
        }
    }
    rows(&mut s, "kernel family", by_family, all_ns, peak, usize::MAX);
    rows(&mut s, "stage: kernel family", by_stage_family, all_ns, peak, usize::MAX);
    rows(&mut s, "stage: layer (dispatch label)", by_layer, all_ns, peak, limit);
    if let Some(p) = peak {
        let _ = writeln!(
            s,
            "\npeak (las-vk bench-peak): {:.1} GFLOP/s FMA, {:.1} GB/s copy",
            p.fma_gflops, p.bandwidth_gbs
        );
    }
    s
}

/// One row of the JSON summary.
#[derive(serde::Serialize)]
pub struct RowJson {
    pub name: String,
    pub calls: usize,
    pub gpu_ms: f64,
    pub gflop: f64,
    pub gb: f64,
}

/// One stage of the JSON summary.
#[derive(serde::Serialize)]
pub struct StageJson {
    pub stage: &'static str,
    pub runs: usize,
    pub dispatches: usize,
    pub gpu_ms: f64,
    pub graph_ms: f64,
    pub stage_ms: f64,
    pub pipelines: usize,
    pub compile_ms: f64,
}

/// `profile --json`: the tables' numbers as one object.
#[derive(serde::Serialize)]
pub struct SummaryJson {
    pub las_vk_version: &'static str,
    pub device: String,
    pub peak_fma_gflops: Option<f64>,
    pub peak_copy_gbs: Option<f64>,
    pub gpu_ms: f64,
    pub stages: Vec<StageJson>,
    pub kernel_families: Vec<RowJson>,
    /// The `--top` layers by GPU time.
    pub layers: Vec<RowJson>,
}

fn json_rows(totals: BTreeMap<String, Total>, limit: usize) -> Vec<RowJson> {
    let mut v: Vec<(String, Total)> = totals.into_iter().collect();
    v.sort_by(|a, b| b.1.ns.total_cmp(&a.1.ns));
    v.into_iter()
        .take(limit)
        .map(|(name, t)| RowJson {
            name,
            calls: t.calls,
            gpu_ms: t.ns / 1e6,
            gflop: t.flops as f64 / 1e9,
            gb: t.bytes as f64 / 1e9,
        })
        .collect()
}

/// The summary of `tables` as JSON data.
pub fn summary(
    device: &str,
    runs: &[Run],
    timings: &Timings,
    pipelines: &[(String, usize, u64)],
    peak: Option<&Peak>,
    limit: usize,
) -> SummaryJson {
    let stage_wall = [
        ("occupancy", timings.occupancy_s),
        ("handoff", timings.handoff_s),
        ("sdf", timings.sdf_s),
        ("mesh", timings.mesh_s),
    ];
    let stages = stage_wall
        .into_iter()
        .map(|(stage, wall_s)| {
            let rs: Vec<&Run> = runs.iter().filter(|r| r.stage == stage).collect();
            let (np, pns) = pipelines.iter().filter(|p| p.0 == stage).fold((0, 0), |a, p| (a.0 + p.1, a.1 + p.2));
            StageJson {
                stage,
                runs: rs.len(),
                dispatches: rs.iter().map(|r| r.dispatches.len()).sum(),
                gpu_ms: rs.iter().flat_map(|r| &r.dispatches).map(|d| d.ns).sum::<f64>().max(0.0) / 1e6,
                graph_ms: rs.iter().map(|r| r.wall_ns).sum::<f64>().max(0.0) / 1e6,
                stage_ms: wall_s * 1e3,
                pipelines: np,
                compile_ms: pns as f64 / 1e6,
            }
        })
        .collect();
    let mut by_family: BTreeMap<String, Total> = BTreeMap::new();
    let mut by_layer: BTreeMap<String, Total> = BTreeMap::new();
    for r in runs {
        for d in &r.dispatches {
            by_family.entry(family(d).to_string()).or_default().add(d);
            by_layer.entry(format!("{}: {}", r.stage, layer(&d.label))).or_default().add(d);
        }
    }
    SummaryJson {
        las_vk_version: env!("CARGO_PKG_VERSION"),
        device: device.to_string(),
        peak_fma_gflops: peak.map(|p| p.fma_gflops),
        peak_copy_gbs: peak.map(|p| p.bandwidth_gbs),
        gpu_ms: runs.iter().flat_map(|r| &r.dispatches).map(|d| d.ns).sum::<f64>() / 1e6,
        stages,
        kernel_families: json_rows(by_family, usize::MAX),
        layers: json_rows(by_layer, limit),
    }
}
