//! Clear cells: one bit per cell of the volume, set where every value a
//! trilinear sample in the cell can take classifies to opacity 0.
//!
//! Under the paper's target `1 - a_u` a voxel segment whose unit sample is
//! transparent composites nothing (p = 0), whatever its other samples hold.
//! The ray caster (shaders/raycast.comp, `clear_cell`, and its CPU port)
//! therefore passes over a segment whose unit sample lies in a clear cell
//! without taking that sample: one bit read instead of eight voxel reads and
//! a table look-up, in the leap loop where lavapipe's SIMD lanes wait for
//! each other. Only the pipelines with that target and with empty-space
//! skipping read it (the bricks, src/bricks.rs, pass over whole empty
//! bricks; the bits over single segments inside occupied ones).
//!
//! A cell is the 2x2x2 voxels a trilinear sample reads, named by its lowest
//! corner, `i = min(int(clamp(v, 0, dims - 1)), dims - 2)` per axis; a
//! sample is a convex combination of them, so it lies in their value range
//! up to rounding, which `OpaqueEntries` widens for. A clear cell's samples
//! have opacity 0 exactly, so the image is bit for bit the one the unit
//! sample would have given; only the sample counts change.
//!
//! Bits are packed 4x4x2 cells to a 32-bit word (bit `(x & 3) | (y & 3) << 2
//! | (z & 1) << 4` of word `(x >> 2, y >> 2, z >> 1)`), an R32_UINT image of
//! a 32nd of a byte per cell: a 128th of a float volume's memory.

use rayon::prelude::*;

use crate::bricks::OpaqueEntries;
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

impl ClearCells {
    /// The bits of `volume`'s cells under the transfer-function `table` as
    /// the ray caster classifies with it (`params`' scale, offset and last
    /// entry). One pass over the volume, a word's slab of cells at a time.
    pub fn new(volume: &Volume, table: &[[f32; 4]], params: &RaycastParams) -> Self {
        let opacity = OpaqueEntries::new(table, params);
        let [nx, ny, nz] = volume.dims().map(|d| d as usize);
        let cells = [nx - 1, ny - 1, nz - 1]; // volumes have at least 2 voxels per axis
        let dims: [u32; 3] =
            std::array::from_fn(|a| (cells[a] as u32).div_ceil(1 << WORD_SHIFT[a]));
        let [wx, wy, _] = dims.map(|d| d as usize);
        let voxels = volume.voxels();
        let mut words = vec![0u32; dims.iter().map(|&d| d as usize).product()];
        let clear: u64 = words
            .par_chunks_mut(wx * wy)
            .enumerate()
            .map(|(wz, slab)| {
                let mut clear = 0;
                // Normalised voxel slices z = 2wz ..= 2wz + 2 (as far as there are).
                let z0 = 2 * wz;
                let slices: Vec<Vec<f32>> = (z0..(z0 + 3).min(nz))
                    .map(|z| {
                        (0..nx * ny)
                            .map(|i| voxels.normalised(z * nx * ny + i))
                            .collect()
                    })
                    .collect();
                for cz in z0..(z0 + 2).min(cells[2]) {
                    // The value range of each column of two voxels over z, z + 1.
                    let (lower, upper) = (&slices[cz - z0], &slices[cz - z0 + 1]);
                    let range = |i: usize| {
                        let (a, b) = (lower[i], upper[i]);
                        [a.min(b), a.max(b)]
                    };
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
                            if !opacity.touched_by(r) {
                                let i = [cx, cy, cz].map(|c| c as u32);
                                slab[(cy >> 2) * wx + (cx >> 2)] |= 1 << bit(i);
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
    fn clear_cells_around(hot: [u32; 3]) -> ClearCells {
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
        ClearCells::new(&scene.volume, &scene.table(), &params)
    }

    /// The cells with the opaque voxel as a corner are not clear; every other is.
    #[test]
    fn a_cell_is_clear_unless_a_corner_classifies_opaque() {
        for hot in [[3, 2, 2], [0, 0, 0], [6, 5, 4], [4, 4, 1]] {
            let cells = clear_cells_around(hot);
            assert_eq!(cells.dims(), [2, 2, 2]);
            let mut not_clear = 0;
            for z in 0..4 {
                for y in 0..5 {
                    for x in 0..6 {
                        let corner = [x, y, z]
                            .iter()
                            .zip(hot)
                            .all(|(&c, h)| c == h || c + 1 == h);
                        assert_eq!(
                            cells.is_clear([x, y, z]),
                            !corner,
                            "hot {hot:?}, cell {x} {y} {z}"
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
        let last_word = clear_cells_around([3, 2, 2]).words()[7];
        assert_eq!(last_word, 0b11 | 0b11 << 16, "{last_word:#034b}");
    }
}
