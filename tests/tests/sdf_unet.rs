//! The whole sparse SDF U-Net against the ocnn-based model of `tools/fixtures/ocnn_unet.py`
//! (base 8, a batch of 2 shapes at 64^3 leaves, every weight random including block2, one
//! log-SNR per sample), and its parameter list against the official checkpoint's keys.

use lasvk_engine::sparse::{CoarseCells, SparseStructure};
use lasvk_graph::sdf_unet::{SdfUnetConfig, SdfUnetForward, SdfUnetWeights, LEVELS};
use lasvk_graph::weights::Precision;
use lasvk_tests::sparse::{coords, permute_rows};
use lasvk_tests::{assert_close_global, Fixture, Gpu};

/// ~60 layers of f32 in two summation orders (ocnn's own fp32 check: 1.4e-5).
const TOL: f64 = 1e-4;

#[test]
fn sdf_unet_matches_ocnn() {
    let gpu = Gpu::new();
    let fixture = Fixture::sparse("unet");
    for case in fixture.cases() {
        let cfg = SdfUnetConfig { base_channels: case.usize("base_channels"), time_freqs: 16 };
        let cells = CoarseCells::sorted(case.usize("r0"), case.usize("batch"), case.coords("cells")).unwrap();
        let s = SparseStructure::from_cells(gpu.ctx(), &cells, LEVELS).unwrap();
        // f16 conv weights (`--precision f16`) round each weight by up to 2^-11 relative.
        for (precision, tol) in [(Precision::F32, TOL), (Precision::F16, 1e-2)] {
            let w = SdfUnetWeights::load_with(gpu.ctx(), cfg, precision, |name| {
                let key = format!("param.{name}");
                case.has(&key).then(|| case.tensor(&key))
            })
            .unwrap();
            let f = SdfUnetForward::record(gpu.ctx(), &w, &s).unwrap();
            let leaves = coords(&gpu, &s.levels[0]);
            let x = permute_rows(&case.tensor("x").0, 1, &case.coords("x_coords"), &leaves);
            gpu.ctx().poison(&f.output).unwrap();
            let out = f.run(gpu.ctx(), &x, &case.tensor("t").0).unwrap();
            let got = permute_rows(&out, 1, &leaves, &case.coords("x_coords"));
            assert_close_global(&format!("{} {precision:?}", case.id()), &got, &case.tensor("out").0, tol);
            drop((f, w));
        }
        drop(s);
    }
    gpu.finish();
}

#[test]
fn sdf_unet_parameters_match_the_official_keys() {
    let tsv = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/keys/sdf_128.keys.tsv");
    let text = std::fs::read_to_string(tsv).unwrap_or_else(|e| panic!("{tsv}: {e}"));
    let mut want: Vec<(String, Vec<usize>)> = text
        .lines()
        .skip(1)
        .filter_map(|l| l.split_once('\t'))
        .map(|(k, shape)| {
            let name = k.strip_prefix("ema_model.denoise_fn.").unwrap_or(k);
            (name.to_string(), shape.split('x').map(|v| v.trim().parse().unwrap()).collect())
        })
        .collect();
    let mut got = SdfUnetConfig::OFFICIAL.parameters();
    want.sort();
    got.sort();
    assert!(!want.is_empty(), "{tsv}: no keys");
    assert_eq!(got, want);
    let count: usize = got.iter().map(|(_, s)| s.iter().product::<usize>()).sum();
    assert_eq!(count, 27_586_769, "official parameter count");
}

/// A whole SDF sampling run (4 DDPM steps, clamped x0) against the PyTorch / ocnn sampler with
/// the same Philox noise (`tools/fixtures/make_sdf_sampling_fixture.py`): leaves within 1e-3.
#[test]
fn sdf_sampling_matches_the_reference() {
    use lasvk_graph::sampler::{SampleOptions, SdfSampler};
    use lasvk_graph::schedule::Schedule;
    let gpu = Gpu::new();
    let model = Fixture::sparse("unet");
    let model = model.cases().into_iter().find(|c| c.name == "batch2").unwrap();
    let run = Fixture::sparse("sdf_sampling");
    let run = run.cases().into_iter().next().unwrap();
    let cfg = SdfUnetConfig { base_channels: run.usize("base_channels"), time_freqs: 16 };
    let w = SdfUnetWeights::load(gpu.ctx(), cfg, |name| {
        let key = format!("param.{name}");
        model.has(&key).then(|| model.tensor(&key))
    })
    .unwrap();
    let cells = CoarseCells::sorted(run.usize("r0"), run.usize("batch"), run.coords("cells")).unwrap();
    let s = SparseStructure::from_cells(gpu.ctx(), &cells, LEVELS).unwrap();
    let sampler = SdfSampler::new(gpu.ctx(), &w, &s).unwrap();
    let opts = SampleOptions { steps: run.usize("steps"), schedule: Schedule::Linear, seed: run.usize("seed") as u64 };
    sampler.run(gpu.ctx(), &opts, false, |_| Ok(())).unwrap();
    let leaves = coords(&gpu, &s.levels[0]);
    let got = permute_rows(&sampler.leaves(gpu.ctx()).unwrap(), 1, &leaves, &run.coords("x_coords"));
    lasvk_tests::assert_close_each("sdf sampling", &got, &run.tensor("x").0, 1e-3, 1e-3);
    // Replayed with injected noise (the same values, in the structure's row order).
    let n = leaves.len();
    let row = |tag: u32| {
        (0..n as u32).map(|i| lasvk_tests::reference::rng::noise(opts.seed, tag, i) as f32).collect::<Vec<_>>()
    };
    let mut noise = vec![row(lasvk_graph::sampler::INITIAL_NOISE_TAG)];
    noise.extend((0..opts.steps as u32).map(row));
    let injected = SdfSampler::with_injected_noise(gpu.ctx(), &w, &s).unwrap();
    injected.run_injected(gpu.ctx(), &opts, false, &noise).unwrap();
    let got = permute_rows(&injected.leaves(gpu.ctx()).unwrap(), 1, &leaves, &run.coords("x_coords"));
    lasvk_tests::assert_close_each("sdf sampling, injected noise", &got, &run.tensor("x").0, 1e-3, 1e-3);
    drop((sampler, injected, s, w));
    gpu.finish();
}
