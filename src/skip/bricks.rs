//! Empty-space skipping: a coarse grid of bricks over the volume's cells, each
//! with the range of values its samples can take (computed once per volume)
//! and, recomputed whenever the transfer function changes, whether it is
//! empty (no sample in it can classify to a non-zero opacity) and its
//! chessboard distance in bricks to the nearest occupied brick.
//!
//! The ray caster (shaders/raycast.comp, `empty_segments`, and its CPU port)
//! leaps over whole voxel segments while the brick of a segment's unit
//! sample's cell is empty: on to the faces of the cube of empty bricks the
//! distance guarantees. A cell is the 2x2x2 voxels a trilinear sample reads, named by its
//! lowest corner, `i = min(int(clamp(v, 0, dims - 1)), dims - 2)` per axis.
//! Along a segment every axis's voxel coordinate moves by at most (N-1)/N < 1
//! (samples d0/N apart, d0 the smallest spacing, a unit direction) and
//! monotonically (every float operation on the way is monotone), so a
//! segment's samples lie in its unit sample's cell or in the next one over on
//! each axis. A brick's value range therefore covers the voxels of its cells
//! and of one more cell on every side: brick b (cells bB .. bB + B - 1 per
//! axis, B the brick size) takes the min and max over voxels
//! bB - 1 ..= bB + B + 1. A trilinear sample is a convex combination of its
//! cell's voxels, so it lies in that range up to rounding, which the table
//! look-up below widens for. Under the paper's target (`Reach::Cell`) a
//! segment whose unit sample is transparent composites nothing, so there a
//! brick covers only its own cells' voxels, bB ..= bB + B (more bricks are
//! empty); pre-integration's intervals at N = 1 reach two cells
//! (`Reach::Intervals`), so there it covers bB - 2 ..= bB + B + 2.
//!
//! A brick is empty when every transfer-function table entry that a value in
//! its range can touch (with a margin for rounding) has opacity exactly 0:
//! then every sample of a skipped segment would have had opacity 0 exactly,
//! compositing nothing and leaving the opacity (and so early termination)
//! unchanged, and the image is bit for bit the one without skipping. Only
//! the sample counts change: skipped segments take no samples.

use rayon::prelude::*;

use super::Reach;
use crate::params::RaycastParams;
use crate::volume::{Volume, Voxels};
use crate::{Error, Result};

/// The default brick size in cells per axis, chosen by measurement (README,
/// "Speed"): on lavapipe 4 renders the engine and Marschner-Lobb scenes 5-10%
/// faster than 8 and as fast as 2, whose grid is eight times larger.
pub const BRICK_SIZE: u32 = 4;

/// Per-brick value ranges over a volume (normalised values, as the shader
/// reads them), computed once per volume.
#[derive(Debug, Clone, PartialEq)]
pub struct BrickRanges {
    shift: u32,
    dims: [u32; 3],
    /// (min, max) per brick, x fastest.
    ranges: Vec<[f32; 2]>,
}

/// The bricks of `brick_size` cells along an axis of `voxels` voxels.
pub fn bricks_along(voxels: u32, brick_size: u32) -> u32 {
    voxels.saturating_sub(1).max(1).div_ceil(brick_size)
}

/// The voxels brick `b` covers along an axis of `n` voxels: its cells'
/// voxels and `margin` more cells on each side, clamped to the volume.
fn window(b: usize, shift: u32, margin: usize, n: usize) -> std::ops::RangeInclusive<usize> {
    let size = 1usize << shift;
    let lo = (b * size).saturating_sub(margin);
    let hi = (b * size + size + margin).min(n - 1);
    lo..=hi
}

impl BrickRanges {
    /// The ranges a ray caster with `correction` needs: each brick's over
    /// every sample of a segment whose unit sample lies in it, its cells and
    /// one more cell on every side; under the paper's target
    /// (`Correction::has_unit_target`) a segment whose unit sample is
    /// transparent composites nothing, so there a brick covers only its own
    /// cells (more bricks are empty).
    pub fn for_reach(volume: &Volume, brick_size: u32, reach: Reach) -> Result<Self> {
        Self::with_margin(volume, brick_size, reach.cells())
    }

