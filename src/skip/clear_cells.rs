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

use super::bricks::{OpaqueEntries, NOT_CLEAR};
use crate::params::RaycastParams;
use crate::scene::Sampling;
use crate::volume::{Volume, Voxels};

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
        Self::with_slice_ranges(volume, &slice_ranges(volume), table, params, reach)
    }

    /// `new`, given the volume's `slice_ranges` (which depend on the
    /// volume only).
    pub fn with_slice_ranges(
        volume: &Volume,
        slice_ranges: &[[f32; 2]],
        table: &[[f32; 4]],
        params: &RaycastParams,
        reach: Reach,
    ) -> Self {
        let mut bits = Self::unfilled(volume.dims());
        let held = HeldSlices {
            voxels: volume.voxels(),
            first: 0,
            slice_ranges,
        };
        let cell_slices = 0..bits.cells[2] as usize;
        bits.fill(&held, cell_slices, table, params, reach);
        bits
    }

    /// The bits of a volume of `dims` voxels, all still 0 (`fill`).
    pub(crate) fn unfilled(dims: [u32; 3]) -> Self {
        // Volumes have at least 2 voxels per axis.
        let cells = dims.map(|d| d - 1);
        let [wx, wy, wz] = word_dims(cells).map(|d| d as usize);
        ClearCells {
            cells,
            words: vec![0u32; wx * wy * wz],
        }
    }

    /// Sets the bits of the cell slices `cell_slices` (whose start is a
    /// multiple of `SLAB_CELLS`, as is their end unless it is the last
    /// slice's) from the voxels of `held`, which must hold every voxel slice
    /// within the reach of them.
    pub(crate) fn fill(
        &mut self,
        held: &HeldSlices,
        cell_slices: std::ops::Range<usize>,
        table: &[[f32; 4]],
        params: &RaycastParams,
        reach: Reach,
    ) {
        let opacity = OpaqueEntries::new(table, params);
        let [wx, wy, _] = word_dims(self.cells).map(|d| d as usize);
        // 8- and 16-bit voxels take their entries from a table of every raw
        // value's (a table has far fewer than 2^15 entries).
        let entries = held.voxels.lookup_table(|v| opacity.entry(v) as i16);
        let pass = Slabs {
            cells: self.cells,
            held,
            entries: entries.as_deref(),
            opacity: &opacity,
            reach: reach.cells(),
        };
        let slab_words = wx * wy * SLAB_WORDS;
        let tasks = cell_slices.start / SLAB_CELLS..cell_slices.end.div_ceil(SLAB_CELLS);
        let words = &mut self.words[tasks.start * slab_words..];
        let end = (tasks.len() * slab_words).min(words.len());
        words[..end]
            .par_chunks_mut(slab_words)
            .enumerate()
            .for_each(|(task, slab)| pass.fill(tasks.start + task, slab));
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

/// Per voxel slice (along z), the (min, max) of its normalised values: what
/// a slab's slack and float labels need of its values, once per volume.
pub fn slice_ranges(volume: &Volume) -> Vec<[f32; 2]> {
    let [nx, ny, nz] = volume.dims().map(|d| d as usize);
    let slice = nx * ny;
    (0..nz)
        .into_par_iter()
        .map(|z| volume.voxels().normalised_range(z * slice..(z + 1) * slice))
        .collect()
}

/// Word slices along z per task: few next to the slices within the reach of
/// a slab's, which each task classifies again. 8 built the engine's bits in
/// about two thirds of the time 4 and 16 took (a task's labels then fit in
/// the cache).
const SLAB_WORDS: usize = 8;

/// Cell slices along z per task (a word holds 2).
pub(crate) const SLAB_CELLS: usize = 2 * SLAB_WORDS;

/// Consecutive voxel slices of a volume, as a pass over its cells reads
/// them: the whole volume, or a slab of a volume read a slab at a time.
pub(crate) struct HeldSlices<'a> {
    /// The slices' voxels, x fastest.
    pub voxels: &'a Voxels,
    /// The volume's index of the first of them.
    pub first: usize,
    /// Per slice, `slice_ranges` of its voxels.
    pub slice_ranges: &'a [[f32; 2]],
}

/// One `ClearCells::new` pass, cut into slabs of `SLAB_WORDS` word slices
/// (`2 * SLAB_WORDS` cell slices) along z.
struct Slabs<'a> {
    /// Cells along x, y, z of the whole volume.
    cells: [u32; 3],
    held: &'a HeldSlices<'a>,
    /// `Voxels::lookup_table` of the table entries, where there is one.
    entries: Option<&'a [i16]>,
    opacity: &'a OpaqueEntries,
    /// Cells around a cell that must be clear too (`Reach::cells`).
    reach: usize,
}

