//! Clear cells: one bit per cell of the volume, set where a voxel segment
//! whose unit sample lies in the cell composites nothing, so that the ray
//! caster (shaders/raycast.comp, `clear_cell`, and its CPU port) passes over
//! it without taking its samples: one bit read instead of N samples, in the
//! leap loop, inside bricks that are not empty (src/skip/bricks.rs passes over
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
//!   (src/skip/bricks.rs): the samples of the cell and of the 26 around it must.
//! - Pre-integration composites the intervals that end at a segment's
//!   samples, from the sample before its first, 1/N voxel back: within the
//!   neighbourhood for N >= 2, and at N = 1, where it is a whole voxel back
//!   and rounding may put it two cells back, every sample within two cells
//!   must. The values along the ray between two such samples
//!   then all classify to opacity 0 (the reconstruction is continuous), so
//!   the interval between them looks up only transparent entries.
//!
//! Either way the skipped samples would have composited opacity 0 exactly,
//! so the image is bit for bit the one without skipping; only the sample
//! counts change.
//!
//! Bits are packed 4x4x2 cells to a 32-bit word (bit `(x & 3) | (y & 3) << 2
//! | (z & 1) << 4` of word `(x >> 2, y >> 2, z >> 1)`), an R32_UINT image of
//! an eighth of a byte per cell: an eighth of a uint8 volume's memory, a
//! 32nd of a float volume's.

use rayon::prelude::*;

use super::bricks::OpaqueEntries;
use crate::params::RaycastParams;
use crate::scene::Sampling;
use crate::volume::Volume;

/// The clear-cell bits of a volume under a transfer function.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClearCells {
    /// Cells along x, y, z (voxels - 1).
    cells: [u32; 3],
    /// x fastest; bits past the last cell are 0.
    words: Vec<u32>,
}

/// Words along x, y, z for `cells` cells (4x4x2 cells to a word).
pub(crate) fn word_dims(cells: [u32; 3]) -> [u32; 3] {
    [
        cells[0].div_ceil(4),
        cells[1].div_ceil(4),
        cells[2].div_ceil(2),
    ]
}

/// The word of cell `i` in a grid `wx` x `wy` words across, and its bit there.
fn word_and_bit(i: [usize; 3], [wx, wy]: [usize; 2]) -> (usize, u32) {
    let word = ((i[2] >> 1) * wy + (i[1] >> 2)) * wx + (i[0] >> 2);
    (word, (i[0] & 3 | (i[1] & 3) << 2 | (i[2] & 1) << 4) as u32)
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
    /// The samples within two cells (124 around it): every interval a
    /// pre-integrated segment composites at N = 1 (at larger N the
    /// neighbourhood holds them).
    Intervals,
}

impl Reach {
    /// The reach a ray caster with `sampling`'s correction and N needs.
    pub fn of(sampling: &Sampling) -> Self {
        let correction = sampling.correction;
        if correction.is_preintegrated() && sampling.oversample == 1 {
            Reach::Intervals
        } else if correction.has_unit_target() {
            Reach::Cell
        } else {
            Reach::Neighbourhood
        }
    }

