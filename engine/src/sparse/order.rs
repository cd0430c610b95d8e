//! The order in which the sparse convolution visits a level's rows. A subgroup runs a tap for
//! all its rows when any of them has that neighbour, so rows that share their set of
//! neighbours should share subgroups. Sorting the rows by their 27-bit neighbour mask, stably
//! and within windows of consecutive rows (the structure's Morton order keeps a window
//! spatially compact, so the gathers stay local), cuts the executed taps: on the sphere shell
//! (`cargo bench --bench sparse -- --tap-waste`) from 1.16 to 1.05 per valid tap at the leaves
//! and from 1.29 to 1.13 one level up.

use super::TAPS;

/// Rows per sorting window.
pub const WINDOW: usize = 8192;

/// Row order for a (rows, 27) stride-1 map (-1 where a neighbour is missing, as u32 bits):
/// each window of `WINDOW` rows sorted by neighbour mask, equal masks in row order.
pub fn conv_order(map: &[u32]) -> Vec<u32> {
    let rows = map.len() / TAPS;
    let mask = |r: usize| -> u32 {
        map[r * TAPS..(r + 1) * TAPS].iter().enumerate().fold(0, |m, (k, &v)| m | (u32::from(v != u32::MAX) << k))
    };
    let masks: Vec<u32> = (0..rows).map(mask).collect();
    let mut order: Vec<u32> = (0..rows as u32).collect();
    for window in order.chunks_mut(WINDOW) {
        window.sort_by_key(|&r| masks[r as usize]);
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_sort_by_mask_within_windows_and_stay_a_permutation() {
        // Rows alternate between two masks; a window keeps its own rows.
        let rows = WINDOW + 10;
        let map: Vec<u32> = (0..rows)
            .flat_map(|r| (0..TAPS).map(move |k| if k == 13 || (r % 2 == 0 && k == 0) { 1 } else { u32::MAX }))
            .collect();
        let order = conv_order(&map);
        let mut seen = order.clone();
        seen.sort_unstable();
        assert_eq!(seen, (0..rows as u32).collect::<Vec<_>>(), "a permutation");
        assert!(order[..WINDOW].iter().all(|&r| (r as usize) < WINDOW), "windows keep their rows");
        // Odd rows (centre only) first, then even rows (centre and tap 0), each in row order.
        assert_eq!(&order[..3], &[1, 3, 5]);
        assert_eq!(&order[WINDOW / 2..WINDOW / 2 + 2], &[0, 2]);
        assert_eq!(
            &order[WINDOW..WINDOW + 4],
            &[WINDOW as u32 + 1, WINDOW as u32 + 3, WINDOW as u32 + 5, WINDOW as u32 + 7]
        );
    }
}
