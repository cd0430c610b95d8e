//! Line drawings from renders, as the official training sketches were made
//! (docs/spec-notes.md section 14): OpenCV's `Canny(rgb, 20, 180)` (3x3 Sobel with replicated
//! borders, L1 magnitude, the strongest channel of colour input, OpenCV's fixed-point
//! non-maximum suppression, hysteresis over 8-neighbours), then the result equals
//! 255 - dilate_3x3(edges): black lines about 3 px wide on white.
//!
//! Ported, not taken from a crate: `imageproc::edges::canny` works on one grey channel with an
//! L2 gradient magnitude and its own suppression, so its edges differ from OpenCV's; the sketch
//! models learnt OpenCV's exact edges, and the tests check this port against OpenCV pixel for
//! pixel (`tests/fixtures/sketch/`).

/// Canny edges of a channels-last u8 image with `c` channels: true where an edge is.
pub fn canny(img: &[u8], w: usize, h: usize, c: usize, low: f64, high: f64) -> Vec<bool> {
    assert_eq!(img.len(), w * h * c, "canny: {w}x{h}x{c} image has {} bytes", img.len());
    let at = |x: isize, y: isize, ch: usize| -> i32 {
        let x = x.clamp(0, w as isize - 1) as usize;
        let y = y.clamp(0, h as isize - 1) as usize;
        i32::from(img[(y * w + x) * c + ch])
    };
    // Per pixel: the gradient of the channel with the largest L1 magnitude (first on ties).
    let mut dx = vec![0i32; w * h];
    let mut dy = vec![0i32; w * h];
    let mut mag = vec![0i32; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let i = y as usize * w + x as usize;
            for ch in 0..c {
                let gx = at(x + 1, y - 1, ch) + 2 * at(x + 1, y, ch) + at(x + 1, y + 1, ch)
                    - at(x - 1, y - 1, ch)
                    - 2 * at(x - 1, y, ch)
                    - at(x - 1, y + 1, ch);
                let gy = at(x - 1, y + 1, ch) + 2 * at(x, y + 1, ch) + at(x + 1, y + 1, ch)
                    - at(x - 1, y - 1, ch)
                    - 2 * at(x, y - 1, ch)
                    - at(x + 1, y - 1, ch);
                let m = gx.abs() + gy.abs();
                if ch == 0 || m > mag[i] {
                    (dx[i], dy[i], mag[i]) = (gx, gy, m);
                }
            }
        }
    }
    let (low, high) = (low.floor() as i32, high.floor() as i32);
    // Magnitudes outside the image count as 0.
    let m_at = |x: isize, y: isize| -> i32 {
        if x < 0 || y < 0 || x >= w as isize || y >= h as isize {
            0
        } else {
            mag[y as usize * w + x as usize]
        }
    };
    const SHIFT: i32 = 15;
    let tg22 = (0.414_213_562_373_095_05 * f64::from(1 << SHIFT) + 0.5) as i64;
    // 0: not an edge, 1: candidate (passes suppression, above low), 2: strong.
    let mut class = vec![0u8; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let i = y as usize * w + x as usize;
            let m = mag[i];
            if m <= low {
                continue;
            }
            let (xs, ys) = (i64::from(dx[i]), i64::from(dy[i]));
            let ax = xs.abs();
            let ay = ys.abs() << SHIFT;
            let tg22x = ax * tg22;
            let keep = if ay < tg22x {
                m > m_at(x - 1, y) && m >= m_at(x + 1, y)
            } else {
                let tg67x = tg22x + (ax << (SHIFT + 1));
                if ay > tg67x {
                    m > m_at(x, y - 1) && m >= m_at(x, y + 1)
                } else {
                    let s: isize = if (xs ^ ys) < 0 { -1 } else { 1 };
                    m > m_at(x - s, y - 1) && m > m_at(x + s, y + 1)
                }
            };
            if keep {
                class[i] = if m > high { 2 } else { 1 };
            }
        }
    }
    // Hysteresis: candidates 8-connected to a strong pixel.
    let mut edge = vec![false; w * h];
    let mut stack: Vec<usize> = (0..w * h).filter(|&i| class[i] == 2).collect();
    for &i in &stack {
        edge[i] = true;
    }
    while let Some(i) = stack.pop() {
        let (x, y) = ((i % w) as isize, (i / w) as isize);
        for ny in y - 1..=y + 1 {
            for nx in x - 1..=x + 1 {
                if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if !edge[j] && class[j] != 0 {
                    edge[j] = true;
                    stack.push(j);
                }
            }
        }
    }
    edge
}

