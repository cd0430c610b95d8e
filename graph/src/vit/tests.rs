//! The declaration against timm's names and shapes (written out here as the reference), and
//! the converter's checks.

use super::*;

const SMALL: VitConfig =
    VitConfig { image_size: 4, patch: 2, width: 8, depth: 2, heads: 2, mlp: 16, pre_norm: false, eps: 1e-6 };

/// timm's `state_dict()` of a VisionTransformer, in module order.
fn timm_parameters(cfg: &VitConfig) -> Vec<(String, Vec<usize>)> {
    let (c, h, p) = (cfg.width, cfg.mlp, cfg.patch);
    let mut v: Vec<(String, Vec<usize>)> = vec![
        ("cls_token".into(), vec![1, 1, c]),
        ("pos_embed".into(), vec![1, cfg.tokens(), c]),
        ("patch_embed.proj.weight".into(), vec![c, 3, p, p]),
    ];
    let norm = |v: &mut Vec<(String, Vec<usize>)>, n: &str| {
        v.push((format!("{n}.weight"), vec![c]));
        v.push((format!("{n}.bias"), vec![c]));
    };
    if cfg.pre_norm {
        norm(&mut v, "norm_pre");
    } else {
        v.push(("patch_embed.proj.bias".into(), vec![c]));
    }
    for i in 0..cfg.depth {
        norm(&mut v, &format!("blocks.{i}.norm1"));
        for (name, out, inp) in [("attn.qkv", 3 * c, c), ("attn.proj", c, c)] {
            v.push((format!("blocks.{i}.{name}.weight"), vec![out, inp]));
            v.push((format!("blocks.{i}.{name}.bias"), vec![out]));
        }
        norm(&mut v, &format!("blocks.{i}.norm2"));
        for (name, out, inp) in [("mlp.fc1", h, c), ("mlp.fc2", c, h)] {
            v.push((format!("blocks.{i}.{name}.weight"), vec![out, inp]));
            v.push((format!("blocks.{i}.{name}.bias"), vec![out]));
        }
    }
    norm(&mut v, "norm");
    v
}

#[test]
fn declares_timms_parameters_in_order() {
    for pre_norm in [false, true] {
        let cfg = VitConfig { pre_norm, ..SMALL };
        assert_eq!(cfg.parameters(), timm_parameters(&cfg), "pre_norm {pre_norm}");
    }
    assert_eq!(VitConfig::VIT_H14.parameters().len(), 3 + 2 + 32 * 12 + 2);
}

#[test]
fn converter_checks_name_the_tensor() {
    let all = SMALL.parameters();
    let check = |drop: Option<&str>, change: Option<(&str, Vec<usize>)>, extra: Option<&str>| {
        let mut t: BTreeMap<String, Vec<usize>> = all.iter().cloned().collect();
        if let Some(d) = drop {
            t.remove(d);
        }
        if let Some((n, s)) = change {
            t.insert(n.to_string(), s);
        }
        if let Some(e) = extra {
            t.insert(e.to_string(), vec![1]);
        }
        SMALL.check_tensors(t.iter().map(|(k, s)| (k.as_str(), s.as_slice())))
    };
    assert!(check(None, None, None).is_ok());
    let e = check(Some("blocks.1.mlp.fc2.bias"), None, None).unwrap_err();
    assert!(matches!(&e, VitError::MissingParameter { name } if name == "blocks.1.mlp.fc2.bias"), "{e:?}");
    assert_eq!(e.to_string(), "ViT parameter `blocks.1.mlp.fc2.bias` is missing");
    let e = check(None, Some(("pos_embed", vec![1, 4, 8])), None).unwrap_err();
    assert_eq!(e.to_string(), "ViT parameter `pos_embed` has shape [1, 4, 8], expected [1, 5, 8]");
    let e = check(None, None, Some("blocks.0.ls1.gamma")).unwrap_err();
    assert!(matches!(&e, VitError::UnknownParameter { name, .. } if name == "blocks.0.ls1.gamma"), "{e:?}");
    let e = VitConfig { heads: 3, ..SMALL }.check_tensors([]).unwrap_err();
    assert!(matches!(e, VitError::Config(_)), "{e:?}");
    let in_file = VitError::MissingTensor { name: "visual.conv1.weight".into() }.in_file(Path::new("clip.bin"));
    assert_eq!(in_file.to_string(), "clip.bin: tensor `visual.conv1.weight` is missing");
}
