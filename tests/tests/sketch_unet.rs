//! The sketch-conditioned occupancy U-Net (view-aware cross-attention at 8^3 and 4^3, output
//! replacing x) against the PyTorch reference of tools/fixtures/make_sketch_unet_fixtures.py:
//! batch 2 with a different camera per sample, every predefined view (elevation 20), one at
//! elevation 0, two custom cameras, kernel sizes 4 and 2, and unmasked attention.

use lasvk_graph::occupancy_unet::{
    OccupancyConfig, OccupancyForward, OccupancyWeights, SketchSetup, OFFICIAL_SKETCH_DIM, SKETCH_TOKENS,
};
use lasvk_tests::{assert_close_global, hash_uniform, Fixture, Gpu};

const TOL: f64 = 1e-4;

use lasvk_tests::models::hashed_occupancy_weights as hashed;

#[test]
fn sketch_unet_matches_pytorch() {
    let gpu = Gpu::new();
    let fixture = Fixture::unet("sketch_unet");
    let cases = fixture.cases();
    assert_eq!(cases.len(), 5);
    for case in cases {
        let cfg = OccupancyConfig {
            image_size: case.usize("image_size"),
            base_channels: case.usize("base_channels"),
            attention_resolutions: vec![case.usize("attention")],
            num_heads: case.usize("heads"),
            text: false,
            sketch: true,
            sketch_dim: OFFICIAL_SKETCH_DIM,
        };
        let (names, mut weights) = hashed(&cfg, case.usize("weights_seed") as u64);
        assert_eq!(names.join(","), case.param_str("keys"), "parameter names and order as PyTorch's state_dict");
        let w = OccupancyWeights::load(gpu.ctx(), cfg.clone(), |n| weights.remove(n)).unwrap();
        let masked = case.flag("masked");
        let setup = SketchSetup { kernel_size: case.f64("kernel") as f32, masked };
        let batch = case.usize("batch");
        let fwd = OccupancyForward::record_with(gpu.ctx(), &w, batch, setup).unwrap();
        let sketch = fwd.sketch.as_ref().unwrap();
        let ci = case.usize("index") as u64;
        let r = cfg.image_size;
        let n = batch * r * r * r;
        let x: Vec<f32> = hash_uniform(500 + ci, n).into_iter().map(|v| v * 1.5).collect();
        let sc = hash_uniform(600 + ci, n);
        gpu.ctx()
            .write(&sketch.features, &hash_uniform(700 + ci, batch * SKETCH_TOKENS * OFFICIAL_SKETCH_DIM))
            .unwrap();
        assert_eq!(sketch.projection.is_some(), masked);
        if let Some(p) = &sketch.projection {
            gpu.ctx().write(p, &case.tensor("projection").0).unwrap();
        }
        gpu.ctx().poison(&fwd.output).unwrap();
        let got = fwd.run(gpu.ctx(), &x, &sc, &case.tensor("log_snr").0, None).unwrap();
        let stride = case.usize("stride");
        let sampled: Vec<f32> = got.iter().step_by(stride).copied().collect();
        let (want, _) = case.tensor("out_every5");
        assert_eq!(sampled.len(), want.len());
        assert!(got.iter().all(|v| v.is_finite()), "{}: non-finite output", case.id());
        assert_close_global(&format!("sketch U-Net {}", case.id()), &sampled, &want, TOL);
        drop((fwd, w));
    }
    gpu.finish();
}

#[test]
fn sketch_unet_rejects_small_kernels_and_text_plus_sketch() {
    let gpu = Gpu::new();
    let cfg = lasvk_tests::models::small_sketch_config(48);
    let (_, mut weights) = hashed(&cfg, 1);
    let w = OccupancyWeights::load(gpu.ctx(), cfg.clone(), |n| weights.remove(n)).unwrap();
    let e = OccupancyForward::record_with(gpu.ctx(), &w, 1, SketchSetup { kernel_size: 0.6, masked: true })
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("kernel size 0.6 is too small"), "{e}");
    let both = OccupancyConfig { text: true, ..cfg };
    assert!(both.parameters().unwrap_err().to_string().contains("not both"));
    drop(w);
    gpu.finish();
}
