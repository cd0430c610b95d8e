//! `las-vk devices`: what Vulkan reports, and which device las-vk would pick.

use lasvk_engine::{list_devices, version_string, DeviceInfo, EngineConfig, Result};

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

/// Prints every device; fails (after printing) if none can be used.
pub fn print(config: &EngineConfig) -> Result<()> {
    let listing = list_devices(config)?;
    let chosen = listing.chosen.as_ref().ok().copied();
    for (i, d) in listing.devices.iter().enumerate() {
        print!("{}", describe(d, chosen == Some(i)));
    }
    listing.chosen.map(|_| ())
}
