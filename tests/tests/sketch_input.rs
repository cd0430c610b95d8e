//! The sketch path's inputs: the official projection matrices of the ten predefined views
//! (docs/spec-notes.md section 12, to 1e-9), view parsing, and the preprocessing bit for bit
//! against Pillow 13 + torchvision (tools/fixtures/make_sketch_fixtures.py: RGBA, RGB, gray,
//! gray+alpha and palette PNGs; identity, down- and up-scaling, tall images).

use std::path::PathBuf;

use lasvk_graph::sketch::preprocess::{decode, normalize, resize_and_crop, SIZE};
use lasvk_graph::sketch::resample::resize_bicubic;
use lasvk_graph::sketch::view::{projection, SketchView};
use lasvk_tests::Fixture;

const F: f64 = 193.98969044771428;

/// The official Projection_List (elevation 20) and Projection_List_zero in float64 (docs/spec-notes.md section 12).
#[allow(clippy::approx_constant)]
fn official(elevation_zero: bool, view: usize) -> [[f64; 4]; 3] {
    if !elevation_zero {
        return [
            [
                [F, 38.30625605247489, 105.24557352802174, -280.00000000000006],
                [0.0, 220.59693667473462, 38.897191797392416, -280.00000000000006],
                [0.0, 0.3420201433256687, 0.9396926207859084, -2.5000000000000004],
            ],
            [
                [211.5912843273896, 38.30625605247491, -62.75156686432638, -280.00000000000006],
                [27.504468089049922, 220.5969366747346, 27.504468089049922, -280.0],
                [0.6644630243886747, 0.34202014332566866, 0.6644630243886748, -2.5],
            ],
            [
                [105.24557352802177, 38.3062560524749, -F, -280.00000000000006],
                [38.897191797392416, 220.59693667473465, 2.3817660715248634e-15, -280.00000000000006],
                [0.9396926207859085, 0.34202014332566877, 5.75395780113925e-17, -2.5000000000000004],
            ],
            [
                [-62.751566864326406, 38.3062560524749, -211.5912843273896, -280.0],
                [27.50446808904993, 220.59693667473462, -27.504468089049922, -280.0],
                [0.6644630243886748, 0.3420201433256687, -0.6644630243886747, -2.5],
            ],
            [
                [-F, 38.30625605247489, -105.24557352802177, -280.00000000000006],
                [4.763532143049728e-15, 220.59693667473462, -38.897191797392416, -280.00000000000006],
                [1.15079156022785e-16, 0.3420201433256687, -0.9396926207859084, -2.5000000000000004],
            ],
        ][view];
    }
    [
        [[F, 0.0, 112.0, -280.0], [0.0, F, 112.0, -280.0], [0.0, 0.0, 1.0, -2.5]],
        [
            [216.36738508875132, 0.0, -57.97546610296465, -280.0],
            [79.19595949289331, F, 79.19595949289332, -280.0],
            [0.7071067811865475, 0.0, 0.7071067811865476, -2.5],
        ],
        [[112.00000000000001, 0.0, -F, -280.0], [112.0, F, 6.858e-15, -280.0], [1.0, 0.0, 6.123e-17, -2.5]],
        [
            [-57.97546610296465, 0.0, -216.36738508875132, -280.0],
            [79.19595949289332, F, -79.19595949289331, -280.0],
            [0.7071067811865476, 0.0, -0.7071067811865475, -2.5],
        ],
        [[-F, 0.0, -112.00000000000003, -280.0], [1.37e-14, F, -112.0, -280.0], [1.22e-16, 0.0, -1.0, -2.5]],
    ][view]
}

