//! Official checkpoint -> las-vk model file: picks the EMA (default) or raw weights, finds the
//! stage and architecture from `hyper_parameters` (and the tensors where a parameter is
//! missing), and checks every SDF tensor name and shape against the network's declaration.

use std::collections::BTreeMap;

use crate::checkpoint::{Checkpoint, Hyper};
use crate::error::{Error, Result};
use crate::model_file::{ModelFile, Stage};
use crate::sdf_unet::SdfUnetConfig;

/// Builds the model file of `ckpt`; `source` is recorded in the metadata.
pub fn convert(ckpt: &Checkpoint, use_ema: bool, source: &str) -> Result<ModelFile> {
    let prefix = if use_ema { "ema_model.denoise_fn." } else { "model.denoise_fn." };
    let tensors = ckpt.tensors(prefix)?;
    if tensors.is_empty() {
        let names = ckpt.state_dict_names()?;
        let mut prefixes: Vec<String> =
            names.iter().filter_map(|n| n.split_once('.').map(|(p, _)| p.to_string())).collect();
        prefixes.dedup();
        return Err(Error::invalid(format!(
            "no `{prefix}*` tensors in the checkpoint (its state_dict has {}){}",
            prefixes.join(", "),
            if use_ema { "; try --no-ema" } else { "" }
        )));
    }
    let hp = ckpt.hyper_parameters()?;
    let sparse = hp.contains_key("upfactor") || tensors.get("input_emb.weights").is_some_and(|t| t.shape.len() == 3);
    let mut config = BTreeMap::new();
    let text = |h: &Hyper| match h {
        Hyper::Str(s) => s.clone(),
        other => other.to_json(),
    };
    let stage = if sparse {
        let base = match hp.get("base_channels") {
            Some(Hyper::Int(b)) => usize::try_from(*b).map_err(|_| Error::ModelConfig {
                path: Default::default(),
                key: "base_channels".into(),
                value: Some(b.to_string()),
                reason: "negative".into(),
            })?,
            _ => tensors
                .get("input_emb.weights")
                .and_then(|t| t.shape.get(2).copied())
                .ok_or_else(|| Error::invalid("cannot tell base_channels"))?,
        };
        config.insert("base_channels".into(), base.to_string());
        for (key, default) in
            [("base_size", "64"), ("upfactor", "2"), ("sdf_clip_value", "0.05"), ("noise_schedule", "linear")]
        {
            config.insert(key.into(), hp.get(key).map_or(default.to_string(), text));
        }
        crate::model_config::validate(Stage::Sdf, &config)?;
        let cfg = SdfUnetConfig {
            base_channels: base,
            time_freqs: tensors.get("time_pos_emb.weights").and_then(|t| t.shape.first().copied()).unwrap_or(16),
        };
        // Names, shapes and nothing unknown, against the network's own declaration.
        let (_, expected) = crate::sdf_unet::SdfUnet::declare(&cfg);
        expected.check(tensors.iter().map(|(n, t)| (n.as_str(), t.shape.as_slice())), |n| format!("{prefix}{n}"))?;
        Stage::Sdf
    } else {
        for (k, v) in &hp {
            if matches!(v, Hyper::Int(_) | Hyper::Float(_) | Hyper::Bool(_) | Hyper::Str(_) | Hyper::List(_)) {
                config.insert(k.clone(), text(v));
            }
        }
        crate::model_config::validate(Stage::Occupancy, &config)?;
        Stage::Occupancy
    };
    let hyper_json = format!(
        "{{{}}}",
        hp.iter()
            .map(|(k, v)| format!("{}:{}", crate::checkpoint::json_string(k), v.to_json()))
            .collect::<Vec<_>>()
            .join(",")
    );
    let mut info = BTreeMap::new();
    info.insert("hyper_parameters".into(), hyper_json);
    info.insert("source".into(), source.to_string());
    info.insert("weights".into(), if use_ema { "ema" } else { "model" }.to_string());
    let tensors = tensors.into_iter().map(|(k, t)| (k, (t.shape, t.values))).collect();
    Ok(ModelFile { stage, config, info, tensors })
}
