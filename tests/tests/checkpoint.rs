//! The Rust reader of PyTorch Lightning checkpoints against a file `torch.save` wrote
//! (`tools/fixtures/make_checkpoint_fixture.py`): every EMA and raw weight, a non-contiguous,
//! an f16, a bf16 and a 0-d tensor, the hyper-parameters (a dict subclass), loading the SDF
//! U-Net from it, and clear errors for damaged files.

use std::path::PathBuf;

use lasvk_graph::checkpoint::{Checkpoint, Hyper};
use lasvk_graph::sdf_unet::{SdfUnetConfig, SdfUnetWeights};
use lasvk_tests::Gpu;
use safetensors::SafeTensors;

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/checkpoint")
}

#[test]
fn reads_every_tensor_exactly() {
    let ckpt = Checkpoint::open(&dir().join("sdf_base2.ckpt")).unwrap();
    let expected = std::fs::read(dir().join("sdf_base2.expected.safetensors")).unwrap();
    let expected = SafeTensors::deserialize(&expected).unwrap();
    let ema = ckpt.tensors("ema_model.denoise_fn.").unwrap();
    let raw = ckpt.tensors("model.denoise_fn.").unwrap();
    let extra = ckpt.tensors("extra.").unwrap();
    assert_eq!(ema.len(), SdfUnetConfig { base_channels: 2, time_freqs: 16 }.parameters().len());
    assert_eq!(raw.len(), ema.len());
    let mut checked = 0;
    for (key, view) in expected.tensors() {
        let (group, name) = key.split_once('.').unwrap();
        let got = match group {
            "ema" => &ema[name],
            "model" => &raw[name],
            _ => &extra[name],
        };
        let want: Vec<f32> = view.data().chunks_exact(4).map(|c| f32::from_le_bytes(c.try_into().unwrap())).collect();
        assert_eq!(got.shape, view.shape(), "{key}: shape");
        assert_eq!(got.values, want, "{key}: values");
        checked += 1;
    }
    assert_eq!(checked, 2 * ema.len() + 4);
    assert_eq!(extra["transposed"].shape, vec![5, 3]);
    assert_eq!(extra["half"].storage, "HalfStorage");
    assert_eq!(extra["scalar"].shape, Vec::<usize>::new());
}

#[test]
fn reads_hyper_parameters() {
    let ckpt = Checkpoint::open(&dir().join("sdf_base2.ckpt")).unwrap();
    let hp = ckpt.hyper_parameters().unwrap();
    assert_eq!(hp["base_channels"], Hyper::Int(2));
    assert_eq!(hp["upfactor"], Hyper::Int(2));
    assert_eq!(hp["sdf_clip_value"], Hyper::Float(0.05));
    assert_eq!(hp["noise_schedule"], Hyper::Str("linear".into()));
    assert_eq!(hp["verbose"], Hyper::Bool(false));
    assert_eq!(hp["results_folder"], Hyper::Null);
    assert_eq!(hp["attention_resolutions"], Hyper::List(vec![Hyper::Int(8), Hyper::Int(4)]));
    assert_eq!(ckpt.object().get("global_step").and_then(|v| v.as_int()), Some(1234));
}

#[test]
fn sdf_unet_loads_from_the_checkpoint() {
    let gpu = Gpu::new();
    let ckpt = Checkpoint::open(&dir().join("sdf_base2.ckpt")).unwrap();
    let ema = ckpt.tensors("ema_model.denoise_fn.").unwrap();
    let cfg = SdfUnetConfig { base_channels: 2, time_freqs: 16 };
    let w = SdfUnetWeights::load(gpu.ctx(), cfg, |name| ema.get(name).map(|t| (t.values.clone(), t.shape.clone())))
        .unwrap();
    drop(w);
    // A wrong base channel count is named with the tensor and both shapes.
    let cfg4 = SdfUnetConfig { base_channels: 4, time_freqs: 16 };
    let e = SdfUnetWeights::load(gpu.ctx(), cfg4, |name| ema.get(name).map(|t| (t.values.clone(), t.shape.clone())))
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("`time_emb.0.weight` has shape [8, 33], expected [16, 33]"), "{e}");
    gpu.finish();
}

#[test]
fn damaged_files_give_clear_errors() {
    let bytes = std::fs::read(dir().join("sdf_base2.ckpt")).unwrap();
    let err = |b: Vec<u8>| Checkpoint::from_bytes(b).err().expect("must fail").to_string();
    assert!(err(b"not a zip at all, really".to_vec()).contains("not a zip archive"));
    let e = err(bytes[..bytes.len() / 2].to_vec());
    assert!(e.contains("truncated"), "{e}");
    let e = Checkpoint::open(&dir().join("missing.ckpt")).err().unwrap().to_string();
    assert!(e.contains("missing.ckpt"), "{e}");
}
