//! Test harness shared by every kernel and runtime test: a validated GPU context that fails
//! the test on any validation message or leaked GPU object, fresh random inputs with a
//! printed seed, and comparisons with explicit tolerances.

pub mod fixtures;
pub mod models;
pub mod reference;
pub mod sparse;

pub use fixtures::{Case, Fixture};
use lasvk_engine::{Context, DeviceSelector, EngineConfig, Tensor};

pub use lasvk_engine::config::env_var;

/// A context with validation on. `finish` (or drop) fails the test on validation messages.
pub struct Gpu {
    ctx: Option<Context>,
}

impl Gpu {
    /// Creates the context. `LAS_VK_TEST_DEVICE` (index or name substring) overrides the device.
    pub fn new() -> Gpu {
        let device = env_var("TEST_DEVICE").map(|s| s.parse::<DeviceSelector>().unwrap());
        let config = EngineConfig { validation: true, device, pipeline_cache: None, ..Default::default() };
        let ctx = Context::new(&config).unwrap_or_else(|e| panic!("cannot create a Vulkan context: {e}"));
        assert!(ctx.validation(), "tests must run with the validation layer");
        Gpu { ctx: Some(ctx) }
    }

    pub fn ctx(&self) -> &Context {
        self.ctx.as_ref().unwrap()
    }

    /// Fails on any pending validation message.
    pub fn assert_clean(&self) {
        let msgs = self.ctx().take_validation_messages();
        assert!(msgs.is_empty(), "validation messages:\n{}", msgs.join("\n"));
    }

    /// Ends the test: no validation messages, no GPU object left alive.
    pub fn finish(mut self) {
        let ctx = self.ctx.take().unwrap();
        if let Err(e) = ctx.shutdown() {
            panic!("teardown: {e}");
        }
    }

    /// Uploads, with a label.
    pub fn upload(&self, data: &[f32], shape: &[usize], label: &str) -> Tensor {
        self.ctx().upload(data, shape, label).unwrap()
    }

    /// Uploads as f16 (rounded to nearest even; `round_f16` gives the values the GPU sees).
    pub fn upload_f16(&self, data: &[f32], shape: &[usize], label: &str) -> Tensor {
        self.ctx().upload_packed_f16(&[(data, shape, label)], &[true], label).unwrap().remove(0)
    }

    /// `upload`, or `upload_f16` when `f16`.
    pub fn upload_weights(&self, data: &[f32], shape: &[usize], label: &str, f16: bool) -> Tensor {
        if f16 {
            self.upload_f16(data, shape, label)
        } else {
            self.upload(data, shape, label)
        }
    }

    /// A device tensor filled with NaN poison, so unwritten elements fail comparisons.
    pub fn poisoned(&self, shape: &[usize], label: &str) -> Tensor {
        self.poisoned_as(shape, lasvk_engine::DType::F32, label)
    }

    /// A poisoned device tensor of any element type (u32 bit sets get the same bit pattern).
    pub fn poisoned_as(&self, shape: &[usize], dtype: lasvk_engine::DType, label: &str) -> Tensor {
        let t = self.ctx().tensor(shape, dtype, label).unwrap();
        self.ctx().poison(&t).unwrap();
        t
    }

    pub fn read(&self, t: &Tensor) -> Vec<f32> {
        self.ctx().read(t).unwrap()
    }

    pub fn upload_u32(&self, data: &[u32], shape: &[usize], label: &str) -> Tensor {
        self.ctx().upload_u32(data, shape, label).unwrap()
    }

    pub fn read_u32(&self, t: &Tensor) -> Vec<u32> {
        self.ctx().read_u32(t).unwrap()
    }
}

impl Default for Gpu {
    fn default() -> Self {
        Gpu::new()
    }
}

impl Drop for Gpu {
    fn drop(&mut self) {
        if let Some(ctx) = &self.ctx {
            let msgs = ctx.take_validation_messages();
            if !msgs.is_empty() && !std::thread::panicking() {
                panic!("validation messages:\n{}", msgs.join("\n"));
            }
        }
    }
}

/// SplitMix64: small, fast, reproducible.
pub struct Rng(u64);

impl Rng {
    /// Seeded from `LAS_VK_TEST_SEED` or the clock; the seed is printed so a failure can be
    /// replayed (`cargo test` shows it for failing tests).
    pub fn fresh(test: &str) -> Rng {
        let seed = env_var("TEST_SEED").and_then(|s| s.parse().ok()).unwrap_or_else(|| {
            std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap().as_nanos() as u64
        });
        println!("{test}: LAS_VK_TEST_SEED={seed}");
        Rng(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [-1, 1).
    pub fn uniform(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }

    pub fn vec(&mut self, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| self.uniform() * scale).collect()
    }
}

/// Fails unless max |got - want| / max |want| <= tol (NaN anywhere fails).
pub fn assert_close_global(what: &str, got: &[f32], want: &[f32], tol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let max_ref = want.iter().fold(0f64, |m, &v| m.max(f64::from(v).abs()));
    let mut worst = (0f64, 0usize);
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        assert!(g.is_finite(), "{what}: element {i} is {g} (unwritten or invalid), expected {w}");
        let e = (f64::from(g) - f64::from(w)).abs();
        if e > worst.0 {
            worst = (e, i);
        }
    }
    let rel = if max_ref > 0.0 { worst.0 / max_ref } else { worst.0 };
    assert!(
        rel <= tol,
        "{what}: max |out-ref| / max |ref| = {rel:.3e} > {tol:.0e} (element {}: got {}, want {})",
        worst.1,
        got[worst.1],
        want[worst.1]
    );
}

/// Fails unless every |got - want| <= atol + rtol * |want| (NaN fails).
pub fn assert_close_each(what: &str, got: &[f32], want: &[f32], atol: f64, rtol: f64) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    for (i, (&g, &w)) in got.iter().zip(want).enumerate() {
        let e = (f64::from(g) - f64::from(w)).abs();
        assert!(
            g.is_finite() && e <= atol + rtol * f64::from(w).abs(),
            "{what}: element {i}: got {g}, want {w} (|err| {e:.3e} > {atol:.0e} + {rtol:.0e} * |want|)"
        );
    }
}

/// `n` values in [-1, 1) from a counter-based hash (splitmix64 of seed x golden ratio +
/// index, top 24 bits): the weights of fixtures too large to store, mirrored exactly by
/// `hash_uniform` in tools/fixtures/make_vit_fixtures.py.
pub fn hash_uniform(seed: u64, n: usize) -> Vec<f32> {
    let base = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    (0..n as u64)
        .map(|i| {
            let mut x = base.wrapping_add(i);
            x ^= x >> 30;
            x = x.wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x ^= x >> 27;
            x = x.wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^= x >> 31;
            ((x >> 40) as f64 / f64::from(1u32 << 24) * 2.0 - 1.0) as f32
        })
        .collect()
}

/// The values f16 storage keeps: each rounded to the nearest f16 and back.
pub fn round_f16(values: &[f32]) -> Vec<f32> {
    use lasvk_engine::half::{f16_to_f32, f32_to_f16};
    values.iter().map(|&v| f16_to_f32(f32_to_f16(v))).collect()
}
