//! Runtime behaviour: validation capture, leak detection, barriers from declared accesses,
//! replay, timestamps, the kernel registry.

use ash::vk;
use lasvk_engine::kernels::slots;
use lasvk_engine::ops::elementwise::{binary, BinaryOp};
use lasvk_engine::{Dispatch, KernelId};
use lasvk_tests::{assert_close_each, assert_close_global, Gpu, Rng};

#[test]
fn validation_messages_are_collected() {
    let gpu = Gpu::new();
    // A zero-sized buffer violates VUID-VkBufferCreateInfo-size-00912.
    // SAFETY: the buffer is destroyed right away and never used.
    unsafe {
        let device = gpu.ctx().raw_device();
        let info = vk::BufferCreateInfo::default().size(0).usage(vk::BufferUsageFlags::STORAGE_BUFFER);
        if let Ok(b) = device.create_buffer(&info, None) {
            device.destroy_buffer(b, None);
        }
    }
    let msgs = gpu.ctx().take_validation_messages();
    assert!(msgs.iter().any(|m| m.contains("00912")), "expected a size-0 validation error, got {msgs:?}");
    gpu.finish();
}

#[test]
fn live_buffers_fail_teardown() {
    let gpu = Gpu::new();
    let ctx = gpu.ctx().clone();
    let t = ctx.upload(&[1.0, 2.0], &[2], "kept alive").unwrap();
    let err = ctx.shutdown().unwrap_err().to_string();
    assert!(err.contains("kept alive"), "{err}");
    drop(t);
    gpu.finish();
}

#[test]
fn barriers_follow_declared_accesses() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("barriers_follow_declared_accesses");
    let x = rng.vec(1000, 1.0);
    let y = rng.vec(1000, 1.0);
    let tx = gpu.upload(&x, &[1000], "x");
    let ty = gpu.upload(&y, &[1000], "y");
    let s = gpu.poisoned(&[1000], "s");
    let p = gpu.poisoned(&[1000], "p");
    let out = gpu.poisoned(&[1000], "out");
    let mut rec = gpu.ctx().recorder("chain");
    binary(&mut rec, BinaryOp::Add, &tx, &ty, &s).unwrap(); // s = x + y
    binary(&mut rec, BinaryOp::Mul, &tx, &ty, &p).unwrap(); // p = x * y (independent)
    binary(&mut rec, BinaryOp::Mul, &s, &p, &out).unwrap(); // needs both: one barrier
    binary(&mut rec, BinaryOp::Add, &out, &tx, &s).unwrap(); // reads out, overwrites s: one barrier
    let graph = rec.finish().unwrap();
    assert_eq!(graph.dispatch_count(), 4);
    assert_eq!(graph.barrier_count(), 2, "x+y and x*y are independent; the rest are hazards");
    for _ in 0..3 {
        graph.run().unwrap(); // replay
    }
    let want_out: Vec<f32> = x.iter().zip(&y).map(|(a, b)| (a + b) * (a * b)).collect();
    let want_s: Vec<f32> = want_out.iter().zip(&x).map(|(o, a)| o + a).collect();
    assert_close_each("out", &gpu.read(&out), &want_out, 0.0, 0.0);
    assert_close_each("s", &gpu.read(&s), &want_s, 0.0, 0.0);
    let timings = graph.timings().unwrap();
    assert_eq!(timings.len(), 4);
    assert!(timings
        .iter()
        .all(|t| t.ns >= 0.0 && (t.kernel == KernelId::BinaryAdd || t.kernel == KernelId::BinaryMul)));
    // Chained timestamps: each dispatch starts where the one before it ended.
    for w in timings.windows(2) {
        let end = w[0].start_ns + w[0].ns;
        assert!(
            (w[1].start_ns - end).abs() <= 1e-6 * end.abs().max(1.0),
            "{} starts at {}, not {end}",
            w[1].label,
            w[1].start_ns
        );
    }
    drop(graph);
    // A copy between two dispatches is not charged to the second one.
    let mut rec = gpu.ctx().recorder("dispatch, copy, dispatch");
    binary(&mut rec, BinaryOp::Add, &tx, &ty, &s).unwrap();
    rec.copy(&s.view, &p.view).unwrap();
    binary(&mut rec, BinaryOp::Mul, &p, &ty, &out).unwrap();
    let graph = rec.finish().unwrap();
    graph.run().unwrap();
    let t = graph.timings().unwrap();
    assert_eq!(t.len(), 2);
    assert!(t[1].start_ns > t[0].start_ns + t[0].ns, "the copy's time sits between the dispatches: {t:?}");
    let want: Vec<f32> = x.iter().zip(&y).map(|(a, b)| (a + b) * b).collect();
    assert_close_each("out after the copy", &gpu.read(&out), &want, 0.0, 0.0);
    drop(graph);
    drop((tx, ty, s, p, out));
    gpu.finish();
}

