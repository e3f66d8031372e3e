//! Clear cells: one bit per cell of the volume, set where a voxel segment
//! whose unit sample lies in the cell composites nothing, so that the ray
//! caster (shaders/raycast.comp, `clear_cell`, and its CPU port) passes over
//! it without taking its samples: one bit read instead of N samples, in the
//! leap loop, inside bricks that are not empty (src/bricks.rs passes over
//! whole empty bricks; the bits over single segments).
//!
//! A cell is the 2x2x2 voxels a trilinear sample reads, named by its lowest
//! corner, `i = min(int(clamp(v, 0, dims - 1)), dims - 2)` per axis; a
//! sample is a convex combination of them, so it lies in their value range
//! up to rounding, which `OpaqueEntries` widens for. Which samples a bit
//! vouches for (`Reach`) depends on the correction:
//!
//! - Under the paper's target `1 - a_u` a segment whose unit sample is
//!   transparent composites nothing (p = 0), whatever its other samples
//!   hold: the cell's own samples must have opacity 0.
//! - The other corrections composite every sample, and a segment's samples
//!   lie in its unit sample's cell or in the next one over on each axis
//!   (src/bricks.rs): the samples of the cell and of the 26 around it must.
//!
//! Either way the skipped samples would have composited opacity 0 exactly,
//! so the image is bit for bit the one without skipping; only the sample
//! counts change.
//!
//! Bits are packed 4x4x2 cells to a 32-bit word (bit `(x & 3) | (y & 3) << 2
//! | (z & 1) << 4` of word `(x >> 2, y >> 2, z >> 1)`), an R32_UINT image of
//! a 32nd of a byte per cell: a 128th of a float volume's memory.

use rayon::prelude::*;

use crate::bricks::OpaqueEntries;
use crate::correction::Correction;
use crate::params::RaycastParams;
use crate::volume::Volume;

/// Cells per word along x, y and z, as shifts.
pub const WORD_SHIFT: [u32; 3] = [2, 2, 1];

/// The clear-cell bits of a volume under a transfer function.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClearCells {
    /// Words along x, y, z.
    dims: [u32; 3],
    /// x fastest.
    words: Vec<u32>,
    clear: u64,
    cells: u64,
}

/// The bit of cell `i` within its word.
fn bit(i: [u32; 3]) -> u32 {
    (i[0] & 3) | (i[1] & 3) << 2 | (i[2] & 1) << 4
}

/// Which samples a set bit vouches for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reach {
    /// The samples in the cell itself: enough under the paper's target,
    /// where only the unit sample's opacity decides.
    Cell,
    /// The samples in the cell and in the cells next to it (26 of them):
    /// every sample of a segment whose unit sample lies in the cell, for the
    /// corrections that composite each sample.
    Neighbourhood,
}

impl Reach {
    /// The reach a ray caster with `correction` needs.
    pub fn for_correction(correction: Correction) -> Self {
        match correction.has_unit_target() {
            true => Reach::Cell,
            false => Reach::Neighbourhood,
        }
    }
}

impl ClearCells {
    /// The bits of `volume`'s cells under the transfer-function `table` as
    /// the ray caster classifies with it (`params`' scale, offset and last
    /// entry), each set where every sample within `reach` classifies to
    /// opacity 0. One pass over the volume, a word's slab of cells at a time.
    pub fn new(volume: &Volume, table: &[[f32; 4]], params: &RaycastParams, reach: Reach) -> Self {
        let opacity = OpaqueEntries::new(table, params);
        let [nx, ny, nz] = volume.dims().map(|d| d as usize);
        let cells = [nx - 1, ny - 1, nz - 1]; // volumes have at least 2 voxels per axis
        let dims: [u32; 3] =
            std::array::from_fn(|a| (cells[a] as u32).div_ceil(1 << WORD_SHIFT[a]));
        let [wx, wy, _] = dims.map(|d| d as usize);
        let r = match reach {
            Reach::Cell => 0,
            Reach::Neighbourhood => 1,
        };
        let voxels = volume.voxels();
        let normalised_slice = |z: usize| -> Vec<f32> {
            (0..nx * ny)
                .map(|i| voxels.normalised(z * nx * ny + i))
                .collect()
        };
        // Whether each cell of slice z is clear itself, from its two voxel slices.
        let cell_slice = |lower: &[f32], upper: &[f32]| -> Vec<bool> {
            let range = |i: usize| {
                let (a, b) = (lower[i], upper[i]);
                [a.min(b), a.max(b)]
            };
            let mut clear = Vec::with_capacity(cells[0] * cells[1]);
            for cy in 0..cells[1] {
                for cx in 0..cells[0] {
                    let corners = [
                        range(cy * nx + cx),
                        range(cy * nx + cx + 1),
                        range((cy + 1) * nx + cx),
                        range((cy + 1) * nx + cx + 1),
                    ];
                    let r = corners
                        .iter()
                        .fold([f32::INFINITY, f32::NEG_INFINITY], |r, c| {
                            [r[0].min(c[0]), r[1].max(c[1])]
                        });
                    clear.push(!opacity.touched_by(r));
                }
            }
            clear
        };
        // Cells within r of each other along an axis of n cells (positions
        // past the volume's faces clamp into its border cells).
        let near = |c: usize, n: usize| c.saturating_sub(r)..=(c + r).min(n - 1);
        let mut words = vec![0u32; dims.iter().map(|&d| d as usize).product()];
        let clear: u64 = words
            .par_chunks_mut(wx * wy)
            .enumerate()
            .map(|(wz, slab)| {
                // The cell slices this word's two read, and their voxel slices.
                let z0 = 2 * wz;
                let z_last = (z0 + 1).min(cells[2] - 1);
                let first = z0.saturating_sub(r);
                let last = (z_last + r).min(cells[2] - 1);
                let voxel_slices: Vec<Vec<f32>> =
                    (first..=last + 1).map(normalised_slice).collect();
                // Per cell slice, clear within r along x and y.
                let slices: Vec<Vec<bool>> = (first..=last)
                    .map(|z| {
                        let own =
                            cell_slice(&voxel_slices[z - first], &voxel_slices[z - first + 1]);
                        let mut within = vec![false; own.len()];
                        for cy in 0..cells[1] {
                            for cx in 0..cells[0] {
                                within[cy * cells[0] + cx] = near(cy, cells[1])
                                    .all(|y| near(cx, cells[0]).all(|x| own[y * cells[0] + x]));
                            }
                        }
                        within
                    })
                    .collect();
                let mut clear = 0;
                for cz in z0..=z_last {
                    for cy in 0..cells[1] {
                        for cx in 0..cells[0] {
                            let i = cy * cells[0] + cx;
                            if near(cz, cells[2]).all(|z| slices[z - first][i]) {
                                let cell = [cx, cy, cz].map(|c| c as u32);
                                slab[(cy >> 2) * wx + (cx >> 2)] |= 1 << bit(cell);
                                clear += 1;
                            }
                        }
                    }
                }
                clear
            })
            .sum();
        ClearCells {
            dims,
            words,
            clear,
            cells: cells.iter().map(|&c| c as u64).product(),
        }
    }

