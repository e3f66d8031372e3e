//! Value ranges of voxels as the shader reads them (normalised): of a run
//! of voxels, and of boxes, a window per axis (the empty-space grid's brick
//! ranges are such boxes).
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
                let values = &v[z * slice..][..slice];
                widen(&mut lo, &mut hi, values, values);
            }
            for (ys, out) in along_y.iter().zip(out.chunks_exact_mut(bx)) {
                let row = |values: &[T], y: usize| values[y * nx..][..nx].to_vec();
                let (mut row_lo, mut row_hi) = (row(&lo, *ys.start()), row(&hi, *ys.start()));
                for y in ys.clone().skip(1) {
                    let (lower, upper) = (&lo[y * nx..][..nx], &hi[y * nx..][..nx]);
                    widen(&mut row_lo, &mut row_hi, lower, upper);
                }
                for (xs, range) in along_x.iter().zip(out.iter_mut()) {
                    let (min, max) = (least(&row_lo[xs.clone()]), most(&row_hi[xs.clone()]));
                    *range = [normalise(min), normalise(max)];
                }
            }
        });
    ranges
}

/// The (min, max) normalised value of the voxels `v` (at least one).
pub(super) fn value_range<T: Copy + PartialOrd>(v: &[T], normalise: impl Fn(T) -> f32) -> [f32; 2] {
    // Eight at a time, in lanes the compiler can keep in vectors.
    let (mut lo, mut hi) = ([v[0]; 8], [v[0]; 8]);
    let mut eights = v.chunks_exact(8);
    for eight in &mut eights {
        widen(&mut lo, &mut hi, eight, eight);
    }
    for &x in eights.remainder() {
        (lo[0], hi[0]) = (min(lo[0], x), max(hi[0], x));
    }
    [normalise(least(&lo)), normalise(most(&hi))]
}

/// The smaller of two values. Compares instead of `f32::min`, whose care
/// for NaN (which volumes refuse) keeps loops from vectorising.
fn min<T: Copy + PartialOrd>(a: T, b: T) -> T {
    if b < a {
        b
    } else {
        a
    }
}

/// The larger of two values (as `min`).
fn max<T: Copy + PartialOrd>(a: T, b: T) -> T {
    if b > a {
        b
    } else {
        a
    }
}

/// The smallest of `values` (at least one).
fn least<T: Copy + PartialOrd>(values: &[T]) -> T {
    values.iter().copied().fold(values[0], min)
}

/// The largest of `values` (at least one).
fn most<T: Copy + PartialOrd>(values: &[T]) -> T {
    values.iter().copied().fold(values[0], max)
}

/// Lowers each of `lo` to the value of `lower` beside it and raises each of
/// `hi` to `upper`'s, element by element.
fn widen<T: Copy + PartialOrd>(lo: &mut [T], hi: &mut [T], lower: &[T], upper: &[T]) {
    for (l, &x) in lo.iter_mut().zip(lower) {
        *l = min(*l, x);
    }
    for (h, &x) in hi.iter_mut().zip(upper) {
        *h = max(*h, x);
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
