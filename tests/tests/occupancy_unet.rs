//! The whole occupancy U-Net against a PyTorch model written from docs/spec-notes.md section 2
//! (`tools/fixtures/make_occupancy_fixtures.py`): R = 8 text-conditioned with self-attention
//! (2 heads, batch 2) and R = 32 unconditional with self-attention; every weight random. And
//! the parameter list of the official category model against its checkpoint key table.

use lasvk_graph::occupancy_unet::{OccupancyConfig, OccupancyForward, OccupancyWeights};
use lasvk_graph::weights::Precision;
use lasvk_tests::{assert_close_global, Fixture, Gpu};

/// ~40 layers of f32 in different summation orders.
const TOL: f64 = 1e-4;

/// Weight storage and its tolerance against the f32 PyTorch model: f16 conv weights
/// (`--precision f16`) round each weight by up to 2^-11 relative.
const PRECISIONS: [(Precision, f64); 2] = [(Precision::F32, TOL), (Precision::F16, 1e-2)];

#[test]
fn occupancy_unet_matches_pytorch() {
    let gpu = Gpu::new();
    for case in Fixture::unet("occupancy").cases().into_iter().filter(|c| c.has("out")) {
        let attention = case_list(&case, "attention");
        let cfg = OccupancyConfig {
            image_size: case.usize("image_size"),
            base_channels: case.usize("base_channels"),
            attention_resolutions: attention,
            num_heads: case.usize("heads"),
            text: case.flag("text"),
            sketch: false,
            sketch_dim: 1280,
        };
        for (precision, tol) in PRECISIONS {
            let w = OccupancyWeights::load_with(gpu.ctx(), cfg.clone(), precision, |name| {
                let key = format!("param.{name}");
                case.has(&key).then(|| case.tensor(&key))
            })
            .unwrap();
            let batch = case.usize("batch");
            let f = OccupancyForward::record(gpu.ctx(), &w, batch).unwrap();
            gpu.ctx().poison(&f.output).unwrap();
            let text = cfg.text.then(|| case.tensor("text").0);
            let out = f
                .run(
                    gpu.ctx(),
                    &case.tensor("x").0,
                    &case.tensor("self_cond").0,
                    &case.tensor("log_snr").0,
                    text.as_deref(),
                )
                .unwrap();
            assert_close_global(&format!("{} {precision:?}", case.id()), &out, &case.tensor("out").0, tol);
            drop((f, w));
        }
    }
    gpu.finish();
}