    /// Words along x, y, z (the R32_UINT image's size).
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// The words, x fastest, as the GPU binds them.
    pub fn words(&self) -> &[u32] {
        &self.words
    }

    /// Whether cell `i` (its lowest voxel) is clear: the shader's `clear_cell`.
    pub fn is_clear(&self, i: [u32; 3]) -> bool {
        let w = i.map(|c| c as usize);
        let [wx, wy, _] = self.dims.map(|d| d as usize);
        let index =
            ((w[2] >> WORD_SHIFT[2]) * wy + (w[1] >> WORD_SHIFT[1])) * wx + (w[0] >> WORD_SHIFT[0]);
        self.words[index] >> bit(i) & 1 != 0
    }

    /// The share of cells that are clear.
    pub fn clear_fraction(&self) -> f64 {
        self.clear as f64 / self.cells as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::transfer::TransferFunction;
    use crate::volume::Voxels;
    use crate::{Camera, Projection, Sampling};

    /// 7x6x5 voxels (6x5x4 cells: a partial word on every axis), 0 but for
    /// one voxel of 1 at `hot`, under `ramp` (opacity 0 up to 15% of the window).
    fn clear_cells_around(hot: [u32; 3], reach: Reach) -> ClearCells {
        let dims = [7u32, 6, 5];
        let mut voxels = vec![0.0f32; 7 * 6 * 5];
        voxels[((hot[2] * dims[1] + hot[1]) * dims[0] + hot[0]) as usize] = 1.0;
        let volume = Volume::new(dims, [1.0; 3], Voxels::F32(voxels)).unwrap();
        let camera = Camera::orbit(volume.extent(), 0.0, 0.0, Projection::Perspective, 8, 8);
        let scene = Scene {
            transfer: TransferFunction::preset("ramp", [0.0, 1.0]).unwrap(),
            volume,
            camera,
            sampling: Sampling::default(),
            lighting: None,
        };
        let params = RaycastParams::new(&scene).unwrap();
        ClearCells::new(&scene.volume, &scene.table(), &params, reach)
    }

    /// Within `reach`, the cells with the opaque voxel as a corner are not
    /// clear (and, with the neighbourhood, the cells next to them); every
    /// other is.
    #[test]
    fn a_cell_is_clear_unless_a_corner_within_reach_classifies_opaque() {
        for (hot, reach) in [[3, 2, 2], [0, 0, 0], [6, 5, 4], [4, 4, 1]]
            .into_iter()
            .flat_map(|hot| [(hot, Reach::Cell), (hot, Reach::Neighbourhood)])
        {
            let cells = clear_cells_around(hot, reach);
            // Cells with the voxel as a corner: c in hot - 1 ..= hot per axis;
            // their neighbours: c in hot - 2 ..= hot + 1.
            let (below, above) = match reach {
                Reach::Cell => (1, 0),
                Reach::Neighbourhood => (2, 1),
            };
            assert_eq!(cells.dims(), [2, 2, 2]);
            let mut not_clear = 0;
            for z in 0..4 {
                for y in 0..5 {
                    for x in 0..6 {
                        let corner = [x, y, z]
                            .iter()
                            .zip(hot)
                            .all(|(&c, h)| c + below >= h && c <= h + above);
                        assert_eq!(
                            cells.is_clear([x, y, z]),
                            !corner,
                            "hot {hot:?}, {reach:?}, cell {x} {y} {z}"
                        );
                        not_clear += corner as u32;
                    }
                }
            }
            let expected = (120 - not_clear) as f64 / 120.0;
            assert!(
                (cells.clear_fraction() - expected).abs() < 1e-12,
                "hot {hot:?}"
            );
        }
        // Bits past the last cell are never set (4x4x2 words over 6x5x4
        // cells): word (1, 1, 1) holds cells x 4..=5, y 4, z 2..=3, all clear.
        let last_word = clear_cells_around([3, 2, 2], Reach::Cell).words()[7];
        assert_eq!(last_word, 0b11 | 0b11 << 16, "{last_word:#034b}");
    }
}
