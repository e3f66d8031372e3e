//! Quad texels: a volume image whose texel (x, y, z) holds four voxels of
//! slice z, in this order: (x, y), (x + 1, y), (x, y + 1), (x + 1, y + 1),
//! the last row and column repeated at the far faces (no cell reads them).
//! The trilinear cell at (x, y, z) is then two texels, (x, y, z) and
//! (x, y, z + 1), where a voxel a texel takes eight loads: the same voxels
//! and weights, so the same values, for four times the device memory.
//!
//! Lavapipe runs every load of a sample whether or not a lane's ray left its
//! cell (it masks branches, docs/lavapipe.md) and emulates each texel load
//! with a scalar load per lane, so loads are most of its frame; quads are on
//! there by default (`Tuning::quads`). The quads are packed on the host, a
//! slice at a time into the staging buffer, so no copy of the volume is made.

use std::ops::Range;

use rayon::prelude::*;

use crate::volume::VoxelType;

/// Device bytes of quads (four times the voxels') up to which `Tuning::quads`
/// turns them on by itself: the engine CT's 256^3 bytes take 64 MiB, a 512^3
/// volume of 16-bit voxels would take 1 GiB and stays a voxel a texel.
pub const QUADS_MAX_BYTES: u64 = 256 << 20;

/// Voxels a quad texel holds.
pub const VOXELS_PER_QUAD: u64 = 4;

/// Whether a volume of `dims` voxels can take quads: every side at least 2
/// voxels, a cell.
pub fn holds_cells(dims: [u32; 3]) -> bool {
    dims.iter().all(|&d| d >= 2)
}

/// Whether a volume of `dims` voxels of `voxel_type` takes quads by default
/// (see `QUADS_MAX_BYTES`): it can, and its quads stay within the bound.
pub fn quads_by_default(dims: [u32; 3], voxel_type: VoxelType) -> bool {
    let voxels = dims.iter().map(|&d| d as u64).product::<u64>();
    let bytes = voxels * voxel_type.size() as u64 * VOXELS_PER_QUAD;
    holds_cells(dims) && bytes <= QUADS_MAX_BYTES
}

/// Writes into `out` the quad texels of rows `rows` of slices `slices` of
/// `voxels` (whole slices of `width` x `height` voxels of `size` bytes, x
/// fastest): a slice's rows after another's.
pub(crate) fn pack_box(
    voxels: &[u8],
    [width, height]: [usize; 2],
    size: usize,
    slices: Range<usize>,
    rows: Range<usize>,
    out: &mut [u8],
) {
    let slice_bytes = width * height * size;
    let texel_rows = rows.len() * width * size * VOXELS_PER_QUAD as usize;
    let in_box = voxels
        .chunks_exact(slice_bytes)
        .skip(slices.start)
        .take(slices.len());
    for (slice, out) in in_box.zip(out.chunks_exact_mut(texel_rows)) {
        pack_rows(slice, [width, height], size, rows.clone(), out);
    }
}

/// Writes into `out` the quad texels of rows `rows` of one slice, whose
/// voxels (`size` bytes each, x fastest, `width` x `height`) are `slice`:
/// `rows.len()` rows of `width` texels of `4 * size` bytes. Rows in parallel.
fn pack_rows(
    slice: &[u8],
    [width, height]: [usize; 2],
    size: usize,
    rows: Range<usize>,
    out: &mut [u8],
) {
    match size {
        1 => pack::<1>(slice, [width, height], rows, out),
        2 => pack::<2>(slice, [width, height], rows, out),
        4 => pack::<4>(slice, [width, height], rows, out),
        _ => unreachable!("voxels are 1, 2 or 4 bytes"),
    }
}

