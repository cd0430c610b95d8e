//! The one check of a model's architecture values (`config.*`): `las-vk convert` runs it
//! before writing a model file and every load runs it again, so a value is either accepted by
//! both or refused by both with the same message naming the key. Keys that are absent take
//! the official defaults where the models define one; keys this reader does not use are not
//! checked (converted checkpoints also carry training settings).

use std::collections::BTreeMap;

use crate::error::{Error, Result};
use crate::model_file::Stage;

/// Largest occupancy grid side accepted (the official models use 64).
pub const MAX_IMAGE_SIZE: usize = 128;
/// Largest channel width accepted (the official models use 32).
pub const MAX_BASE_CHANNELS: usize = 1024;
/// Most attention heads accepted (the official models use 4).
pub const MAX_HEADS: usize = 64;

/// `config.<key>` = `v` refused: `expected` says what would do.
fn refused(key: &str, v: &str, expected: String) -> Error {
    Error::ModelConfig { path: Default::default(), key: key.to_string(), value: Some(v.to_string()), reason: expected }
}

fn integer(key: &str, v: &str, lo: usize, hi: usize) -> Result<usize> {
    match v.trim().parse::<usize>() {
        Ok(n) if (lo..=hi).contains(&n) => Ok(n),
        _ => Err(refused(key, v, format!("expected a whole number from {lo} to {hi}"))),
    }
}

fn boolean(key: &str, v: &str) -> Result<bool> {
    match v.trim() {
        "true" | "True" | "1" => Ok(true),
        "false" | "False" | "0" => Ok(false),
        _ => Err(refused(key, v, "expected true or false".into())),
    }
}

fn positive(key: &str, v: &str, hi: f64) -> Result<f64> {
    match v.trim().parse::<f64>() {
        Ok(x) if x > 0.0 && x <= hi => Ok(x),
        _ => Err(refused(key, v, format!("expected a number above 0 and at most {hi}"))),
    }
}

/// A grid side: a multiple of 8 from 8 to `hi`.
fn grid(key: &str, v: &str, hi: usize) -> Result<usize> {
    let n = integer(key, v, 8, hi)?;
    if n % 8 != 0 {
        return Err(refused(key, v, format!("expected a multiple of 8 from 8 to {hi}")));
    }
    Ok(n)
}

/// The attention grid sizes: "16,8", "[16, 8]" or empty.
pub fn attention_resolutions(v: &str, image_size: usize) -> Result<Vec<usize>> {
    v.trim()
        .trim_matches(|c| c == '[' || c == ']' || c == '"')
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| integer("attention_resolutions", s, 1, image_size))
        .map(|r| {
            r.map_err(|_| {
                refused(
                    "attention_resolutions",
                    v,
                    format!("expected grid sizes from 1 to the image size {image_size}"),
                )
            })
        })
        .collect()
}

/// Checks every architecture value of a `stage` model; the error names the key and value.
pub fn validate(stage: Stage, config: &BTreeMap<String, String>) -> Result<()> {
    let get = |k: &str| config.get(k).map(String::as_str);
    if let Some(v) = get("base_channels") {
        integer("base_channels", v, 1, MAX_BASE_CHANNELS)?;
    }
    if let Some(v) = get("noise_schedule") {
        v.parse::<crate::schedule::Schedule>().map_err(|e| Error::ModelConfig {
            path: Default::default(),
            key: "noise_schedule".into(),
            value: None,
            reason: e.to_string(),
        })?;
    }
    match stage {
        Stage::Occupancy => {
            let size = get("image_size").map_or(Ok(64), |v| grid("image_size", v, MAX_IMAGE_SIZE))?;
            if let Some(v) = get("num_heads") {
                integer("num_heads", v, 1, MAX_HEADS)?;
            }
            if let Some(v) = get("attention_resolutions") {
                attention_resolutions(v, size)?;
            }
            for key in ["with_attention", "use_text_condition", "use_sketch_condition"] {
                if let Some(v) = get(key) {
                    boolean(key, v)?;
                }
            }
            if let Some(v) = get("kernel_size") {
                positive("kernel_size", v, 64.0)?;
            }
        }
        Stage::Sdf => {
            if let Some(v) = get("base_size") {
                grid("base_size", v, MAX_IMAGE_SIZE)?;
            }
            if let Some(v) = get("upfactor") {
                if v.trim() != "2" {
                    return Err(refused("upfactor", v, "only 2 is supported (the official SDF models use 2)".into()));
                }
            }
            if let Some(v) = get("sdf_clip_value") {
                positive("sdf_clip_value", v, 1.0)?;
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The message refusing `key` = `value`, None where it is accepted.
    fn refusal(stage: Stage, key: &str, value: &str) -> Option<String> {
        validate(stage, &[(key.to_string(), value.to_string())].into()).err().map(|e| e.to_string())
    }

    #[test]
    fn absurd_values_name_their_key() {
        for v in ["abc", "-1", "0", "65", "4.5", ""] {
            let e = refusal(Stage::Occupancy, "num_heads", v).unwrap();
            assert!(e.contains("`num_heads`") && e.contains(&format!("`{v}`")), "{e}");
        }
        for v in ["0", "3", "1e6", "1000000.0", "two"] {
            let e = refusal(Stage::Sdf, "upfactor", v).unwrap();
            assert!(e.contains("`upfactor`"), "{e}");
        }
        assert!(refusal(Stage::Sdf, "upfactor", "2").is_none());
        assert!(refusal(Stage::Occupancy, "num_heads", "4").is_none());
        assert!(refusal(Stage::Occupancy, "image_size", "4096").unwrap().contains("`image_size`"));
        assert!(refusal(Stage::Occupancy, "image_size", "12").is_some());
        assert!(refusal(Stage::Sdf, "sdf_clip_value", "nan").is_some());
        assert!(refusal(Stage::Sdf, "noise_schedule", "quadratic").unwrap().contains("noise_schedule"));
        assert!(refusal(Stage::Occupancy, "attention_resolutions", "[16, 8]").is_none());
        assert!(refusal(Stage::Occupancy, "attention_resolutions", "16,x").is_some());
        assert!(refusal(Stage::Occupancy, "use_text_condition", "maybe").is_some());
        let e = validate(Stage::Occupancy, &[("num_heads".to_string(), "0".to_string())].into()).unwrap_err();
        assert!(matches!(&e, Error::ModelConfig { key, value: Some(v), .. } if key == "num_heads" && v == "0"), "{e}");
        let in_file = e.in_model_file(std::path::Path::new("m.safetensors")).to_string();
        assert!(in_file.starts_with("m.safetensors: model config `num_heads` = `0`: expected"), "{in_file}");
        // Training settings are not architecture: not checked.
        assert!(refusal(Stage::Occupancy, "lr", "abc").is_none());
    }
}