    /// The ranges of `volume`'s bricks of `brick_size` cells per axis (a power
    /// of two, 1..=1024), each over its cells and `margin` more cells on every
    /// side (`Voxels::box_ranges`).
    pub fn with_margin(volume: &Volume, brick_size: u32, margin: usize) -> Result<Self> {
        let mut ranges = Self::unfilled(volume.dims(), brick_size)?;
        let all = 0..ranges.dims[2] as usize;
        ranges.fill(volume.voxels(), volume.dims(), 0, all, margin);
        Ok(ranges)
    }

    /// The bricks of a volume of `dims` voxels, each range still to be
    /// filled (`fill`).
    pub(crate) fn unfilled(dims: [u32; 3], brick_size: u32) -> Result<Self> {
        if !brick_size.is_power_of_two() || brick_size > 1024 {
            return Err(Error::input(format!(
                "brick size {brick_size} is not a power of two in 1..=1024"
            )));
        }
        let bricks = dims.map(|d| bricks_along(d, brick_size));
        let count = bricks.iter().map(|&b| b as usize).product();
        Ok(BrickRanges {
            shift: brick_size.trailing_zeros(),
            dims: bricks,
            ranges: vec![[0.0; 2]; count],
        })
    }

    /// Fills the ranges of the bricks `along_z` (their index along z), each
    /// over its cells and `margin` more cells on every side, from `voxels`:
    /// the voxel slices from `first` on of a volume of `dims` voxels, which
    /// must hold every slice those bricks' windows cover.
    pub(crate) fn fill(
        &mut self,
        voxels: &Voxels,
        dims: [u32; 3],
        first: usize,
        along_z: std::ops::Range<usize>,
        margin: usize,
    ) {
        let [nx, ny, nz] = dims.map(|d| d as usize);
        let [bx, by, _] = self.dims.map(|d| d as usize);
        let shift = self.shift;
        let windows = |n: usize, bricks: std::ops::Range<usize>, from: usize| -> Vec<_> {
            bricks
                .map(|b| {
                    let w = window(b, shift, margin, n);
                    w.start() - from..=w.end() - from
                })
                .collect()
        };
        let (wx, wy, wz) = (
            windows(nx, 0..bx, 0),
            windows(ny, 0..by, 0),
            windows(nz, along_z.clone(), first),
        );
        let held = [nx, ny, voxels.len() / (nx * ny)].map(|d| d as u32);
        let filled = voxels.box_ranges(held, [&wx, &wy, &wz]);
        self.ranges[along_z.start * bx * by..along_z.end * bx * by].copy_from_slice(&filled);
    }

    /// Cells per brick along each axis.
    pub fn brick_size(&self) -> u32 {
        1 << self.shift
    }

    /// Bricks along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// Writes the grid's shape into `params` (the shader's `brick_shift` and
    /// `brick_dims`), which the ray caster reads along with the grid.
    pub fn describe(&self, params: &mut RaycastParams) {
        params.brick_shift = self.shift as i32;
        params.brick_dims = self.dims.map(|d| d as i32);
    }

    /// (min, max) of brick `index` (x fastest).
    pub fn range(&self, index: usize) -> [f32; 2] {
        self.ranges[index]
    }

    /// The empty-space grid under the transfer-function `table` as the ray
    /// caster classifies with it (`params`' scale, offset and last entry;
    /// `table` is what the GPU binds).
    pub fn empty_space(&self, table: &[[f32; 4]], params: &RaycastParams) -> EmptySpace {
        let opacity = OpaqueEntries::new(table, params);
        let occupied: Vec<bool> = self
            .ranges
            .par_iter()
            .map(|&r| opacity.touched_by(r))
            .collect();
        EmptySpace {
            dims: self.dims,
            empty: occupied.iter().filter(|&&o| !o).count(),
            occupied_bounds: bounds(&occupied, self.dims),
            distances: chessboard_distances(&occupied, self.dims),
        }
    }
}