fn pack<const S: usize>(
    slice: &[u8],
    [width, height]: [usize; 2],
    rows: Range<usize>,
    out: &mut [u8],
) {
    let voxel_row = width * S;
    let out_rows = out.par_chunks_exact_mut(voxel_row * VOXELS_PER_QUAD as usize);
    out_rows.zip(rows.into_par_iter()).for_each(|(texels, y)| {
        let row = |y: usize| voxels::<S>(&slice[y * voxel_row..(y + 1) * voxel_row]);
        let (near, far) = (row(y), row((y + 1).min(height - 1)));
        let texels: &mut [[[u8; S]; 4]] = bytemuck::cast_slice_mut(texels);
        // Slices of the row's length, so that the loop has no bounds
        // checks and the compiler turns it into vector shuffles.
        let last = width - 1;
        let (near, far, texels) = (&near[..width], &far[..width], &mut texels[..width]);
        for x in 0..last {
            texels[x] = [near[x], near[x + 1], far[x], far[x + 1]];
        }
        texels[last] = [near[last], near[last], far[last], far[last]];
    });
}

/// `bytes` (whole voxels) as voxels of `S` bytes.
fn voxels<const S: usize>(bytes: &[u8]) -> &[[u8; S]] {
    bytemuck::cast_slice(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each texel holds its voxel, the next in x, the next in y and the
    /// next in both, clamped at the far faces, for every voxel size.
    #[test]
    fn a_quad_holds_its_voxel_and_the_three_after_it() {
        let [width, height] = [5usize, 3];
        for size in [1usize, 2, 4] {
            // Voxel (x, y)'s bytes: its index and the byte's number.
            let voxel = |x: usize, y: usize| -> Vec<u8> {
                (0..size)
                    .map(|b| (y * width + x) as u8 * 4 + b as u8)
                    .collect()
            };
            let slice: Vec<u8> = (0..height)
                .flat_map(|y| (0..width).flat_map(move |x| voxel(x, y)))
                .collect();
            let rows = 1..3;
            let mut out = vec![0u8; rows.len() * width * 4 * size];
            pack_rows(&slice, [width, height], size, rows.clone(), &mut out);
            let mut expected = Vec::new();
            for y in rows {
                for x in 0..width {
                    let (x1, y1) = ((x + 1).min(width - 1), (y + 1).min(height - 1));
                    for (vx, vy) in [(x, y), (x1, y), (x, y1), (x1, y1)] {
                        expected.extend(voxel(vx, vy));
                    }
                }
            }
            assert_eq!(out, expected, "{size}-byte voxels");
        }
    }

    /// A box of whole rows of some slices (what one staging chunk holds)
    /// is that part of the whole volume's quads.
    #[test]
    fn a_box_of_rows_and_slices_is_that_part_of_the_whole() {
        let ([width, height, depth], size) = ([3usize, 4, 5], 2usize);
        let voxels: Vec<u8> = (0..width * height * depth * size)
            .map(|i| i as u8)
            .collect();
        let texel_row = width * size * 4;
        let mut whole = vec![0u8; depth * height * texel_row];
        pack_box(
            &voxels,
            [width, height],
            size,
            0..depth,
            0..height,
            &mut whole,
        );
        let (slices, rows) = (1..4, 1..3);
        let mut part = vec![0u8; slices.len() * rows.len() * texel_row];
        pack_box(
            &voxels,
            [width, height],
            size,
            slices.clone(),
            rows.clone(),
            &mut part,
        );
        let expected: Vec<u8> = slices
            .flat_map(|z| rows.clone().map(move |y| (z * height + y) * texel_row))
            .flat_map(|start| whole[start..start + texel_row].to_vec())
            .collect();
        assert_eq!(part, expected);
    }

    /// Quads by default for volumes of cells whose quads stay in the bound.
    #[test]
    fn quads_by_default_within_the_bound_only() {
        assert!(quads_by_default([256, 256, 256], VoxelType::U8));
        assert!(quads_by_default([2, 2, 2], VoxelType::F32));
        assert!(!quads_by_default([512, 512, 512], VoxelType::U16));
        assert!(!quads_by_default([64, 64, 1], VoxelType::U8));
    }
}
