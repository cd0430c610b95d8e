//! The compute rasteriser and shader against the CPU reference (`reference::raster`): sample
//! ids on random triangle soups at odd sizes and several views, the shaded image from the same
//! ids, coverage of a known square, an empty mesh, and input errors.

use lasvk_graph::render::{
    bounding_sphere, camera_block, render, render_ids, vertex_normals, MeshView, RenderOptions, View,
};
use lasvk_tests::reference::raster;
use lasvk_tests::{Gpu, Rng};

fn soup(rng: &mut Rng, triangles: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for t in 0..triangles {
        let c = [rng.uniform(), rng.uniform(), rng.uniform()];
        let size = if t % 17 == 0 { 0.9 } else { 0.35 };
        for _ in 0..3 {
            positions.push([0, 1, 2].map(|d| c[d] + size * rng.uniform()));
        }
        let b = 3 * t as u32;
        indices.push([b, b + 1, b + 2]);
    }
    (positions, indices)
}

/// Samples whose ids differ, allowed only on samples within rounding of an edge.
const EDGE_MISMATCH: f64 = 0.003;

#[test]
fn raster_ids_match_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("raster_ids_match_reference");
    for (w, h, view) in [
        (67, 45, View::ThreeQuarter),
        (128, 128, View::Top),
        (33, 91, View::Angles { azimuth_deg: -120.0, elevation_deg: -30.0 }),
    ] {
        let (positions, indices) = soup(&mut rng, 700);
        let (c, r) = bounding_sphere(&positions);
        let block = camera_block(view, c, r, w, h);
        let mesh = MeshView { positions: &positions, normals: &[], indices: &indices };
        let got = render_ids(gpu.ctx(), &mesh, &block, w, h).unwrap();
        let want = raster::rasterise(&block, &positions, &indices, w, h);
        let covered = want.iter().filter(|&&t| t != u32::MAX).count();
        let differ = got.iter().zip(&want).filter(|(a, b)| a != b).count();
        println!("{w}x{h} {view:?}: {covered} covered samples, {differ} differ");
        assert!(covered > (w * h / 16) as usize, "the soup should cover much of the image");
        assert!((differ as f64) <= EDGE_MISMATCH * covered as f64, "{differ} of {covered} sample ids differ");
    }
    gpu.finish();
}

#[test]
fn shaded_image_matches_reference() {
    let gpu = Gpu::new();
    let mut rng = Rng::fresh("shaded_image_matches_reference");
    let (positions, indices) = soup(&mut rng, 300);
    let normals = vertex_normals(&positions, &indices);
    for (w, h, ss) in [(41, 29, 3), (64, 64, 1)] {
        let opts = RenderOptions { width: w, height: h, supersample: ss, view: View::Front };
        let mesh = MeshView { positions: &positions, normals: &normals, indices: &indices };
        let image = render(gpu.ctx(), &mesh, &opts).unwrap();
        let (c, r) = bounding_sphere(&positions);
        let block = camera_block(opts.view, c, r, w, h);
        // Shade the GPU's own ids on the CPU, isolating the shading pass.
        let ids = render_ids(gpu.ctx(), &mesh, &block, w * ss, h * ss).unwrap();
        let want = raster::shade(&block, &positions, &normals, &indices, &ids, w, h, ss);
        assert_eq!(image.rgba.len(), (w * h * 4) as usize);
        for (i, (got, want)) in image.rgba.chunks_exact(4).zip(&want).enumerate() {
            let want = want.to_le_bytes();
            for ch in 0..4 {
                assert!(got[ch].abs_diff(want[ch]) <= 2, "pixel {i} channel {ch}: {} vs {}", got[ch], want[ch]);
            }
        }
    }
    gpu.finish();
}

#[test]
fn square_coverage_and_empty_mesh() {
    let gpu = Gpu::new();
    // A square in the plane x = 0 seen from the front (+x) covers a centred square of pixels.
    let positions =
        [[0.0, -0.5, -0.5], [0.0, -0.5, 0.5], [0.0, 0.5, 0.5], [0.0, 0.5, -0.5], [0.0, -1.0, -1.0], [0.0, 1.0, 1.0]];
    let indices = [[0, 1, 2], [0, 2, 3]];
    let (w, h) = (101, 101);
    let block = camera_block(View::Front, [0.0; 3], 2f32.sqrt(), w, h);
    let mesh = MeshView { positions: &positions, normals: &[], indices: &indices };
    let ids = render_ids(gpu.ctx(), &mesh, &block, w, h).unwrap();
    let covered: Vec<(u32, u32)> =
        (0..w * h).filter(|&i| ids[i as usize] != u32::MAX).map(|i| (i % w, i / w)).collect();
    let side = (covered.len() as f64).sqrt();
    let xs: Vec<u32> = covered.iter().map(|p| p.0).collect();
    let (x0, x1) = (*xs.iter().min().unwrap(), *xs.iter().max().unwrap());
    assert_eq!((x1 - x0 + 1) as usize * (x1 - x0 + 1) as usize, covered.len(), "a filled square without holes");
    assert_eq!(x0 + x1, w - 1, "centred");
    assert!(side > 20.0 && side < 60.0, "side {side}");
    let empty = render(
        gpu.ctx(),
        &MeshView { positions: &[], normals: &[], indices: &[] },
        &RenderOptions { width: 8, height: 5, supersample: 2, view: View::Side },
    )
    .unwrap();
    assert!(empty.rgba.chunks_exact(4).all(|p| p == [245, 245, 245, 255]), "background everywhere");
    gpu.finish();
}

#[test]
fn render_rejects_bad_input() {
    let gpu = Gpu::new();
    let positions = [[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let opts = RenderOptions::default();
    let bad = MeshView { positions: &positions, normals: &[], indices: &[[0, 1, 3]] };
    let e = render(gpu.ctx(), &bad, &opts).unwrap_err().to_string();
    assert!(e.contains("triangle 0") && e.contains("3 vertices"), "{e}");
    let ok = MeshView { positions: &positions, normals: &[], indices: &[[0, 1, 2]] };
    let e = render(gpu.ctx(), &ok, &RenderOptions { width: 0, ..opts }).unwrap_err().to_string();
    assert!(e.contains("image size"), "{e}");
    let nan = [[f32::NAN, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
    let e = render(gpu.ctx(), &MeshView { positions: &nan, ..ok }, &opts).unwrap_err().to_string();
    assert!(e.contains("vertex 0"), "{e}");
    assert!(
        "12,100".parse::<View>().is_err() && "12,45".parse::<View>().is_ok() && "diagonal".parse::<View>().is_err()
    );
    gpu.finish();
}