/// Clear labels as a step function of the value (`OpaqueEntries::label_steps`).
pub(crate) struct LabelSteps {
    /// The values where the label changes, ascending.
    values: Vec<f32>,
    /// The label below the first value, then from each value on.
    labels: Vec<u16>,
}

impl LabelSteps {
    /// The most steps worth comparing a voxel with.
    const MAX: usize = 8;

    /// The label of `v` (within the range the steps were found over).
    pub(crate) fn label(&self, v: f32) -> u16 {
        let passed = self.values.iter().filter(|&&step| v >= step).count();
        self.labels[passed]
    }
}

/// A finite f32 as a u32 in the same order (negative values below positive).
fn ordered(v: f32) -> u32 {
    let bits = v.to_bits();
    match bits >> 31 {
        1 => !bits,
        _ => bits | 1 << 31,
    }
}

/// The f32 of an `ordered` key.
fn from_ordered(key: u32) -> f32 {
    f32::from_bits(match key >> 31 {
        1 => key & !(1 << 31),
        _ => !key,
    })
}

/// The clear label (`OpaqueEntries::clear_labels`) of an entry whose
/// interval is not transparent.
pub(crate) const NOT_CLEAR: u16 = u16::MAX;

/// Which entries of a transfer-function table have a non-zero opacity, for
/// the question the empty-space structures ask: can a value in a range
/// classify to a non-zero opacity, as the ray caster classifies with the
/// table (`params`' scale, offset and last entry)? Two transfer functions
/// whose `OpaqueEntries` are equal give the same empty-space structures.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OpaqueEntries {
    /// nonzero[e]: entries before e with opacity != 0, for range queries.
    nonzero: Vec<u32>,
    scale: f64,
    offset: f64,
    last: f64,
    max_entry: i64,
}

impl OpaqueEntries {
    pub(crate) fn new(table: &[[f32; 4]], params: &RaycastParams) -> Self {
        let mut nonzero = Vec::with_capacity(table.len() + 1);
        nonzero.push(0u32);
        for entry in table {
            let last = *nonzero.last().unwrap_or(&0);
            nonzero.push(last + (entry[3] != 0.0) as u32);
        }
        OpaqueEntries {
            nonzero,
            scale: params.tf_scale as f64,
            offset: params.tf_offset as f64,
            last: params.tf_last as f64,
            max_entry: table.len().saturating_sub(1) as i64,
        }
    }

    /// Whether a value in `[lo, hi]` (or one rounding takes just outside)
    /// can touch a table entry of non-zero opacity.
    pub(crate) fn touched_by(&self, [lo, hi]: [f32; 2]) -> bool {
        if lo > hi {
            return false; // no voxels (cannot happen for a valid volume)
        }
        let (a, b) = (self.entry(lo), self.entry(hi));
        self.touched_between(a.min(b), a.max(b), self.slack(lo.abs().max(hi.abs())))
    }

    /// The table entry below value `v`'s table coordinate (as `classify`
    /// takes it, in f64); monotone in `v`, so a range's entries lie between
    /// its ends' (for either sign of the scale).
    pub(crate) fn entry(&self, v: f32) -> i64 {
        // Truncation is the floor of the clamped, non-negative coordinate (and
        // cheaper: without SSE4.1, f64::floor is a libm call).
        ((v as f64 * self.scale + self.offset).clamp(0.0, 1.0) * self.last) as i64
    }

    /// The entries to widen by for values of magnitude up to `magnitude`: the
    /// shader computes the table coordinate in f32 (and a trilinear value may
    /// leave its corners' range by rounding); a bound on that error, in entries.
    pub(crate) fn slack(&self, magnitude: f32) -> i64 {
        let m = magnitude as f64 * self.scale.abs() + self.offset.abs() + 1.0;
        1 + (self.last * 16.0 * f32::EPSILON as f64 * m).ceil() as i64
    }

