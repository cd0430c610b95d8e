//! A deterministic mutation fuzzer for every input parser, inside the normal test suite:
//! fixed seeds, a bounded number of iterations and a time cap per target (a few seconds in
//! release). Each mutated input must give `Ok` or an error with a message; a panic fails the
//! test with the target, seed and iteration to reproduce it.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use lasvk_graph::checkpoint::Checkpoint;
use lasvk_graph::mesh::import::decode_mesh;
use lasvk_graph::model_file::{ModelFile, Stage};

const ITERATIONS: usize = 1500;
const TIME_CAP: Duration = Duration::from_secs(3);

/// xorshift64*: reproducible without a dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Tokens that tend to reach edge cases in text formats and headers.
const TOKENS: &[&[u8]] = &[
    b"-1",
    b"0",
    b"-2",
    b"4294967296",
    b"18446744073709551615",
    b"nan",
    b"inf",
    b"1e308",
    b"[",
    b"]",
    b"{",
    b"}",
    b"\"",
    b"..",
    b"/",
    b"%2e",
    b"\xff\xff\xff\xff",
    b"\x00\x00\x00\x80",
    b"\x7f\xff\xff\xff",
    b"(",
    b")",
    b"\n",
];

fn mutate(rng: &mut Rng, seed: &[u8], window: usize) -> Vec<u8> {
    let mut b = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        let at = rng.below(window.min(b.len()).max(1)).min(b.len());
        match rng.below(7) {
            0 if at < b.len() => b[at] ^= 1 << rng.below(8),
            1 if at < b.len() => b[at] = [0, 0xFF, 0x7F, 0x80, b'0', b'9'][rng.below(6)],
            2 => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                b.drain(at.min(end)..end);
            }
            3 => {
                let t = TOKENS[rng.below(TOKENS.len())];
                b.splice(at..at, t.iter().copied());
            }
            4 => {
                let n = 1 + rng.below(16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                b.splice(at..at, bytes);
            }
            5 => {
                let end = (at + 1 + rng.below(64)).min(b.len());
                let copy = b[at.min(end)..end].to_vec();
                b.splice(end..end, copy);
            }
            _ => b.truncate(rng.below(b.len() + 1)),
        }
    }
    b
}

/// Runs `parse` on mutations of `seed` (only the first `window` bytes are mutated).
fn fuzz(name: &str, seed_value: u64, seed: &[u8], window: usize, parse: impl Fn(&[u8]) -> Result<(), String>) {
    let mut rng = Rng(seed_value);
    let t0 = Instant::now();
    let mut errors = 0;
    for i in 0..ITERATIONS {
        if t0.elapsed() > TIME_CAP {
            break;
        }
        let input = mutate(&mut rng, seed, window);
        match catch_unwind(AssertUnwindSafe(|| parse(&input))) {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                assert!(!e.trim().is_empty(), "{name}: empty error message (iteration {i}, seed {seed_value})");
                errors += 1;
            }
            Err(_) => panic!("{name}: panicked at iteration {i} (seed {seed_value}, {} input bytes)", input.len()),
        }
    }
    // The mutations must reach the checks, or the target tests nothing.
    assert!(errors > 0, "{name}: no mutated input was rejected");
}

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

fn corpus(name: &str) -> Vec<u8> {
    std::fs::read(repo("tools/tests/hostile/corpus").join(name)).unwrap()
}

/// A stored zip with correct CRC-32s (so that mutations of an entry reach its parser).
fn zip(entries: &[(&str, &[u8])]) -> Vec<u8> {
    let (mut out, mut central) = (Vec::new(), Vec::new());
    for (name, data) in entries {
        let crc = crc32fast::hash(data);
        let offset = out.len() as u32;
        let header = |sig: u32, central: bool| {
            let mut h = sig.to_le_bytes().to_vec();
            if central {
                h.extend(20u16.to_le_bytes());
            }
            h.extend([20, 0, 0, 0, 0, 0, 0, 0, 0, 0]);
            h.extend(crc.to_le_bytes());
            h.extend((data.len() as u32).to_le_bytes());
            h.extend((data.len() as u32).to_le_bytes());
            h.extend((name.len() as u16).to_le_bytes());
            h.extend(0u16.to_le_bytes());
            if central {
                h.extend([0; 10]);
                h.extend(offset.to_le_bytes());
            }
            h.extend(name.as_bytes());
            h
        };
        out.extend(header(0x0403_4b50, false));
        out.extend_from_slice(data);
        central.extend(header(0x0201_4b50, true));
    }
    let (dir, size) = (out.len() as u32, central.len() as u32);
    out.extend(central);
    out.extend(0x0605_4b50u32.to_le_bytes());
    out.extend([0; 4]);
    out.extend((entries.len() as u16).to_le_bytes());
    out.extend((entries.len() as u16).to_le_bytes());
    out.extend(size.to_le_bytes());
    out.extend(dir.to_le_bytes());
    out.extend([0; 2]);
    out
}

fn use_checkpoint(bytes: Vec<u8>) -> Result<(), String> {
    let c = Checkpoint::from_bytes(bytes).map_err(|e| e.to_string())?;
    c.hyper_parameters().map_err(|e| e.to_string())?;
    c.tensors("").map_err(|e| e.to_string())?;
    lasvk_graph::convert::convert(&c, true, "fuzz").map(drop).map_err(|e| e.to_string())
}

#[test]
fn zip_writer_makes_readable_archives() {
    // The fuzz targets below rely on it: an unmutated pickle must load.
    let c = Checkpoint::from_bytes(zip(&[("a/data.pkl", b"\x80\x02K\x07.")])).unwrap();
    assert_eq!(c.object().as_int(), Some(7));
}