#[test]
fn every_kernel_builds_a_pipeline() {
    let gpu = Gpu::new();
    let ctx = gpu.ctx();
    let scratch = ctx.buffer(1 << 16, lasvk_engine::Location::Device, "scratch").unwrap();
    let before = ctx.pipeline_count();
    // Every kernel twice in one graph (never run): finish() makes each pipeline once, the new
    // ones on several threads.
    let mut rec = ctx.recorder("registry");
    for &k in KernelId::ALL.iter().chain(KernelId::ALL) {
        let info = k.info();
        assert!(!info.bindings.is_empty(), "{}: no bindings reflected", info.name);
        let mut d = Dispatch::new(k).push_bytes(&vec![0u8; info.push_constant_size as usize]);
        for b in info.bindings {
            d = d.bind(lasvk_engine::kernels::Slot(b.binding), &scratch.view());
        }
        rec.dispatch(d).unwrap_or_else(|e| panic!("{}: {e}", info.name));
    }
    assert_eq!(ctx.pipeline_count(), before, "recording makes no pipeline");
    let graph = rec.finish().unwrap();
    assert_eq!(graph.dispatch_count(), 2 * KernelId::ALL.len());
    assert_eq!(ctx.pipeline_count() - before, KernelId::ALL.len(), "one pipeline per (kernel, spec values)");
    drop(graph);
    drop(scratch);
    gpu.finish();
}

#[test]
fn dispatch_checks_layout() {
    let gpu = Gpu::new();
    let ctx = gpu.ctx();
    let buf = ctx.buffer(256, lasvk_engine::Location::Device, "buf").unwrap();
    let mut rec = ctx.recorder("bad");
    // Push constants of the wrong size.
    let mut d = Dispatch::new(KernelId::SparseConv).push(&1u32);
    for b in KernelId::SparseConv.info().bindings {
        d = d.bind(lasvk_engine::kernels::Slot(b.binding), &buf.view());
    }
    let err = rec.dispatch(d).unwrap_err().to_string();
    assert!(err.contains("4 push-constant bytes given, kernel declares 28"), "{err}");
    // Missing binding.
    let err =
        rec.dispatch(Dispatch::new(KernelId::BinaryAdd).bind(slots::binary::X, &buf.view())).unwrap_err().to_string();
    assert!(err.contains("binary.add") && err.contains("declares [0, 1, 2]"), "{err}");
    // Too many workgroups.
    let d = Dispatch::new(KernelId::BinaryAdd)
        .bind(slots::binary::X, &buf.view())
        .bind(slots::binary::Y, &buf.view())
        .bind(slots::binary::DST, &buf.view())
        .groups(u32::MAX, 1, 1);
    assert!(rec.dispatch(d).unwrap_err().to_string().contains("workgroups"));
    // Range outside the buffer.
    let mut view = buf.view();
    view.offset = 128;
    let err = rec
        .dispatch(Dispatch::new(KernelId::UnarySilu).bind(slots::unary::X, &view).bind(slots::unary::DST, &buf.view()))
        .unwrap_err()
        .to_string();
    assert!(err.contains("outside buffer `buf`"), "{err}");
    // f16 values where a kernel reads 32-bit storage, or integer texels.
    let half = ctx.tensor(&[64], lasvk_engine::DType::F16, "half").unwrap();
    let d = Dispatch::new(KernelId::BinaryAdd)
        .bind(slots::binary::X, &half.view)
        .bind(slots::binary::Y, &buf.view())
        .bind(slots::binary::DST, &buf.view());
    let err = rec.dispatch(d).unwrap_err().to_string();
    assert!(err.contains("`half`") && err.contains("holds f16 values"), "{err}");
    let mut d = Dispatch::new(KernelId::SparseConv).push_bytes(&[0; 20]);
    for b in KernelId::SparseConv.info().bindings {
        let view = if b.name == "map" { &half.view } else { &buf.view() };
        d = d.bind(lasvk_engine::kernels::Slot(b.binding), view);
    }
    let err = rec.dispatch(d).unwrap_err().to_string();
    assert!(err.contains("`half`") && err.contains("integer texels"), "{err}");
    drop(rec);
    drop((buf, view, half));
    gpu.finish();
}