    /// Per table entry e, a label such that the entries of a set of values
    /// share one label other than `NOT_CLEAR` exactly where
    /// `touched_between` of their range is false: the transparent run that
    /// holds e's widened interval (`first = last = e`), or `NOT_CLEAR` where
    /// that interval touches an entry of non-zero opacity. Transparent runs
    /// are contiguous, so the hull of intervals that lie in one lies in it.
    pub(crate) fn clear_labels(&self, slack: i64) -> Vec<u16> {
        // Every entry `entry` can give.
        let entries = (self.last as i64).max(self.max_entry);
        (0..=entries)
            .map(|e| match self.touched_between(e, e, slack) {
                true => NOT_CLEAR,
                // The interval starts in the run whose start is counted by
                // the non-zero entries before it: runs are told apart by it.
                false => self.nonzero[(e - slack).clamp(0, self.max_entry) as usize] as u16,
            })
            .collect()
    }

    /// `labels` (by entry) as a step function of the values in `[lo, hi]`,
    /// where it has at most `LabelSteps::MAX` steps. The steps are found by
    /// bisection over the ordered f32 values with `entry` itself, so a value's
    /// label is exactly its entry's: `entry` is monotone, so once a value
    /// leaves the entries of one label's run it does not come back.
    pub(crate) fn label_steps(&self, labels: &[u16], [lo, hi]: [f32; 2]) -> Option<LabelSteps> {
        let label_of = |key: u32| labels[self.entry(from_ordered(key)) as usize];
        let (mut at, end) = (ordered(lo), ordered(hi));
        let mut steps = LabelSteps {
            values: Vec::new(),
            labels: vec![label_of(at)],
        };
        loop {
            // The entries around `at`'s with its label.
            let e = self.entry(from_ordered(at)) as usize;
            let same = |i: &usize| labels[*i] == labels[e];
            let first = (0..e).rev().take_while(same).last().unwrap_or(e);
            let last = (e + 1..labels.len()).take_while(same).last().unwrap_or(e);
            let left =
                |key: u32| !(first..=last).contains(&(self.entry(from_ordered(key)) as usize));
            if !left(end) {
                return Some(steps);
            }
            // The first value past `at` outside them.
            let (mut inside, mut outside) = (at, end);
            while outside - inside > 1 {
                let middle = inside + (outside - inside) / 2;
                match left(middle) {
                    true => outside = middle,
                    false => inside = middle,
                }
            }
            if steps.values.len() == LabelSteps::MAX {
                return None;
            }
            steps.values.push(from_ordered(outside));
            steps.labels.push(label_of(outside));
            at = outside;
        }
    }

    /// Whether an entry from `first - slack` to `last + 1 + slack` has
    /// opacity != 0.
    pub(crate) fn touched_between(&self, first: i64, last: i64, slack: i64) -> bool {
        let first = (first - slack).clamp(0, self.max_entry);
        let end = (last + 1 + slack).clamp(0, self.max_entry);
        self.nonzero[end as usize + 1] > self.nonzero[first as usize]
    }
}

/// The box of bricks that holds every occupied one: first and one past the
/// last brick per axis; None where none is occupied.
fn bounds(occupied: &[bool], dims: [u32; 3]) -> Option<[[u32; 3]; 2]> {
    let mut bounds: Option<[[u32; 3]; 2]> = None;
    let (nx, ny) = (dims[0] as usize, dims[1] as usize);
    for (index, _) in occupied.iter().enumerate().filter(|(_, &o)| o) {
        let brick = [index % nx, index / nx % ny, index / (nx * ny)].map(|b| b as u32);
        let [lo, hi] = bounds.get_or_insert([brick, brick.map(|b| b + 1)]);
        for axis in 0..3 {
            lo[axis] = lo[axis].min(brick[axis]);
            hi[axis] = hi[axis].max(brick[axis] + 1);
        }
    }
    bounds
}

/// The largest distance the grid stores (a byte).
pub const MAX_DISTANCE: u8 = 255;

