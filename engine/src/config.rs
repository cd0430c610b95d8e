//! Engine configuration. The CLI (or the C ABI) parses flags and the environment and passes
//! this down; nothing below reads environment variables.

use std::path::PathBuf;
use std::str::FromStr;

/// Which physical device to use.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DeviceSelector {
    /// Position in `vkEnumeratePhysicalDevices` order (as `las-vk devices` prints it).
    Index(usize),
    /// Case-insensitive substring of the device name.
    Name(String),
}

impl FromStr for DeviceSelector {
    type Err = std::convert::Infallible;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Ok(match s.trim().parse::<usize>() {
            Ok(i) => DeviceSelector::Index(i),
            Err(_) => DeviceSelector::Name(s.trim().to_string()),
        })
    }
}

impl std::fmt::Display for DeviceSelector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DeviceSelector::Index(i) => write!(f, "{i}"),
            DeviceSelector::Name(n) => write!(f, "{n}"),
        }
    }
}

/// Options for creating a [`crate::Context`].
#[derive(Clone, Debug, Default)]
pub struct EngineConfig {
    /// Enable `VK_LAYER_KHRONOS_validation` and collect its messages (tests always do).
    pub validation: bool,
    /// Override the automatic choice (discrete, then integrated, then CPU).
    pub device: Option<DeviceSelector>,
    /// Where to load and save the Vulkan pipeline cache; `None` keeps it in memory.
    pub pipeline_cache: Option<PathBuf>,
    /// Kernel-variant tuning: mode and tuning file.
    pub tuning: crate::tuning::TuningConfig,
}

/// The environment variable `LAS_VK_<name>`; the old spelling `LASVK_<name>` is still read,
/// with a one-line deprecation warning, when the new one is unset.
pub fn env_var(name: &str) -> Option<String> {
    let new = format!("LAS_VK_{name}");
    std::env::var(&new).ok().or_else(|| {
        let old = format!("LASVK_{name}");
        let v = std::env::var(&old).ok()?;
        eprintln!("warning: {old} is deprecated: set {new} instead");
        Some(v)
    })
}
