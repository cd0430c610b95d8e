//! How well a generated shape follows its sketch: the silhouette IoU between the sketch's
//! shape mask (everything the outer lines enclose) and the shape's mask seen from the same
//! camera, and the paper's Sketch-CD (2D Chamfer distance between the input sketch's line
//! pixels and those of the shape's own sketch).

/// Pixels of a black-on-white line drawing (w x h gray) inside its outer contour: not
/// reachable from the border through white pixels (4-connected).
pub fn shape_mask(gray: &[u8], w: usize, h: usize) -> Vec<bool> {
    assert_eq!(gray.len(), w * h);
    let white = |i: usize| gray[i] >= 128;
    let mut outside = vec![false; w * h];
    let mut stack: Vec<usize> = Vec::new();
    for x in 0..w {
        stack.extend([x, (h - 1) * w + x]);
    }
    for y in 0..h {
        stack.extend([y * w, y * w + w - 1]);
    }
    while let Some(i) = stack.pop() {
        if outside[i] || !white(i) {
            continue;
        }
        outside[i] = true;
        let (x, y) = (i % w, i / w);
        if x > 0 {
            stack.push(i - 1);
        }
        if x + 1 < w {
            stack.push(i + 1);
        }
        if y > 0 {
            stack.push(i - w);
        }
        if y + 1 < h {
            stack.push(i + w);
        }
    }
    outside.iter().map(|&o| !o).collect()
}

/// Intersection over union of two masks (1 when both are empty).
pub fn iou(a: &[bool], b: &[bool]) -> f64 {
    assert_eq!(a.len(), b.len());
    let inter = a.iter().zip(b).filter(|(x, y)| **x && **y).count();
    let union = a.iter().zip(b).filter(|(x, y)| **x || **y).count();
    if union == 0 {
        1.0
    } else {
        inter as f64 / union as f64
    }
}

/// The black pixels (< 128) of a w x h gray image, in units of the image side (0..1).
pub fn line_points(gray: &[u8], w: usize, h: usize) -> Vec<[f64; 2]> {
    let side = w.max(h) as f64;
    (0..w * h).filter(|&i| gray[i] < 128).map(|i| [(i % w) as f64 / side, (i / w) as f64 / side]).collect()
}

/// Symmetric 2D Chamfer distance: the mean nearest-neighbour distance from a to b plus from
/// b to a (Euclidean, in units of the image side); infinite when one side is empty.
pub fn chamfer_2d(a: &[[f64; 2]], b: &[[f64; 2]]) -> f64 {
    if a.is_empty() || b.is_empty() {
        return f64::INFINITY;
    }
    let one_way = |p: &[[f64; 2]], q: &[[f64; 2]]| {
        p.iter()
            .map(|u| {
                q.iter().map(|v| (u[0] - v[0]).powi(2) + (u[1] - v[1]).powi(2)).fold(f64::INFINITY, f64::min).sqrt()
            })
            .sum::<f64>()
            / p.len() as f64
    };
    one_way(a, b) + one_way(b, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A square outline: its mask is the square with its inside; a C shape (open to the
    /// border side) encloses nothing but its lines.
    #[test]
    fn masks_fill_closed_outlines() {
        let (w, h) = (20, 20);
        let mut g = vec![255u8; w * h];
        for i in 5..15 {
            for (x, y) in [(i, 5), (i, 14), (5, i), (14, i)] {
                g[y * w + x] = 0;
            }
        }
        let m = shape_mask(&g, w, h);
        assert_eq!(m.iter().filter(|&&v| v).count(), 100, "10 x 10 square with its inside");
        assert!(m[10 * w + 10] && !m[2 * w + 2]);
        // Open the right side: the inside leaks out, only the lines remain.
        for y in 6..14 {
            g[y * w + 14] = 255;
        }
        let open = shape_mask(&g, w, h);
        assert!(!open[10 * w + 10]);
        // Top and bottom rows (10 each) and the left column between them (8).
        assert_eq!(open.iter().filter(|&&v| v).count(), 28);
    }

    #[test]
    fn iou_and_chamfer() {
        let a = [true, true, false, false];
        let b = [false, true, true, false];
        assert!((iou(&a, &b) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(iou(&[false; 3], &[false; 3]), 1.0);
        let p = [[0.0, 0.0], [1.0, 0.0]];
        assert_eq!(chamfer_2d(&p, &p), 0.0);
        let q = [[0.0, 0.5]];
        // a -> b: (0.5 + sqrt(1.25)) / 2; b -> a: 0.5.
        assert!((chamfer_2d(&p, &q) - ((0.5 + 1.25f64.sqrt()) / 2.0 + 0.5)).abs() < 1e-12);
        assert!(chamfer_2d(&p, &[]).is_infinite());
    }
}