impl Slabs<'_> {
    /// The bits of slab `task` into its words `slab`: each cell's own
    /// clearness per cell slice, kept where every cell within the reach is
    /// clear too.
    fn fill(&self, task: usize, slab: &mut [u32]) {
        let cells = self.cells;
        let [cx, cy, cz] = cells.map(|c| c as usize);
        let (nx, ny) = (cx + 1, cy + 1);
        let [wx, wy, _] = word_dims(cells).map(|d| d as usize);
        let (r, opacity) = (self.reach, self.opacity);
        // This slab's cell slices, those within the reach of them, and their
        // voxel slices.
        let z0 = SLAB_CELLS * task;
        let z_last = (z0 + SLAB_CELLS - 1).min(cz - 1);
        let first = z0.saturating_sub(r);
        let last = (z_last + r).min(cz - 1);
        let voxel_slice = nx * ny;
        let held = self.held;
        let voxels = held.voxels;
        let start = (first - held.first) * voxel_slice;
        let mut labels = vec![0u16; (last + 2 - first) * voxel_slice];
        // The voxels' clear labels (`OpaqueEntries::clear_labels`), under the
        // slack for the largest magnitude of the slab's values (at least that
        // of a cell's own: never clear where `touched_by` of their range
        // would say not).
        let range = held.slice_ranges[first - held.first..=last + 1 - held.first]
            .iter()
            .fold([f32::INFINITY, f32::NEG_INFINITY], |r, s| {
                [r[0].min(s[0]), r[1].max(s[1])]
            });
        let magnitude = range[0].abs().max(range[1].abs());
        let by_entry = opacity.clear_labels(opacity.slack(magnitude));
        match self.entries {
            Some(entries) => {
                let by_value: Vec<u16> = entries.iter().map(|&e| by_entry[e as usize]).collect();
                voxels.map_through_into(start, &mut labels, &by_value);
            }
            // Float voxels: a few comparisons with the values where the
            // label changes, where they are few; else each voxel's entry.
            None => match opacity.label_steps(&by_entry, range) {
                Some(steps) => voxels.map_normalised_into(start, &mut labels, |v| steps.label(v)),
                None => voxels.map_normalised_into(start, &mut labels, |v| {
                    by_entry[opacity.entry(v) as usize]
                }),
            },
        }
        // A cell is clear where its 8 corners share a label other than
        // NOT_CLEAR: over z, then x, then y.
        let same = |a: u16, b: u16| if a == b { a } else { NOT_CLEAR };
        let cell_slice = cx * cy;
        let mut clear = vec![false; (last + 1 - first) * cell_slice];
        let mut column = vec![0u16; voxel_slice];
        let mut pairs = vec![0u16; cx * ny];
        let mut scratch = vec![false; cell_slice];
        for (k, own) in clear.chunks_exact_mut(cell_slice).enumerate() {
            let lower = &labels[k * voxel_slice..][..voxel_slice];
            let upper = &labels[(k + 1) * voxel_slice..][..voxel_slice];
            for ((c, &a), &b) in column.iter_mut().zip(lower).zip(upper) {
                *c = same(a, b);
            }
            for (row, out) in column.chunks_exact(nx).zip(pairs.chunks_exact_mut(cx)) {
                for ((o, &a), &b) in out.iter_mut().zip(row).zip(&row[1..]) {
                    *o = same(a, b);
                }
            }
            for (i, c) in own.iter_mut().enumerate() {
                *c = same(pairs[i], pairs[i + cx]) != NOT_CLEAR;
            }
            // Clear within the reach along x and y too, one cell at a time.
            for _ in 0..r {
                erode(own, &mut scratch, [cx, cy]);
            }
        }
        // Along z, and into the words.
        let slab_start = task * SLAB_WORDS * wx * wy;
        let mut near_clear = vec![false; cell_slice];
        for z in z0..=z_last {
            near_clear.fill(true);
            for n in z.saturating_sub(r)..=(z + r).min(cz - 1) {
                let slice = &clear[(n - first) * cell_slice..][..cell_slice];
                for (c, &s) in near_clear.iter_mut().zip(slice) {
                    *c &= s;
                }
            }
            for (y, row) in near_clear.chunks_exact(cx).enumerate() {
                // A row's 4 cells of a word are 4 bits side by side there
                // (`word_and_bit`).
                let (first_word, shift) = word_and_bit([0, y, z], [wx, wy]);
                let words = &mut slab[first_word - slab_start..][..wx];
                for (word, cells) in words.iter_mut().zip(row.chunks(4)) {
                    let bits = (0..)
                        .zip(cells)
                        .fold(0u32, |b, (i, &c)| b | (c as u32) << i);
                    *word |= bits << shift;
                }
            }
        }
    }
}