#[test]
fn projections_match_the_official_lists() {
    for zero in [false, true] {
        for view in 0..5 {
            let got = SketchView::Predefined(view).projection(zero).unwrap();
            let want = official(zero, view);
            for (r, (g, w)) in got.iter().zip(&want).enumerate() {
                for (c, (a, b)) in g.iter().zip(w).enumerate() {
                    assert!(
                        (a - b).abs() <= 1e-9,
                        "view {view} elevation_zero={zero}: P[{r}][{c}] = {a}, official {b}"
                    );
                }
            }
        }
    }
    // A custom view is the same formula; `none` has no projection.
    assert_eq!(SketchView::Custom { azimuth: 90.0, elevation: 20.0 }.projection(false), Some(projection(90.0, 20.0)));
    assert_eq!(SketchView::None.projection(false), None);
}

#[test]
fn views_parse_by_name_index_angles_and_none() {
    let parse = |s: &str| s.parse::<SketchView>();
    assert_eq!(parse("side-left"), Ok(SketchView::Predefined(1)));
    assert_eq!(parse("FRONT"), Ok(SketchView::Predefined(2)));
    assert_eq!(parse("4"), Ok(SketchView::Predefined(4)));
    assert_eq!(parse("none"), Ok(SketchView::None));
    assert_eq!(parse("30, -10"), Ok(SketchView::Custom { azimuth: 30.0, elevation: -10.0 }));
    for (bad, why) in [
        ("5", "out of range"),
        ("top", "unknown sketch view `top`"),
        ("10,95", "strictly between"),
        ("a,3", "bad azimuth"),
    ] {
        let e = parse(bad).unwrap_err().to_string();
        assert!(e.contains(why), "{bad}: {e}");
    }
    assert_eq!(SketchView::Predefined(3).to_string(), "side-right");
}

fn fixture_png(name: &str) -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures/sketch").join(format!("{name}.png"));
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

#[test]
fn preprocessing_is_bit_exact_against_pillow() {
    let fixture = Fixture::sketch("preprocess");
    let cases = fixture.cases();
    assert_eq!(cases.len(), 7);
    for case in cases {
        let name = case.id().rsplit('/').next().unwrap().to_string();
        let img = decode(&fixture_png(&name), &name).unwrap();
        assert_eq!((img.width, img.height), (case.usize("width"), case.usize("height")), "{name}");
        let mode = case.param_str("mode");
        // Transparency is dropped (with a warning) exactly where PIL drops it.
        assert_eq!(!img.warnings.is_empty(), mode == "LA" || mode == "P", "{name} ({mode}): {:?}", img.warnings);
        let got = resize_and_crop(&img);
        let (want, shape) = case.tensor("rgb");
        assert_eq!(shape, [SIZE, SIZE, 3]);
        let wrong: Vec<usize> =
            got.iter().zip(&want).enumerate().filter(|(_, (g, w))| f32::from(**g) != **w).map(|(i, _)| i).collect();
        assert!(
            wrong.is_empty(),
            "{name} ({mode}, {}x{}): {} of {} bytes differ from Pillow, first at {} (got {}, Pillow {})",
            img.width,
            img.height,
            wrong.len(),
            got.len(),
            wrong[0],
            got[wrong[0]],
            want[wrong[0]]
        );
        if case.has("normalized_rows16") {
            let (norm, _) = case.tensor("normalized_rows16");
            let ours = normalize(&got);
            for c in 0..3 {
                for i in 0..16 * SIZE {
                    let (a, b) = (ours[c * SIZE * SIZE + i], norm[c * 16 * SIZE + i]);
                    assert!(a.to_bits() == b.to_bits(), "{name}: normalized channel {c} element {i}: {a} vs torch {b}");
                }
            }
        }
    }
}

#[test]
fn resize_is_identity_at_the_same_size_and_rejects_nothing_small() {
    let src: Vec<u8> = (0..5 * 3 * 3).map(|i| (i * 17 % 256) as u8).collect();
    assert_eq!(resize_bicubic(&src, 5, 3, 3, 5, 3), src);
    // 1x1 to 4x4 and back: a constant stays constant.
    let one = vec![77u8, 78, 79];
    let up = resize_bicubic(&one, 1, 1, 3, 4, 4);
    assert!(up.chunks_exact(3).all(|p| p == [77, 78, 79]), "{up:?}");
}

