//! The one check of a model's architecture values (`config.*`): `las-vk convert` runs it
//! before writing a model file and every load runs it again, so a value is either accepted by
//! both or refused by both with the same message naming the key. Keys that are absent take
//! the official defaults where the models define one; keys this reader does not use are not
//! checked (converted checkpoints also carry training settings).

use std::collections::BTreeMap;

use crate::model_file::Stage;

/// Largest occupancy grid side accepted (the official models use 64).
pub const MAX_IMAGE_SIZE: usize = 128;
/// Largest channel width accepted (the official models use 32).
pub const MAX_BASE_CHANNELS: usize = 1024;
/// Most attention heads accepted (the official models use 4).
pub const MAX_HEADS: usize = 64;

fn integer(key: &str, v: &str, lo: usize, hi: usize) -> Result<usize, String> {
    match v.trim().parse::<usize>() {
        Ok(n) if (lo..=hi).contains(&n) => Ok(n),
        _ => Err(format!("model config `{key}` = `{v}`: expected a whole number from {lo} to {hi}")),
    }
}

fn boolean(key: &str, v: &str) -> Result<bool, String> {
    match v.trim() {
        "true" | "True" | "1" => Ok(true),
        "false" | "False" | "0" => Ok(false),
        _ => Err(format!("model config `{key}` = `{v}`: expected true or false")),
    }
}

fn positive(key: &str, v: &str, hi: f64) -> Result<f64, String> {
    match v.trim().parse::<f64>() {
        Ok(x) if x > 0.0 && x <= hi => Ok(x),
        _ => Err(format!("model config `{key}` = `{v}`: expected a number above 0 and at most {hi}")),
    }
}

/// A grid side: a multiple of 8 from 8 to `hi`.
fn grid(key: &str, v: &str, hi: usize) -> Result<usize, String> {
    let n = integer(key, v, 8, hi)?;
    if n % 8 != 0 {
        return Err(format!("model config `{key}` = `{v}`: expected a multiple of 8 from 8 to {hi}"));
    }
    Ok(n)
}

/// The attention grid sizes: "16,8", "[16, 8]" or empty.
pub fn attention_resolutions(v: &str, image_size: usize) -> Result<Vec<usize>, String> {
    v.trim()
        .trim_matches(|c| c == '[' || c == ']' || c == '"')
        .split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| integer("attention_resolutions", s, 1, image_size))
        .map(|r| r.map_err(|_| format!("model config `attention_resolutions` = `{v}`: expected grid sizes from 1 to the image size {image_size}")))
        .collect()
}

/// Checks every architecture value of a `stage` model; the error names the key and value.
pub fn validate(stage: Stage, config: &BTreeMap<String, String>) -> Result<(), String> {
    let get = |k: &str| config.get(k).map(String::as_str);
    if let Some(v) = get("base_channels") {
        integer("base_channels", v, 1, MAX_BASE_CHANNELS)?;
    }
    if let Some(v) = get("noise_schedule") {
        v.parse::<crate::schedule::Schedule>().map_err(|e| format!("model config `noise_schedule`: {e}"))?;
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
                    return Err(format!(
                        "model config `upfactor` = `{v}`: only 2 is supported (the official SDF models use 2)"
                    ));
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

    fn check(stage: Stage, key: &str, value: &str) -> Result<(), String> {
        validate(stage, &[(key.to_string(), value.to_string())].into())
    }

    #[test]
    fn absurd_values_name_their_key() {
        for v in ["abc", "-1", "0", "65", "4.5", ""] {
            let e = check(Stage::Occupancy, "num_heads", v).unwrap_err();
            assert!(e.contains("`num_heads`") && e.contains(&format!("`{v}`")), "{e}");
        }
        for v in ["0", "3", "1e6", "1000000.0", "two"] {
            let e = check(Stage::Sdf, "upfactor", v).unwrap_err();
            assert!(e.contains("`upfactor`"), "{e}");
        }
        assert!(check(Stage::Sdf, "upfactor", "2").is_ok());
        assert!(check(Stage::Occupancy, "num_heads", "4").is_ok());
        assert!(check(Stage::Occupancy, "image_size", "4096").unwrap_err().contains("`image_size`"));
        assert!(check(Stage::Occupancy, "image_size", "12").is_err());
        assert!(check(Stage::Sdf, "sdf_clip_value", "nan").is_err());
        assert!(check(Stage::Sdf, "noise_schedule", "quadratic").unwrap_err().contains("noise_schedule"));
        assert!(check(Stage::Occupancy, "attention_resolutions", "[16, 8]").is_ok());
        assert!(check(Stage::Occupancy, "attention_resolutions", "16,x").is_err());
        assert!(check(Stage::Occupancy, "use_text_condition", "maybe").is_err());
        // Training settings are not architecture: not checked.
        assert!(check(Stage::Occupancy, "lr", "abc").is_ok());
    }
}