/// Keeps the cells of a `cx` x `cy` slice that are clear with their
/// neighbours along x and y (positions past the volume's faces clamp into
/// its border cells, so the cells next to a border cell are only those
/// inside); `scratch` is as long as the slice.
fn erode(own: &mut [bool], scratch: &mut [bool], [cx, cy]: [usize; 2]) {
    // A cell's neighbour past a face is the cell itself, which is in the AND
    // anyway.
    for (row, out) in own.chunks_exact(cx).zip(scratch.chunks_exact_mut(cx)) {
        let last = cx - 1;
        out[0] = row[0] & row[1.min(last)];
        out[last] = row[last] & row[last.saturating_sub(1)];
        let inside = row.iter().zip(&row[1..]).zip(&row[2.min(cx)..]);
        for (o, ((&before, &here), &after)) in out[1..].iter_mut().zip(inside) {
            *o = before & here & after;
        }
    }
    for y in 0..cy {
        let row = |y: usize| &scratch[y * cx..][..cx];
        let (below, here, above) = (row(y.saturating_sub(1)), row(y), row((y + 1).min(cy - 1)));
        for (x, o) in own[y * cx..][..cx].iter_mut().enumerate() {
            *o = below[x] & here[x] & above[x];
        }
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
    fn every_voxel_type_and_a_table_of_several_transparent_runs_give_the_definition() {
        let dims = [9u32, 7, 21];
        let count = dims.iter().product::<u32>() as usize;
        let mut state = 777u32;
        let mut random = move || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            state >> 8
        };
        // Smooth along x, so that many cells stay within one run.
        let raw: Vec<u32> = (0..count)
            .map(|i| (i as u32 % dims[0]) * 1900 + random() % 900)
            .collect();
        let volumes = [
            Voxels::U8(
                raw.iter()
                    .map(|&r| (r >> 8) as u8)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            Voxels::I8(
                raw.iter()
                    .map(|&r| (r >> 8) as i8)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            Voxels::U16(
                raw.iter()
                    .map(|&r| (r * 3) as u16)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            Voxels::I16(
                raw.iter()
                    .map(|&r| (r * 3) as i16)
                    .collect::<Vec<_>>()
                    .into(),
            ),
            Voxels::F32(
                raw.iter()
                    .map(|&r| r as f32 / 2e4)
                    .collect::<Vec<_>>()
                    .into(),
            ),
        ];
        let (_, ramp_table, params) = ramp(dims, vec![0.0; count]);
        // Opaque stretches between four transparent runs.
        let table: Vec<[f32; 4]> = (0..ramp_table.len())
            .map(|e| [1.0, 1.0, 1.0, ((e / 150) % 2) as f32 * 0.5])
            .collect();
        let opacity = OpaqueEntries::new(&table, &params);
        for voxels in volumes {
            let volume = Volume::new(dims, [1.0; 3], voxels).unwrap();
            let values: Vec<f32> = (0..count).map(|i| volume.voxels().normalised(i)).collect();
            let at = |x: u32, y: u32, z: u32| values[((z * dims[1] + y) * dims[0] + x) as usize];
            // Bounds the slack of every slab.
            let magnitude = values.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            let slack = opacity.slack(magnitude);
            let own = |[x, y, z]: [u32; 3]| {
                let corners = (0..8).map(|c| at(x + (c & 1), y + (c >> 1 & 1), z + (c >> 2 & 1)));
                let entries: Vec<i64> = corners.map(|v| opacity.entry(v)).collect();
                let (lo, hi) = (entries.iter().min().unwrap(), entries.iter().max().unwrap());
                !opacity.touched_between(*lo, *hi, slack)
            };
            let bits = ClearCells::new(&volume, &table, &params, Reach::Cell);
            let cells = dims.map(|d| d - 1);
            let mut clear = 0;
            for z in 0..cells[2] {
                for y in 0..cells[1] {
                    for x in 0..cells[0] {
                        let expected = own([x, y, z]);
                        assert_eq!(bits.is_clear([x, y, z]), expected, "cell {x} {y} {z}");
                        clear += expected as u32;
                    }
                }
            }
            let all = cells.iter().product::<u32>();
            assert!(
                0 < clear && clear < all,
                "{:?}: {clear} of {all}",
                volume.voxel_type()
            );
        }
    }

    #[test]
    fn the_bits_are_the_definition() {
        let dims = [13u32, 11, 37]; // 36 cells along z: 18 words, 3 slabs of up to 8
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