/// The official sketch of a render: Canny(20, 180), lines widened by a 3x3 dilation, black on
/// white (one u8 channel).
pub fn sketch_lines(rgb: &[u8], w: usize, h: usize) -> Vec<u8> {
    let edges = canny(rgb, w, h, 3, 20.0, 180.0);
    let mut out = vec![255u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let near = (y.saturating_sub(1)..(y + 2).min(h))
                .any(|ny| (x.saturating_sub(1)..(x + 2).min(w)).any(|nx| edges[ny * w + nx]));
            if near {
                out[y * w + x] = 0;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dark square on white: one closed contour, thin (suppressed to one or two pixels).
    #[test]
    fn square_gives_a_closed_thin_contour() {
        let (w, h) = (40, 30);
        let mut img = vec![255u8; w * h];
        for y in 10..20 {
            for x in 12..28 {
                img[y * w + x] = 60;
            }
        }
        let e = canny(&img, w, h, 1, 20.0, 180.0);
        // Edges sit on the square's boundary, nowhere else.
        for y in 0..h {
            for x in 0..w {
                if e[y * w + x] {
                    let near_x = (11..=28).contains(&x) && (9..=20).contains(&y);
                    assert!(near_x, "edge at ({x}, {y}) far from the square");
                }
            }
        }
        // Every side is found, and the interior is not.
        assert!((12..28).all(|x| e[9 * w + x] || e[10 * w + x]), "top side");
        assert!((10..20).all(|y| e[y * w + 11] || e[y * w + 12]), "left side");
        assert!(!e[15 * w + 20], "interior");
        // A flat image has no edges; a faint step (magnitude below 20) neither.
        assert!(canny(&vec![128u8; w * h], w, h, 1, 20.0, 180.0).iter().all(|&v| !v));
        let faint: Vec<u8> = (0..w * h).map(|i| if i % w < 20 { 100 } else { 103 }).collect();
        assert!(canny(&faint, w, h, 1, 20.0, 180.0).iter().all(|&v| !v));
    }

    #[test]
    fn hysteresis_keeps_weak_edges_connected_to_strong_ones() {
        // A step that is strong on the left half and weak (between 20 and 180) on the right.
        let (w, h) = (30, 12);
        let img: Vec<u8> = (0..w * h)
            .map(|i| {
                if (i / w) < 6 {
                    200
                } else if i % w < 15 {
                    0
                } else {
                    180
                }
            })
            .collect();
        let e = canny(&img, w, h, 1, 20.0, 180.0);
        assert!((2..28).all(|x| e[5 * w + x] || e[6 * w + x]), "the whole row boundary is an edge");
        let isolated: Vec<u8> = (0..w * h).map(|i| if (i / w) < 6 { 30 } else { 15 }).collect();
        assert!(canny(&isolated, w, h, 1, 20.0, 180.0).iter().all(|&v| !v), "weak only: no edge");
    }

    #[test]
    fn sketch_lines_are_black_on_white_and_three_wide() {
        let (w, h) = (20, 20);
        let mut rgb = vec![255u8; w * h * 3];
        for y in 0..h {
            for x in 10..w {
                rgb[(y * w + x) * 3..(y * w + x) * 3 + 3].copy_from_slice(&[40, 40, 40]);
            }
        }
        let s = sketch_lines(&rgb, w, h);
        assert!(s.iter().all(|&v| v == 0 || v == 255));
        let row: Vec<u8> = s[10 * w..11 * w].to_vec();
        let black = row.iter().filter(|&&v| v == 0).count();
        assert!((3..=4).contains(&black), "line width {black}: {row:?}");
        assert_eq!(s[10 * w], 255);
    }
}