#[test]
#[should_panic(expected = "unwritten or invalid")]
fn poison_is_caught() {
    // The comparison must fail on NaN poison left in an output.
    let gpu = Gpu::new();
    let t = gpu.poisoned(&[4], "never written");
    let got = gpu.read(&t);
    assert_close_global("poison", &got, &[0.0; 4], 1.0);
}

#[test]
fn pipeline_cache_is_saved_and_reloaded() {
    let dir = std::env::temp_dir().join(format!("lasvk-cache-test-{}", std::process::id()));
    let path = dir.join("pipelines.bin");
    let _ = std::fs::remove_dir_all(&dir);
    for round in 0..2 {
        let config = lasvk_engine::EngineConfig {
            validation: true,
            device: lasvk_tests::env_var("TEST_DEVICE").map(|s| s.parse().unwrap()),
            pipeline_cache: Some(path.clone()),
            ..Default::default()
        };
        let ctx = lasvk_engine::Context::new(&config).unwrap();
        let x = ctx.upload(&[1.0, -2.0, 3.0], &[3], "x").unwrap();
        let out = ctx.tensor(&[3], lasvk_engine::DType::F32, "out").unwrap();
        let mut rec = ctx.recorder("silu");
        lasvk_engine::ops::elementwise::unary(&mut rec, lasvk_engine::ops::elementwise::UnaryOp::Silu, &x, &out)
            .unwrap();
        rec.finish().unwrap().run().unwrap();
        drop((x, out));
        ctx.shutdown().unwrap();
        let size = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        assert!(size > 0, "round {round}: pipeline cache not written to {}", path.display());
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn peak_memory_tracks_the_high_water_mark() {
    let gpu = Gpu::new();
    gpu.ctx().reset_peak_memory();
    let base = gpu.ctx().peak_memory();
    let a = gpu.poisoned(&[1 << 20], "a");
    let b = gpu.poisoned(&[1 << 20], "b");
    let two = gpu.ctx().peak_memory();
    assert!(two >= base + (8 << 20), "{two} vs {base}");
    drop((a, b));
    let c = gpu.poisoned(&[1 << 18], "c");
    assert_eq!(gpu.ctx().peak_memory(), two, "peak kept after frees");
    gpu.ctx().reset_peak_memory();
    assert!(gpu.ctx().peak_memory() < two);
    drop(c);
    gpu.finish();
}

/// The compile warm-up (lavapipe: new pipelines compiled on throw-away devices before a graph
/// first runs) gives the same bits as no warm-up, leaves no validation message and nothing
/// alive, and is dispatched for each new pipeline variant once.
#[test]
fn compile_warmup_changes_no_result() {
    use lasvk_engine::ops::conv3d::{conv3d_fused, Conv3d, ConvInput, ConvKernel};
    let mut rng = Rng::fresh("compile_warmup_changes_no_result");
    let (b, cin, cout, d, h, w) = (2, 3, 5, 4, 3, 5);
    let x = rng.vec(b * cin * d * h * w, 1.0);
    let wt = rng.vec(cout * cin * 27, 0.5);
    let bias = rng.vec(cout, 1.0);
    let p = Conv3d { kernel: 3, stride: 1, pad: 1 };
    let mut results = Vec::new();
    for warm in [true, false] {
        let gpu = Gpu::new();
        let on = gpu.ctx().set_compile_warmup(warm);
        assert!(warm || !on, "the warm-up cannot be turned off");
        let tx = gpu.upload(&x, &[b, cin, d, h, w], "x");
        let tw = gpu.upload(&wt, &[cout, cin, 3, 3, 3], "weight");
        let tb = gpu.upload(&bias, &[cout], "bias");
        let out = gpu.poisoned(&[b, cout, d, h, w], "out");
        for run in 0..2 {
            let mut rec = gpu.ctx().recorder("conv3d");
            conv3d_fused(&mut rec, p, ConvInput::plain(&tx), &tw, Some(&tb), None, &out, ConvKernel::Direct).unwrap();
            rec.finish().unwrap().run().unwrap();
            // The second graph's pipeline is known: nothing more is warmed up.
            let want = usize::from(on);
            assert_eq!(gpu.ctx().compile_warmup_count(), want, "warm-up dispatches after graph {run}");
        }
        gpu.assert_clean();
        results.push(gpu.read(&out).iter().map(|v| v.to_bits()).collect::<Vec<u32>>());
        drop((tx, tw, tb, out));
        gpu.finish();
    }
    assert_eq!(results[0], results[1], "the warm-up changed the result");
}