/// Per brick, the chessboard (L-infinity) distance in bricks to the nearest
/// occupied brick, 0 for occupied ones, capped at `MAX_DISTANCE` (also where
/// none is occupied): two raster passes over the 26-neighbourhood, exact for
/// this metric. The grid is padded by one brick of `MAX_DISTANCE` on every
/// side, which no pass changes, so that every neighbour is an offset away.
fn chessboard_distances(occupied: &[bool], dims: [u32; 3]) -> Vec<u8> {
    let [nx, ny, nz] = dims.map(|d| d as usize);
    let (px, py) = (nx + 2, ny + 2);
    let at = |x: usize, y: usize, z: usize| ((z + 1) * py + y + 1) * px + x + 1;
    let mut d = vec![MAX_DISTANCE; px * py * (nz + 2)];
    for (i, _) in occupied.iter().enumerate().filter(|(_, &o)| o) {
        d[at(i % nx, i / nx % ny, i / (nx * ny))] = 0;
    }
    // The 13 neighbours before a brick in raster order (z, then y, then x),
    // as distances back in the padded grid.
    let mut before = [0usize; 13];
    let mut count = 0;
    for dz in -1..=1isize {
        for dy in -1..=1isize {
            for dx in -1..=1isize {
                if (dz, dy, dx) < (0, 0, 0) {
                    before[count] = -((dz * py as isize + dy) * px as isize + dx) as usize;
                    count += 1;
                }
            }
        }
    }
    let inside = |z: usize, y: usize| at(0, y, z)..at(0, y, z) + nx;
    for z in 0..nz {
        for y in 0..ny {
            for i in inside(z, y) {
                let nearest = before
                    .iter()
                    .map(|&o| d[i - o])
                    .min()
                    .unwrap_or(MAX_DISTANCE);
                d[i] = d[i].min(nearest.saturating_add(1));
            }
        }
    }
    for z in (0..nz).rev() {
        for y in (0..ny).rev() {
            for i in inside(z, y).rev() {
                let nearest = before
                    .iter()
                    .map(|&o| d[i + o])
                    .min()
                    .unwrap_or(MAX_DISTANCE);
                d[i] = d[i].min(nearest.saturating_add(1));
            }
        }
    }
    (0..nz)
        .flat_map(|z| (0..ny).map(move |y| (z, y)))
        .flat_map(|(z, y)| d[inside(z, y)].to_vec())
        .collect()
}

/// The empty-space grid: per brick (x fastest), the chessboard distance in
/// bricks to the nearest brick where a sample may classify to a non-zero
/// opacity (0: occupied, sample it), so that from an empty brick at distance
/// d the ray caster may leap to the faces of the cube of 2d - 1 bricks around it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EmptySpace {
    dims: [u32; 3],
    distances: Vec<u8>,
    empty: usize,
    occupied_bounds: Option<[[u32; 3]; 2]>,
}

impl EmptySpace {
    /// The distances, x fastest, as the GPU binds them (an R8_UINT image).
    pub fn distances(&self) -> &[u8] {
        &self.distances
    }

    /// Bricks along x, y, z.
    pub fn dims(&self) -> [u32; 3] {
        self.dims
    }

    /// The distance of brick `index` (x fastest) to the nearest occupied
    /// brick, 0 if it is occupied.
    pub fn distance(&self, index: usize) -> u8 {
        self.distances[index]
    }

    /// Bricks in all.
    pub fn bricks(&self) -> usize {
        self.distances.len()
    }

    /// The box of bricks that holds every occupied brick: the first and one
    /// past the last brick along x, y and z; None where none is occupied.
    pub fn occupied_bounds(&self) -> Option<[[u32; 3]; 2]> {
        self.occupied_bounds
    }