#[test]
fn checkpoint_archives() {
    let seed = std::fs::read(repo("tests/fixtures/checkpoint/sdf_base2.ckpt")).unwrap();
    // The directory at the end and the first local header: the record checks, not the CRC.
    let tail = seed.len() - 600;
    fuzz("zip records", 1, &seed[tail..], 600, |m| {
        let mut b = seed[..tail].to_vec();
        b.extend_from_slice(m);
        use_checkpoint(b)
    });
    fuzz("zip head", 2, &seed, 200, |m| use_checkpoint(m.to_vec()));
}

#[test]
fn pickles() {
    // The fixture's data.pkl is its first entry: after a 30-byte header and the name.
    let ckpt = std::fs::read(repo("tests/fixtures/checkpoint/sdf_base2.ckpt")).unwrap();
    let name_len = usize::from(u16::from_le_bytes([ckpt[26], ckpt[27]]));
    let extra_len = usize::from(u16::from_le_bytes([ckpt[28], ckpt[29]]));
    let start = 30 + name_len + extra_len;
    // The sizes may sit in a data descriptor: the pickle ends where the next entry starts.
    let size = ckpt[start..].windows(4).position(|w| w == b"PK\x03\x04").unwrap();
    let pkl = &ckpt[start..start + size];
    assert_eq!(pkl[0], 0x80, "a pickle");
    let storage = [0u8; 64];
    for (i, window) in [(3u64, 400), (4, pkl.len())] {
        fuzz("pickle", i, pkl, window, |m| use_checkpoint(zip(&[("a/data.pkl", m), ("a/data/0", &storage)])));
    }
    // Tensor records and configs: the corpus's small archives, mutated as a whole.
    for (i, name) in
        ["tensor_stride_beyond.ckpt", "config_upfactor_3.ckpt", "pkl_dup_bomb_60_in_hp.ckpt"].iter().enumerate()
    {
        let seed = corpus(name);
        fuzz(name, 10 + i as u64, &seed, seed.len(), |m| use_checkpoint(m.to_vec()));
    }
}

fn small_model() -> Vec<u8> {
    let dir = std::env::temp_dir().join(format!("lasvk-fuzz-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("m.safetensors");
    let model = ModelFile {
        stage: Stage::Occupancy,
        config: [
            ("image_size", "32"),
            ("base_channels", "8"),
            ("num_heads", "4"),
            ("attention_resolutions", "[16, 8]"),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect(),
        info: Default::default(),
        tensors: [("a.weight".to_string(), (vec![2, 3], vec![0.5; 6]))].into(),
    };
    model.write(&path, false).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    bytes
}

#[test]
fn model_files_and_metadata() {
    let seed = small_model();
    let header = 8 + u64::from_le_bytes(seed[..8].try_into().unwrap()) as usize;
    let parse = |m: &[u8]| ModelFile::parse(m, Path::new("fuzz.safetensors")).map(drop).map_err(|e| e.to_string());
    fuzz("safetensors header", 20, &seed, 8, parse);
    fuzz("model metadata", 21, &seed, header, parse);
}

#[test]
fn npy_arrays() {
    let dir = std::env::temp_dir().join(format!("lasvk-fuzz-npy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    lasvk_graph::npy::write_f32(&dir.join("a.npy"), &[2, 3, 4], &[0.25; 24]).unwrap();
    let seed = std::fs::read(dir.join("a.npy")).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    fuzz("npy", 30, &seed, 128, |m| {
        lasvk_graph::npy::parse(m).and_then(|a| a.into_floats("x")).map(drop).map_err(|e| e.to_string())
    });
}

#[test]
fn sketch_images() {
    let decode = |m: &[u8]| lasvk_graph::sketch::preprocess::decode(m, "fuzz").map(drop).map_err(|e| e.to_string());
    for (i, name) in ["sketch_ok.png", "sketch_ok.jpg"].iter().enumerate() {
        let seed = corpus(name);
        fuzz(name, 40 + i as u64, &seed, seed.len(), decode);
    }
    let seed = std::fs::read(repo("tests/fixtures/sketch/palette_200x180.png")).unwrap();
    fuzz("palette png", 42, &seed, 200, decode);
}

#[test]
fn meshes() {
    let dir = std::env::temp_dir().join(format!("lasvk-fuzz-mesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(repo("tools/tests/hostile/corpus/tri.bin"), dir.join("tri.bin")).unwrap();
    let tetra = lasvk_graph::mesh::Mesh {
        positions: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        normals: vec![],
        indices: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    };
    for (i, ext) in ["glb", "ply", "obj"].iter().enumerate() {
        let path = dir.join(format!("t.{ext}"));
        lasvk_graph::mesh::export::write_mesh(&tetra, &path).unwrap();
        let seed = std::fs::read(&path).unwrap();
        fuzz(ext, 50 + i as u64, &seed, seed.len(), |m| decode_mesh(m, &path).map(drop).map_err(|e| e.to_string()));
    }
    for (i, name) in
        ["gltf_ok_relative.gltf", "gltf_ok_data_uri.gltf", "ply_index_minus2.ply", "tetra_mixed.obj"].iter().enumerate()
    {
        let seed = corpus(name);
        let path = dir.join(name);
        fuzz(name, 60 + i as u64, &seed, seed.len(), |m| decode_mesh(m, &path).map(drop).map_err(|e| e.to_string()));
    }
    let _ = std::fs::remove_dir_all(&dir);
}
