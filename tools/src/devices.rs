//! `las-vk devices`: what Vulkan reports, and which device las-vk would pick.

use lasvk_engine::{list_devices, version_string, DeviceInfo, EngineConfig};
use serde::Serialize;

use crate::error::Result;

fn yes(b: bool) -> &'static str {
    if b {
        "yes"
    } else {
        "no"
    }
}

fn gib(bytes: u64) -> String {
    format!("{:.1} GiB", bytes as f64 / (1u64 << 30) as f64)
}

fn describe(d: &DeviceInfo, chosen: bool) -> String {
    let mut s = format!("[{}] {}{}\n", d.index, d.name, if chosen { "  <- chosen" } else { "" });
    let driver = if d.driver_name.is_empty() {
        format!("version {:#x}", d.driver_version)
    } else {
        format!("{} ({})", d.driver_name, d.driver_info)
    };
    s += &format!("    type: {}, Vulkan {}, driver: {driver}\n", d.kind.name(), version_string(d.api_version));
    s += &format!("    vendor {:#06x}, device {:#06x}\n", d.vendor_id, d.device_id);
    s += &format!(
        "    subgroup size {} (arithmetic: {}, shuffle: {})\n",
        d.subgroup_size,
        yes(d.subgroup_arithmetic),
        yes(d.subgroup_shuffle)
    );
    s += &format!(
        "    f16: arithmetic {}, storage {}, texel buffers {}; int8: arithmetic {}, storage {}\n",
        yes(d.shader_f16),
        yes(d.storage_f16),
        yes(d.texel_f16),
        yes(d.shader_int8),
        yes(d.storage_int8)
    );
    s += &format!("    cooperative matrices (16x16x16 f16, f32 accumulation): {}\n", yes(d.cooperative_matrix));
    s += &format!(
        "    max shared memory {} KiB, max workgroup invocations {}, max storage buffer range {} MiB\n",
        d.max_shared_memory / 1024,
        d.max_workgroup_invocations,
        d.max_storage_buffer_range >> 20
    );
    s += &format!(
        "    timestamps: {}\n",
        if d.timestamp_valid_bits > 0 {
            format!("{} bits, {} ns per tick", d.timestamp_valid_bits, d.timestamp_period)
        } else {
            "none".into()
        }
    );
    let heaps: Vec<String> = d
        .heaps
        .iter()
        .map(|h| format!("{}{}", gib(h.size), if h.device_local { " (device-local)" } else { "" }))
        .collect();
    s += &format!("    memory heaps: {}\n", heaps.join(", "));
    if let Some(why) = d.unusable_reason() {
        s += &format!("    unusable: {why}\n");
    }
    s
}

/// One device in `devices --json`.
#[derive(Serialize)]
struct DeviceJson<'a> {
    index: usize,
    name: &'a str,
    kind: &'a str,
    vulkan: String,
    driver_name: &'a str,
    driver_info: &'a str,
    driver_version: u32,
    vendor_id: u32,
    device_id: u32,
    subgroup_size: u32,
    subgroup_arithmetic: bool,
    subgroup_shuffle: bool,
    shader_f16: bool,
    storage_f16: bool,
    texel_f16: bool,
    shader_int8: bool,
    storage_int8: bool,
    /// VK_KHR_cooperative_matrix with a 16x16x16 f16 x f16 -> f32 subgroup configuration.
    cooperative_matrix: bool,
    max_shared_memory: u32,
    max_workgroup_invocations: u32,
    max_storage_buffer_range: u32,
    timestamp_valid_bits: u32,
    timestamp_period_ns: f32,
    /// (bytes, device-local) per heap.
    heaps: Vec<HeapJson>,
    chosen: bool,
    /// Why las-vk cannot use it, if it cannot.
    unusable: Option<String>,
}

#[derive(Serialize)]
struct HeapJson {
    bytes: u64,
    device_local: bool,
}

#[derive(Serialize)]
struct ListingJson<'a> {
    chosen: Option<usize>,
    /// Why no device would be chosen, if none would.
    error: Option<String>,
    devices: Vec<DeviceJson<'a>>,
}

fn to_json(d: &DeviceInfo, chosen: bool) -> DeviceJson<'_> {
    DeviceJson {
        index: d.index,
        name: &d.name,
        kind: d.kind.name(),
        vulkan: version_string(d.api_version),
        driver_name: &d.driver_name,
        driver_info: &d.driver_info,
        driver_version: d.driver_version,
        vendor_id: d.vendor_id,
        device_id: d.device_id,
        subgroup_size: d.subgroup_size,
        subgroup_arithmetic: d.subgroup_arithmetic,
        subgroup_shuffle: d.subgroup_shuffle,
        shader_f16: d.shader_f16,
        storage_f16: d.storage_f16,
        texel_f16: d.texel_f16,
        shader_int8: d.shader_int8,
        storage_int8: d.storage_int8,
        cooperative_matrix: d.cooperative_matrix,
        max_shared_memory: d.max_shared_memory,
        max_workgroup_invocations: d.max_workgroup_invocations,
        max_storage_buffer_range: d.max_storage_buffer_range,
        timestamp_valid_bits: d.timestamp_valid_bits,
        timestamp_period_ns: d.timestamp_period,
        heaps: d.heaps.iter().map(|h| HeapJson { bytes: h.size, device_local: h.device_local }).collect(),
        chosen,
        unusable: d.unusable_reason().map(|r| r.to_string()),
    }
}

/// Prints every device (as text, or one JSON object); fails (after printing) if none can be
/// used.
pub fn print(config: &EngineConfig, json: bool) -> Result<()> {
    let listing = list_devices(config)?;
    let chosen = listing.chosen.as_ref().ok().copied();
    if json {
        let out = ListingJson {
            chosen: chosen.map(|i| listing.devices[i].index),
            error: listing.chosen.as_ref().err().map(|e| e.to_string()),
            devices: listing.devices.iter().enumerate().map(|(i, d)| to_json(d, chosen == Some(i))).collect(),
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        for (i, d) in listing.devices.iter().enumerate() {
            print!("{}", describe(d, chosen == Some(i)));
        }
    }
    Ok(listing.chosen.map(|_| ())?)
}