/// Pixels from memory (RGBA8, RGB8, gray8, rows padded to a larger stride) preprocess to
/// exactly what the same pixels in a PNG file do, and bad layouts are refused by name.
#[test]
fn pixels_in_memory_preprocess_exactly_as_files() {
    use lasvk_graph::sketch::preprocess::{from_pixels, PixelFormat};
    use lasvk_graph::sketch::SketchError;
    for (name, format) in [
        ("rgba_224", PixelFormat::Rgba8),
        ("rgba_tall_130x330", PixelFormat::Rgba8),
        ("rgb_320x200", PixelFormat::Rgb8),
        ("gray_150", PixelFormat::Gray8),
    ] {
        let img = image::load_from_memory(&fixture_png(name)).unwrap();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let raw = match format {
            PixelFormat::Rgba8 => img.to_rgba8().into_raw(),
            PixelFormat::Rgb8 => img.to_rgb8().into_raw(),
            PixelFormat::Gray8 => img.to_luma8().into_raw(),
        };
        let row = w * format.bytes_per_pixel();
        let stride = row + 5;
        let mut padded = vec![0xA5u8; stride * h];
        for y in 0..h {
            padded[y * stride..y * stride + row].copy_from_slice(&raw[y * row..(y + 1) * row]);
        }
        let file = decode(&fixture_png(name), name).unwrap();
        let memory = from_pixels(&padded, w, h, stride, format, name).unwrap();
        assert_eq!(memory.rgb, file.rgb, "{name}: composited RGB");
        let (a, b) = (normalize(&resize_and_crop(&memory)), normalize(&resize_and_crop(&file)));
        assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()), "{name}: ViT input differs");
    }
    let px = vec![0u8; 64];
    let e = from_pixels(&px, 4, 4, 3, PixelFormat::Rgb8, "s").err().unwrap();
    assert!(matches!(e, SketchError::Stride { stride: 3, .. }), "{e:?}");
    assert!(e.to_string().contains("stride 3 is below"), "{e}");
    let e = from_pixels(&px, 4, 5, 16, PixelFormat::Rgba8, "s").err().unwrap().to_string();
    assert!(e.contains("64 bytes of pixels for 5 rows"), "{e}");
    assert!(from_pixels(&px, 0, 4, 4, PixelFormat::Gray8, "s").err().unwrap().to_string().contains("empty"));
}

fn png_pixels(name: &str) -> (Vec<u8>, usize, usize, usize) {
    let img = image::load_from_memory(&fixture_png(name)).unwrap();
    let (w, h) = (img.width() as usize, img.height() as usize);
    match img {
        image::DynamicImage::ImageLuma8(g) => (g.into_raw(), w, h, 1),
        other => (other.to_rgb8().into_raw(), w, h, 3),
    }
}

#[test]
fn canny_matches_opencv() {
    for name in ["facets", "gradient", "stripes"] {
        let (rgb, w, h, c) = png_pixels(&format!("canny_{name}"));
        assert_eq!(c, 3);
        let (want, ..) = png_pixels(&format!("canny_{name}_edges"));
        let got = lasvk_graph::sketch::edges::canny(&rgb, w, h, 3, 20.0, 180.0);
        let edges = want.iter().filter(|&&v| v == 255).count();
        let wrong: Vec<(usize, usize)> =
            (0..w * h).filter(|&i| got[i] != (want[i] == 255)).map(|i| (i % w, i / w)).collect();
        assert!(edges > 100, "{name}: the fixture should have edges ({edges})");
        assert!(
            wrong.is_empty(),
            "{name}: {} of {} pixels differ from OpenCV (of {edges} edges), first {:?}",
            wrong.len(),
            w * h,
            &wrong[..wrong.len().min(5)]
        );
    }
}