    /// How many cells around a cell it reaches on every axis.
    pub fn cells(self) -> usize {
        match self {
            Reach::Cell => 0,
            Reach::Neighbourhood => 1,
            Reach::Intervals => 2,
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
        let [nx, ny, _] = volume.dims().map(|d| d as usize);
        // Volumes have at least 2 voxels per axis.
        let cell_dims = volume.dims().map(|d| d - 1);
        let cells = cell_dims.map(|c| c as usize);
        let dims = word_dims(cell_dims);
        let [wx, wy, _] = dims.map(|d| d as usize);
        let r = reach.cells();
        let voxels = volume.voxels();
        // A voxel slice's table entries (`OpaqueEntries::entry`; a table has
        // far fewer than 2^31) and the largest magnitude of its values.
        let entry_slice = |z: usize| -> (Vec<i32>, f32) {
            let mut magnitude = 0.0f32;
            let entries = voxels.map_normalised(z * nx * ny..(z + 1) * nx * ny, |v| {
                magnitude = magnitude.max(v.abs());
                opacity.entry(v) as i32
            });
            (entries, magnitude)
        };
        // Whether each cell of a slice is clear itself, from the entries of
        // its two voxel slices: the range of its corners' entries (min and max
        // over z, then x, then y), widened by the slack for the largest
        // magnitude around (at least that of the cell's own values: never
        // clear where `touched_by` of their range would say not).
        let cell_slice = |lower: &[i32], upper: &[i32], slack: i64| -> Vec<bool> {
            let (cx, cy) = (cells[0], cells[1]);
            let column: Vec<[i32; 2]> = lower
                .iter()
                .zip(upper)
                .map(|(&a, &b)| [a.min(b), a.max(b)])
                .collect();
            let join = |a: [i32; 2], b: [i32; 2]| [a[0].min(b[0]), a[1].max(b[1])];
            let mut pairs = Vec::with_capacity(cx * ny);
            for row in column.chunks_exact(nx) {
                pairs.extend(row.windows(2).map(|w| join(w[0], w[1])));
            }
            (0..cx * cy)
                .map(|i| {
                    let [first, last] = join(pairs[i], pairs[i + cx]);
                    !opacity.touched_between(first as i64, last as i64, slack)
                })
                .collect()
        };
        // Clear within r cells along x and y too (positions past the
        // volume's faces clamp into its border cells, so the cells next to a
        // border cell are only those inside).
        let within_slice = |mut own: Vec<bool>| -> Vec<bool> {
            let (cx, cy) = (cells[0], cells[1]);
            // Clear within one more cell, r times.
            for _ in 0..r {
                let along_x: Vec<bool> = (0..cx * cy)
                    .map(|i| {
                        let x = i % cx;
                        own[i] && (x == 0 || own[i - 1]) && (x + 1 == cx || own[i + 1])
                    })
                    .collect();
                own = (0..cx * cy)
                    .map(|i| {
                        let y = i / cx;
                        along_x[i]
                            && (y == 0 || along_x[i - cx])
                            && (y + 1 == cy || along_x[i + cx])
                    })
                    .collect();
            }
            own
        };
        let mut words = vec![0u32; dims.iter().map(|&d| d as usize).product()];
        // Slabs of SLAB_WORDS words along z per task, so that the slices
        // within r of a slab's are few next to its own.
        const SLAB_WORDS: usize = 4;
        words
            .par_chunks_mut(wx * wy * SLAB_WORDS)
            .enumerate()
            .for_each(|(task, slab)| {
                // This slab's cell slices, those within r of them, and their
                // voxel slices.
                let z0 = 2 * SLAB_WORDS * task;
                let z_last = (z0 + 2 * SLAB_WORDS - 1).min(cells[2] - 1);
                let first = z0.saturating_sub(r);
                let last = (z_last + r).min(cells[2] - 1);
                let voxel_slices: Vec<(Vec<i32>, f32)> =
                    (first..=last + 1).map(entry_slice).collect();
                let magnitude = voxel_slices.iter().map(|s| s.1).fold(0.0, f32::max);
                let slack = opacity.slack(magnitude);
                let slices: Vec<Vec<bool>> = voxel_slices
                    .windows(2)
                    .map(|pair| within_slice(cell_slice(&pair[0].0, &pair[1].0, slack)))
                    .collect();
                let slab_start = task * SLAB_WORDS * wx * wy;
                for cz in z0..=z_last {
                    let near = cz.saturating_sub(r)..=(cz + r).min(cells[2] - 1);
                    for cy in 0..cells[1] {
                        for cx in 0..cells[0] {
                            let i = cy * cells[0] + cx;
                            if near.clone().all(|z| slices[z - first][i]) {
                                let (word, bit) = word_and_bit([cx, cy, cz], [wx, wy]);
                                slab[word - slab_start] |= 1 << bit;
                            }
                        }
                    }
                }
            });
        ClearCells {
            cells: cell_dims,
            words,
        }
    }

    /// Words along x, y, z (the R32_UINT image's size).
    pub fn dims(&self) -> [u32; 3] {
        word_dims(self.cells)
    }

    /// The words, x fastest, as the GPU binds them.
    pub fn words(&self) -> &[u32] {
        &self.words
    }

    /// Whether cell `i` (its lowest voxel) is clear: the shader's `clear_cell`.
    pub fn is_clear(&self, i: [u32; 3]) -> bool {
        let [wx, wy, _] = self.dims().map(|d| d as usize);
        let (word, bit) = word_and_bit(i.map(|c| c as usize), [wx, wy]);
        self.words[word] >> bit & 1 != 0
    }

    /// The share of cells that are clear.
    pub fn clear_fraction(&self) -> f64 {
        let clear: u32 = self.words.iter().map(|w| w.count_ones()).sum();
        let cells: u64 = self.cells.iter().map(|&c| c as u64).product();
        clear as f64 / cells as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;
    use crate::transfer::TransferFunction;
    use crate::volume::Voxels;
    use crate::{Camera, Projection, Sampling};

    /// Float voxels of `dims` under `ramp` over [0, 1] (opacity 0 up to 15%
    /// of the window): the scene's table and constants.
    fn ramp(dims: [u32; 3], voxels: Vec<f32>) -> (Volume, Vec<[f32; 4]>, RaycastParams) {
        let volume = Volume::new(dims, [1.0; 3], Voxels::F32(voxels.into())).unwrap();
        let camera = Camera::orbit(volume.extent(), 0.0, 0.0, Projection::Perspective, 8, 8);
        let scene = Scene {
            transfer: TransferFunction::preset("ramp", [0.0, 1.0]).unwrap(),
            volume,
            camera,
            sampling: Sampling::default(),
            lighting: None,
        };
        let (params, table) = (RaycastParams::new(&scene).unwrap(), scene.table());
        (scene.volume, table, params)
    }

    /// 7x6x5 voxels (6x5x4 cells: a partial word on every axis), 0 but for
    /// one voxel of 1 at `hot`, under `ramp`.
    fn clear_cells_around(hot: [u32; 3], reach: Reach) -> ClearCells {
        let dims = [7u32, 6, 5];
        let mut voxels = vec![0.0f32; 7 * 6 * 5];
        voxels[((hot[2] * dims[1] + hot[1]) * dims[0] + hot[0]) as usize] = 1.0;
        let (volume, table, params) = ramp(dims, voxels);
        ClearCells::new(&volume, &table, &params, reach)
    }

    /// Within `reach`, the cells with the opaque voxel as a corner are not
    /// clear (and, with the neighbourhood, the cells next to them); every
    /// other is.
    #[test]
    fn a_cell_is_clear_unless_a_corner_within_reach_classifies_opaque() {
        for (hot, reach) in [[3, 2, 2], [0, 0, 0], [6, 5, 4], [4, 4, 1]]
            .into_iter()
            .flat_map(|hot| {
                [Reach::Cell, Reach::Neighbourhood, Reach::Intervals].map(|reach| (hot, reach))
            })
        {
            let cells = clear_cells_around(hot, reach);
            // Cells with the voxel as a corner: c in hot - 1 ..= hot per axis;
            // those within r cells of them: c in hot - 1 - r ..= hot + r.
            let (below, above) = (1 + reach.cells() as u32, reach.cells() as u32);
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

    /// Against the definition, cell by cell, on a volume of several slabs:
    /// a cell is clear where the range of its 8 voxels touches no opaque
    /// entry, and within the neighbourhood where every cell next to it is.
    #[test]
    fn the_bits_are_the_definition() {
        let dims = [13u32, 11, 37]; // 36 cells along z: 18 words, 5 slabs of 4
        let mut voxels = Vec::new();
        let mut state = 12345u32;
        for _ in 0..dims.iter().product::<u32>() {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            // Mostly below ramp's opaque range (15% of the window), some above.
            voxels.push(if state >> 28 == 0 {
                0.5
            } else {
                (state >> 8) as f32 / 2e8
            });
        }
        let (volume, table, params) = ramp(dims, voxels.clone());
        let opacity = OpaqueEntries::new(&table, &params);
        let at = |x: u32, y: u32, z: u32| voxels[((z * dims[1] + y) * dims[0] + x) as usize];
        let cells = dims.map(|d| d - 1);
        let own = |[x, y, z]: [u32; 3]| {
            let corners = (0..8).map(|c| at(x + (c & 1), y + (c >> 1 & 1), z + (c >> 2 & 1)));
            let range = corners.fold([f32::INFINITY, f32::NEG_INFINITY], |r, v| {
                [r[0].min(v), r[1].max(v)]
            });
            !opacity.touched_by(range)
        };
        let near = |c: u32, n: u32| c.saturating_sub(1)..=(c + 1).min(n - 1);
        let bits = ClearCells::new(&volume, &table, &params, Reach::Cell);
        let wide = ClearCells::new(&volume, &table, &params, Reach::Neighbourhood);
        let (mut clear, mut clear_wide) = (0, 0);
        for z in 0..cells[2] {
            for y in 0..cells[1] {
                for x in 0..cells[0] {
                    let expected = own([x, y, z]);
                    assert_eq!(bits.is_clear([x, y, z]), expected, "cell {x} {y} {z}");
                    let expected_wide = near(z, cells[2]).all(|z| {
                        near(y, cells[1]).all(|y| near(x, cells[0]).all(|x| own([x, y, z])))
                    });
                    assert_eq!(wide.is_clear([x, y, z]), expected_wide, "wide {x} {y} {z}");
                    clear += expected as u32;
                    clear_wide += expected_wide as u32;
                }
            }
        }
        // Neither all nor none (so the comparison says something).
        let all = cells.iter().product::<u32>();
        assert!(
            0 < clear_wide && clear_wide < clear && clear < all,
            "{clear_wide} {clear} {all}"
        );
    }
}
