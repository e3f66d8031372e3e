//! The value range of boxes of voxels, a window per axis: per box the
//! smallest and largest value as the shader reads it (normalised). The
//! empty-space grid's brick ranges are such boxes.
//!
//! Separable, in the voxels' native type: over z a slice at a time (whole
//! rows, element by element, which vectorises), then over y a row at a time,
//! then over x, one task per z window, so that memory stays two slices a
//! task. Normalisation is monotone, so the normalised extremes are the
//! extremes' normalised values.

use std::ops::RangeInclusive;

use rayon::prelude::*;

/// Per box (x fastest over `windows[0]`, then y, then z), the (min, max)
/// normalised value of the voxels `v` of a `dims` grid (x fastest) inside
/// it. Every window is non-empty and inside the grid.
pub(super) fn box_ranges<T: Copy + PartialOrd + Send + Sync>(
    v: &[T],
    normalise: impl Fn(T) -> f32 + Sync,
    dims: [usize; 3],
    windows: [&[RangeInclusive<usize>]; 3],
) -> Vec<[f32; 2]> {
    let [nx, ny, _] = dims;
    let [along_x, along_y, along_z] = windows;
    let (bx, by) = (along_x.len(), along_y.len());
    let slice = nx * ny;
    let mut ranges = vec![[0.0f32; 2]; bx * by * along_z.len()];
    ranges
        .par_chunks_mut(bx * by)
        .zip(along_z)
        .for_each(|(out, zs)| {
            let first = &v[zs.start() * slice..][..slice];
            let (mut lo, mut hi) = (first.to_vec(), first.to_vec());
            for z in zs.clone().skip(1) {
                extend(&mut lo, &mut hi, &v[z * slice..][..slice]);
            }
            for (ys, out) in along_y.iter().zip(out.chunks_exact_mut(bx)) {
                let row = |values: &[T], y: usize| values[y * nx..][..nx].to_vec();
                let (mut row_lo, mut row_hi) = (row(&lo, *ys.start()), row(&hi, *ys.start()));
                for y in ys.clone().skip(1) {
                    extend(&mut row_lo, &mut row_hi, &lo[y * nx..][..nx]);
                    extend(&mut row_lo, &mut row_hi, &hi[y * nx..][..nx]);
                }
                for (xs, range) in along_x.iter().zip(out.iter_mut()) {
                    let (mut min, mut max) = (row_lo[*xs.start()], row_hi[*xs.start()]);
                    for x in xs.clone() {
                        min = if row_lo[x] < min { row_lo[x] } else { min };
                        max = if row_hi[x] > max { row_hi[x] } else { max };
                    }
                    *range = [normalise(min), normalise(max)];
                }
            }
        });
    ranges
}

/// Widens each (lo, hi) to hold the value beside it. Compares instead of
/// `f32::min`, whose care for NaN (which volumes refuse) keeps the loop from
/// vectorising.
fn extend<T: Copy + PartialOrd>(lo: &mut [T], hi: &mut [T], values: &[T]) {
    for ((l, h), &x) in lo.iter_mut().zip(hi.iter_mut()).zip(values) {
        *l = if x < *l { x } else { *l };
        *h = if x > *h { x } else { *h };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_box_gets_the_range_of_its_voxels() {
        let dims = [7usize, 5, 6];
        let mut state = 99u32;
        let v: Vec<i16> = (0..dims.iter().product::<usize>())
            .map(|_| {
                state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                (state >> 16) as i16
            })
            .collect();
        let windows = [
            vec![0..=2, 2..=6, 4..=4],
            vec![0..=4, 1..=2],
            vec![0..=0, 1..=5, 3..=4],
        ];
        let normalise = |x: i16| x as f32 * 0.5;
        let got = box_ranges(&v, normalise, dims, [&windows[0], &windows[1], &windows[2]]);
        let mut expected = Vec::new();
        for zs in &windows[2] {
            for ys in &windows[1] {
                for xs in &windows[0] {
                    let (mut lo, mut hi) = (i16::MAX, i16::MIN);
                    for z in zs.clone() {
                        for y in ys.clone() {
                            for x in xs.clone() {
                                let value = v[(z * dims[1] + y) * dims[0] + x];
                                (lo, hi) = (lo.min(value), hi.max(value));
                            }
                        }
                    }
                    expected.push([normalise(lo), normalise(hi)]);
                }
            }
        }
        assert_eq!(got, expected);
    }
}