/// A whole guided sampling run (8 steps, 2 shapes, w = 2) against the PyTorch sampler with the
/// same Philox noise: identical occupied cells, values within 1e-3.
#[test]
fn occupancy_sampling_matches_pytorch() {
    use lasvk_graph::sampler::{OccupancySampler, SampleOptions};
    use lasvk_graph::schedule::Schedule;
    let gpu = Gpu::new();
    let fixture = Fixture::unet("occupancy");
    let cases = fixture.cases();
    let run = cases.iter().find(|c| c.name == "r8_text_sample").expect("sampling case");
    let model = cases.iter().find(|c| c.name == "r8_text").expect("model case");
    let cfg = OccupancyConfig {
        image_size: model.usize("image_size"),
        base_channels: model.usize("base_channels"),
        attention_resolutions: case_list(model, "attention"),
        num_heads: model.usize("heads"),
        text: true,
        sketch: false,
        sketch_dim: 1280,
    };
    let w = OccupancyWeights::load(gpu.ctx(), cfg, |name| {
        let key = format!("param.{name}");
        model.has(&key).then(|| model.tensor(&key))
    })
    .unwrap();
    let guidance = run.f64("guidance") as f32;
    let sampler = OccupancySampler::new(gpu.ctx(), &w, run.usize("batch"), guidance).unwrap();
    let seed: u64 = run.usize("seed") as u64;
    let opts = SampleOptions { steps: run.usize("steps"), schedule: Schedule::Linear, seed };
    // A progress error cancels after that step.
    let mut seen = 0;
    let cancel = |s| {
        seen = s;
        if s == 1 {
            Err(lasvk_engine::Error::Cancelled)
        } else {
            Ok(())
        }
    };
    let cancelled = sampler.run(gpu.ctx(), &opts, Some(&run.tensor("cond").0), Some(&run.tensor("uncond").0), cancel);
    assert!(cancelled.as_ref().is_err_and(lasvk_graph::Error::is_cancelled) && seen == 1, "{cancelled:?} after {seen}");
    let mut seen = 0;
    let count = |s| {
        seen = s;
        Ok(())
    };
    sampler.run(gpu.ctx(), &opts, Some(&run.tensor("cond").0), Some(&run.tensor("uncond").0), count).unwrap();
    assert_eq!(seen, opts.steps);
    let got = sampler.final_x(gpu.ctx()).unwrap();
    let want = run.tensor("x").0;
    let occupied = |v: &[f32]| v.iter().map(|&x| x > 0.0).collect::<Vec<_>>();
    assert_eq!(occupied(&got), occupied(&want), "occupied cells differ");
    lasvk_tests::assert_close_each("sampled x", &got, &want, 1e-3, 1e-3);

    // The same run with its noise injected from a .npy file (initial + one row per step).
    let n = got.len();
    let mut rows = vec![noise_row(seed, lasvk_graph::sampler::INITIAL_NOISE_TAG, n)];
    rows.extend((0..opts.steps as u32).map(|s| noise_row(seed, s, n)));
    let path = std::env::temp_dir().join(format!("lasvk-noise-{}.npy", std::process::id()));
    lasvk_graph::npy::write_f32(&path, &[rows.len(), n], &rows.concat()).unwrap();
    let (shape, flat) = lasvk_graph::npy::read(&path).unwrap().into_floats("noise").unwrap();
    let _ = std::fs::remove_file(&path);
    let noise: Vec<Vec<f32>> = flat.chunks(shape[1]).map(<[f32]>::to_vec).collect();
    let injected = OccupancySampler::with_injected_noise(gpu.ctx(), &w, run.usize("batch"), guidance).unwrap();
    injected
        .run_injected(gpu.ctx(), &opts, Some(&run.tensor("cond").0), Some(&run.tensor("uncond").0), &noise)
        .unwrap();
    let replayed = injected.final_x(gpu.ctx()).unwrap();
    assert_eq!(occupied(&replayed), occupied(&want), "injected run: occupied cells differ");
    lasvk_tests::assert_close_each("injected run", &replayed, &want, 1e-3, 1e-3);
    let e = injected.run_injected(gpu.ctx(), &opts, None, None, &noise[..2]).unwrap_err().to_string();
    assert!(e.contains("condition") || e.contains("injected noise"), "{e}");
    drop((sampler, injected, w));
    gpu.finish();
}

/// The kernels' Philox noise for elements 0..n at counter word `tag`.
fn noise_row(seed: u64, tag: u32, n: usize) -> Vec<f32> {
    (0..n as u32).map(|i| lasvk_tests::reference::rng::noise(seed, tag, i) as f32).collect()
}

fn case_list(case: &lasvk_tests::Case, key: &str) -> Vec<usize> {
    case.f64_list(key).into_iter().map(|v| v as usize).collect()
}

#[test]
fn official_category_parameters_match_the_checkpoint_keys() {
    let want = key_table("occupancy_category_64");
    let mut got = OccupancyConfig::official_category().parameters().unwrap();
    got.sort();
    assert_eq!(got, want);
    let count: usize = got.iter().map(|(_, s)| s.iter().product::<usize>()).sum();
    assert!((28_200_000..28_400_000).contains(&count), "{count} parameters (spec: 28.3 M)");
}

/// The official sketch model's parameter names and shapes (spec/keys/occupancy_sketch_64):
/// no text, cross-attention at 8^3 and 4^3 and in the middle, ViT-H features (1280).
#[test]
fn official_sketch_parameters_match_the_checkpoint_keys() {
    let want = key_table("occupancy_sketch_64");
    let cfg = OccupancyConfig { text: false, sketch: true, ..OccupancyConfig::official_category() };
    let mut got = cfg.parameters().unwrap();
    got.sort();
    assert_eq!(got, want);
    let count: usize = got.iter().map(|(_, s)| s.iter().product::<usize>()).sum();
    assert!((39_500_000..39_700_000).contains(&count), "{count} parameters (spec: 39.6 M)");
}

/// `tests/fixtures/keys/<name>.keys.tsv` (the official parameter names and shapes): (parameter, shape), sorted.
fn key_table(name: &str) -> Vec<(String, Vec<usize>)> {
    let tsv = format!("{}/fixtures/keys/{name}.keys.tsv", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&tsv).unwrap_or_else(|e| panic!("{tsv}: {e}"));
    let mut keys: Vec<(String, Vec<usize>)> = text
        .lines()
        .skip(1)
        .filter_map(|l| l.split_once('\t'))
        .map(|(k, s)| (k.to_string(), s.split('x').map(|v| v.trim().parse().unwrap()).collect()))
        .collect();
    keys.sort();
    keys
}
