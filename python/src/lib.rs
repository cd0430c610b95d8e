//! `las_vk._las_vk`: the native half of the `las_vk` Python package. It drives the Rust
//! crates directly (lasvk-engine's Context, lasvk-graph's pipeline and mesh writers); the
//! Python half (`las_vk/__init__.py`) turns numpy arrays and PIL images into pixels and
//! the returned buffers into numpy meshes.

mod errors;
mod mesh;
mod session;
mod sketch;

use std::path::PathBuf;

use lasvk_engine::EngineConfig;
use pyo3::prelude::*;
use pyo3::types::PyDict;

/// The devices Vulkan reports: one dict each (index, name, type, chosen, usable, why).
#[pyfunction]
#[pyo3(signature = (validation=false))]
fn devices(py: Python<'_>, validation: bool) -> PyResult<Vec<Py<PyDict>>> {
    let config = EngineConfig { validation, ..Default::default() };
    let listing = py.detach(|| lasvk_engine::list_devices(&config)).map_err(errors::engine)?;
    let chosen = listing.chosen.as_ref().ok().copied();
    listing
        .devices
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let dict = PyDict::new(py);
            dict.set_item("index", d.index)?;
            dict.set_item("name", &d.name)?;
            dict.set_item("type", d.kind.name())?;
            dict.set_item("api_version", lasvk_engine::version_string(d.api_version))?;
            dict.set_item("driver", &d.driver_name)?;
            dict.set_item("chosen", chosen == Some(i))?;
            dict.set_item("unusable", d.unusable_reason())?;
            dict.set_item("f16_texel_buffers", d.texel_f16)?;
            dict.set_item("memory_bytes", d.heaps.iter().filter(|h| h.device_local).map(|h| h.size).sum::<u64>())?;
            Ok(dict.unbind())
        })
        .collect()
}

/// Converts an official LAS-Diffusion checkpoint into a las-vk model file; returns the
/// stage ("occupancy" or "sdf").
#[pyfunction]
#[pyo3(signature = (checkpoint, output, ema=true, half=false))]
fn convert(py: Python<'_>, checkpoint: PathBuf, output: PathBuf, ema: bool, half: bool) -> PyResult<String> {
    py.detach(|| {
        let ckpt = lasvk_graph::checkpoint::Checkpoint::open(&checkpoint).map_err(errors::model)?;
        let source = checkpoint
            .file_name()
            .map_or_else(|| checkpoint.display().to_string(), |n| n.to_string_lossy().into_owned());
        let model = lasvk_graph::convert::convert(&ckpt, ema, &source)
            .map_err(|e| errors::model(format!("{}: {e}", checkpoint.display())))?;
        model.write(&output, half).map_err(errors::model)?;
        Ok(model.stage.name().to_string())
    })
}

#[pymodule]
fn _las_vk(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("LasVkError", py.get_type::<errors::LasVkError>())?;
    m.add("InvalidArgument", py.get_type::<errors::InvalidArgument>())?;
    m.add("ModelError", py.get_type::<errors::ModelError>())?;
    m.add("DeviceError", py.get_type::<errors::DeviceError>())?;
    m.add("Cancelled", py.get_type::<errors::Cancelled>())?;
    m.add("CATEGORIES", lasvk_graph::conditioning::CATEGORIES.to_vec())?;
    m.add("MAX_NUM", session::MAX_NUM)?;
    m.add("MAX_STEPS", session::MAX_STEPS)?;
    m.add_function(wrap_pyfunction!(devices, m)?)?;
    m.add_function(wrap_pyfunction!(convert, m)?)?;
    m.add_function(wrap_pyfunction!(mesh::write_mesh, m)?)?;
    m.add_class::<session::Session>()?;
    Ok(())
}
