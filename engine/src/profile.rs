//! GPU timings of recorded dispatches, and their aggregation per kernel.

use crate::kernels::KernelId;

/// GPU time of one dispatch in one run.
#[derive(Clone, Debug)]
pub struct DispatchTiming {
    pub label: String,
    pub kernel: KernelId,
    /// Start relative to the device's timestamp origin.
    pub start_ns: f64,
    pub ns: f64,
    pub flops: u64,
    pub bytes: u64,
}

impl DispatchTiming {
    pub fn gflops(&self) -> f64 {
        if self.ns > 0.0 {
            self.flops as f64 / self.ns
        } else {
            0.0
        }
    }
    pub fn gbytes_per_s(&self) -> f64 {
        if self.ns > 0.0 {
            self.bytes as f64 / self.ns
        } else {
            0.0
        }
    }
}

/// Totals for one kernel variant.
#[derive(Clone, Debug)]
pub struct KernelTotal {
    pub kernel: KernelId,
    pub calls: usize,
    pub ns: f64,
    pub flops: u64,
    pub bytes: u64,
}

/// Sums timings per kernel variant, largest total first.
pub fn per_kernel(timings: &[DispatchTiming]) -> Vec<KernelTotal> {
    let mut totals: Vec<KernelTotal> = Vec::new();
    for t in timings {
        match totals.iter_mut().find(|k| k.kernel == t.kernel) {
            Some(k) => {
                k.calls += 1;
                k.ns += t.ns;
                k.flops += t.flops;
                k.bytes += t.bytes;
            }
            None => totals.push(KernelTotal { kernel: t.kernel, calls: 1, ns: t.ns, flops: t.flops, bytes: t.bytes }),
        }
    }
    totals.sort_by(|a, b| b.ns.total_cmp(&a.ns));
    totals
}