    /// The share of bricks the ray caster can leap over.
    pub fn empty_fraction(&self) -> f64 {
        self.empty as f64 / self.bricks() as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::volume::Voxels;

    fn fold(range: [f32; 2], value: [f32; 2]) -> [f32; 2] {
        [range[0].min(value[0]), range[1].max(value[1])]
    }

    const EMPTY_RANGE: [f32; 2] = [f32::INFINITY, f32::NEG_INFINITY];

    #[test]
    fn label_steps_give_each_value_its_entrys_label() {
        let scene = crate::Scene::default_scene().unwrap();
        let mut params = RaycastParams::new(&scene).unwrap();
        // Transparent runs between opaque ones.
        let table: Vec<[f32; 4]> = (0..1024)
            .map(|e| [0.0, 0.0, 0.0, ((e / 150) % 2) as f32 * 0.4])
            .collect();
        let (lo, hi) = (-1.5f32, 2.5f32);
        let mut found = 0;
        for (scale, offset) in [(1.0, 0.0), (0.37, 0.2), (-1.3, 0.9), (40.0, -3.0)] {
            params.tf_scale = scale;
            params.tf_offset = offset;
            let opacity = OpaqueEntries::new(&table, &params);
            for slack in [1, 3] {
                let labels = opacity.clear_labels(slack);
                // Too many steps to be worth it: the caller maps entries.
                let Some(steps) = opacity.label_steps(&labels, [lo, hi]) else {
                    continue;
                };
                found += 1;
                let mut values: Vec<f32> = (0..=20_000)
                    .map(|i| lo + (hi - lo) * i as f32 / 20_000.0)
                    .collect();
                for &step in &steps.values {
                    values.extend([step.next_down(), step, step.next_up()]);
                }
                for v in values.into_iter().filter(|v| (lo..=hi).contains(v)) {
                    let expected = labels[opacity.entry(v) as usize];
                    assert_eq!(steps.label(v), expected, "{v} at scale {scale}");
                }
            }
        }
        assert!(found >= 6, "{found}");
    }

    fn volume(dims: [u32; 3], f: impl Fn(u32, u32, u32) -> f32) -> Volume {
        let mut v = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    v.push(f(x, y, z));
                }
            }
        }
        Volume::new(dims, [1.0; 3], Voxels::F32(v.into())).unwrap()
    }

    #[test]
    fn ranges_cover_the_cells_and_one_more_cell_on_each_side() {
        let dims = [19, 9, 5];
        let vol = volume(dims, |x, y, z| (x + 100 * y + 10000 * z) as f32);
        let ranges = BrickRanges::with_margin(&vol, 4, 1).unwrap();
        // 18 cells along x: 5 bricks; 8 along y: 2; 4 along z: 1.
        assert_eq!(ranges.dims(), [5, 2, 1]);
        // Brick (1, 1, 0): x voxels 3..=9, y 3..=8 (clamped), z 0..=4 (clamped).
        let r = ranges.range(1 + 5);
        assert_eq!(r, [(3 + 300) as f32, (9 + 800 + 40000) as f32]);
        // Brute force over every brick.
        for bz in 0..1 {
            for by in 0..2 {
                for bx in 0..5 {
                    let mut want = EMPTY_RANGE;
                    for z in window(bz, 2, 1, 5) {
                        for y in window(by, 2, 1, 9) {
                            for x in window(bx, 2, 1, 19) {
                                let v = (x + 100 * y + 10000 * z) as f32;
                                want = fold(want, [v, v]);
                            }
                        }
                    }
                    assert_eq!(ranges.range(bx + 5 * (by + 2 * bz)), want);
                }
            }
        }
        assert!(BrickRanges::with_margin(&vol, 3, 1).is_err());
        // Under the paper's target, a brick's own cells only: brick (1, 1, 0)
        // reads x voxels 4..=8, y 4..=8, z 0..=4.
        let own = BrickRanges::for_reach(&vol, 4, Reach::Cell).unwrap();
        assert_eq!(
            own.range(1 + 5),
            [(4 + 400) as f32, (8 + 800 + 40000) as f32]
        );
        let table = BrickRanges::for_reach(&vol, 4, Reach::Neighbourhood).unwrap();
        assert_eq!(table, ranges);
    }

    #[test]
    fn occupancy_follows_the_table_with_a_margin() {
        // Values 0 everywhere except one voxel of 1.
        let vol = volume([33, 33, 33], |x, y, z| {
            ((x, y, z) == (20, 20, 20)) as u32 as f32
        });
        let ranges = BrickRanges::with_margin(&vol, 8, 1).unwrap();
        let table: Vec<[f32; 4]> = (0..1024)
            .map(|i| [1.0, 1.0, 1.0, if i > 1000 { 0.5 } else { 0.0 }])
            .collect();
        let mut params = bytemuck::Zeroable::zeroed();
        let RaycastParams {
            tf_scale,
            tf_offset,
            tf_last,
            ..
        } = &mut params;
        (*tf_scale, *tf_offset, *tf_last) = (1.0, 0.0, 1023.0);
        let grid = ranges.empty_space(&table, &params);
        // Voxel 20 lies in brick 2 (cells 16..=23) and, by the margin, brick 2 only
        // (brick 1 reads voxels 7..=17, brick 3 voxels 23..=32).
        let occupied: Vec<usize> = (0..grid.bricks())
            .filter(|&i| grid.distance(i) == 0)
            .collect();
        assert_eq!(occupied, vec![2 + 4 * (2 + 4 * 2)]);
        assert!((grid.empty_fraction() - 63.0 / 64.0).abs() < 1e-12);
        // Chessboard distances from brick (2, 2, 2): brick (0, 1, 3) is 2 away.
        assert_eq!(grid.distance(4 * (1 + 4 * 3)), 2);
        assert_eq!(grid.distances()[0], 2); // brick (0, 0, 0)
                                            // Voxel 17 lies in bricks 1 and 2 (its cells 16 and 17 are brick 2's,
                                            // and brick 1 reads one voxel past its cells).
        let vol = volume([33, 33, 33], |x, y, z| {
            ((x, y, z) == (17, 17, 17)) as u32 as f32
        });
        let grid = BrickRanges::with_margin(&vol, 8, 1)
            .unwrap()
            .empty_space(&table, &params);
        let count = (0..grid.bricks())
            .filter(|&i| grid.distance(i) == 0)
            .count();
        assert_eq!(count, 8);
        // An opacity just below the values' entries still counts (margin).
        let edge: Vec<[f32; 4]> = (0..1024)
            .map(|i| [1.0, 1.0, 1.0, if i == 1021 { 0.5 } else { 0.0 }])
            .collect();
        assert_eq!(
            ranges.empty_space(&edge, &params).empty_fraction(),
            63.0 / 64.0
        );
        let zero = vec![[1.0, 1.0, 1.0, 0.0]; 1024];
        let none = ranges.empty_space(&zero, &params);
        assert_eq!(none.empty_fraction(), 1.0);
        assert!((0..none.bricks()).all(|i| none.distance(i) == MAX_DISTANCE));
    }

    #[test]
    fn distances_are_chessboard_distances() {
        // A pseudo-random sparse grid against brute force.
        let dims = [7u32, 5, 6];
        let count = (dims[0] * dims[1] * dims[2]) as usize;
        let mut state = 12345u32;
        let occupied: Vec<bool> = (0..count)
            .map(|_| {
                state = state.wrapping_mul(1664525).wrapping_add(1013904223);
                state >> 28 == 0
            })
            .collect();
        assert!(occupied.iter().any(|&o| o));
        let d = chessboard_distances(&occupied, dims);
        let xyz = |i: usize| {
            let i = i as i64;
            let (nx, ny) = (dims[0] as i64, dims[1] as i64);
            (i % nx, i / nx % ny, i / (nx * ny))
        };
        for (i, &got) in d.iter().enumerate() {
            let (x, y, z) = xyz(i);
            let want = (0..count)
                .filter(|&j| occupied[j])
                .map(|j| {
                    let (a, b, c) = xyz(j);
                    (x - a).abs().max((y - b).abs()).max((z - c).abs())
                })
                .min()
                .unwrap();
            assert_eq!(got as i64, want, "brick {i}");
        }
    }
}
