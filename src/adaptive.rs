//! Adaptive sampling (`--oversample auto:E`): N chosen per brick of the
//! empty-space grid, from 1 to `MAX_AUTO_OVERSAMPLE`, by how much the
//! transfer-function-mapped signal can vary inside the brick.
//!
//! The estimate. A ray composites, per voxel length d0, the extinction
//! `sigma = -ln(1 - a)` of the transfer function's opacity a (and the colour
//! it emits); N samples per voxel length are a sum of that integral with
//! step h = 1/N voxel lengths. At one N it is a left Riemann sum whose
//! first-order terms cancel between the ray's empty ends, and across bricks
//! of different N the seam's sample takes the trapezoid rule's weight so
//! that they still cancel (docs/adaptive.md): what is left is the trapezoid
//! rule's second-order error, (h^2 / 12) times the integral of |f''| over a
//! run. Inside a brick a sample's value lies in the brick's value range
//! (`BrickRanges`: its cells and one more on every side), so its sigma (and
//! sigma times each colour channel) changes by at most the total variation
//! V of those functions over the table entries of that range. A change of V
//! spread over a voxel length (trilinear data change over a cell) has |f''|
//! of about V per voxel length squared over about a voxel length, so a
//! crossing of the brick is off by about `V h^2 / 12`. The brick takes the
//! smallest N = 2^L with `V / (12 N^2) <= E`, capped. It is an estimate to
//! second order, not a bound: a change sharper than a cell, or a kink
//! where a ray meets a cell face, is off by more, and E below what the cap
//! leaves cannot be met. A ray's error is a sum over the occupied bricks it
//! crosses before it saturates; in practice far less, since a ray sees only
//! part of a brick's range and signs alternate. V costs two look-ups per
//! brick in prefix sums over the table.
//!
//! N per brick is a power of two: a segment of N = 2^L samples then takes
//! the very positions uniform N would (the sample step d0 / 2^L is exact),
//! so a grid of one level renders what uniform N renders, bit for bit.
//!
//! The levels travel in the empty-space grid's bytes (`encode`): the
//! distance in the low `LEVEL_SHIFT` bits (capped at `MAX_ADAPTIVE_DISTANCE`),
//! the level above them. `table`'s correction depends on N, so it binds one
//! corrected table per level (`level_tables`).

use crate::params::RaycastParams;
use crate::scene::Scene;
use crate::skip::bricks::OpaqueEntries;
use crate::skip::{BrickRanges, Skipping, BRICK_SIZE};
use crate::transfer::{TransferFunction, TABLE_SIZE};
use crate::{Error, Result};

/// The largest N adaptive sampling picks (a power of two). Its per-level
/// tables (`level_tables`) span `LEVELS * TABLE_SIZE` = 4096 entries, the 1D
/// image width every Vulkan device supports.
pub const MAX_AUTO_OVERSAMPLE: u32 = 8;

/// Levels L = 0 ..= 3, N = 2^L.
pub const LEVELS: usize = MAX_AUTO_OVERSAMPLE.trailing_zeros() as usize + 1;

/// The bits of an adaptive grid byte below its level: the distance.
pub const LEVEL_SHIFT: u32 = 5;

/// The largest distance an adaptive grid byte stores (leaps stay within
/// 31 bricks: a few more tests in wide empty space).
pub const MAX_ADAPTIVE_DISTANCE: u8 = (1 << LEVEL_SHIFT) - 1;

/// The opacity at which sigma is taken for the estimate (sigma of 1 is
/// infinite): an entry above it hides what lies behind within a voxel.
const OPAQUE: f64 = 0.999;

/// The error target of `--oversample auto:E`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adaptive {
    /// E: the error a ray's crossing of one brick may add, in opacity and
    /// premultiplied colour (the image's units).
    pub error: f32,
}

impl Adaptive {
    /// `auto:E`'s target, checked: finite and in (0, 1).
    pub fn new(error: f32) -> Result<Self> {
        if !(error.is_finite() && error > 0.0 && error < 1.0) {
            return Err(Error::input(format!(
                "auto oversampling's error target {error} is outside (0, 1)"
            )));
        }
        Ok(Adaptive { error })
    }

    /// The level (N = 2^level) of a brick whose signal varies by
    /// `variation`: the smallest N with `variation / (12 N^2) <= E`.
    pub fn level(&self, variation: f64) -> u8 {
        let mut level = 0;
        while (level as usize) + 1 < LEVELS
            && variation / (12.0 * ((1u32 << level) as f64).powi(2)) > self.error as f64
        {
            level += 1;
        }
        level
    }
}

/// Total variations over runs of table entries of sigma and of sigma times
/// each colour channel: prefix sums, so a run's costs two look-ups.
#[derive(Debug, Clone)]
pub struct Variation {
    /// prefix[e][c]: the variation of function c from entry 0 to entry e.
    prefix: Vec<[f64; 4]>,
}

impl Variation {
    /// The variations of a plain (uncorrected) transfer-function table.
    pub fn new(table: &[[f32; 4]]) -> Self {
        let mapped = |e: &[f32; 4]| {
            let sigma = -(1.0 - (e[3] as f64).min(OPAQUE)).ln();
            [
                sigma,
                sigma * e[0] as f64,
                sigma * e[1] as f64,
                sigma * e[2] as f64,
            ]
        };
        let mut prefix = vec![[0.0; 4]];
        for pair in table.windows(2) {
            let (a, b) = (mapped(&pair[0]), mapped(&pair[1]));
            let last = prefix[prefix.len() - 1];
            prefix.push(std::array::from_fn(|c| last[c] + (b[c] - a[c]).abs()));
        }
        Variation { prefix }
    }

    /// The largest of the four variations from entry `first` to `last`
    /// (clamped to the table).
    pub fn between(&self, first: i64, last: i64) -> f64 {
        let end = self.prefix.len() as i64 - 1;
        let (a, b) = (first.clamp(0, end) as usize, last.clamp(0, end) as usize);
        let (lo, hi) = (&self.prefix[a.min(b)], &self.prefix[a.max(b)]);
        (0..4).map(|c| hi[c] - lo[c]).fold(0.0, f64::max)
    }
}

/// The level of every brick of `ranges` under the plain `table` (classified
/// with `params`' table coordinate, as the empty-space grid's entries are):
/// the variation over the entries its value range touches, one more on
/// either side for the linear interpolation between entries.
pub fn levels(
    ranges: &BrickRanges,
    table: &[[f32; 4]],
    params: &RaycastParams,
    target: Adaptive,
) -> Vec<u8> {
    let variation = Variation::new(table);
    let entries = OpaqueEntries::new(table, params);
    let [nx, ny, nz] = ranges.dims();
    (0..(nx * ny * nz) as usize)
        .map(|index| {
            let [lo, hi] = ranges.range(index);
            let (a, b) = (entries.entry(lo), entries.entry(hi));
            target.level(variation.between(a.min(b), a.max(b) + 1))
        })
        .collect()
}

/// The adaptive grid: each brick's distance (capped at
/// `MAX_ADAPTIVE_DISTANCE`) and its level above `LEVEL_SHIFT`.
pub fn encode(distances: &[u8], levels: &[u8]) -> Vec<u8> {
    distances
        .iter()
        .zip(levels)
        .map(|(&d, &level)| d.min(MAX_ADAPTIVE_DISTANCE) | level << LEVEL_SHIFT)
        .collect()
}

/// The level of an adaptive grid byte (the shader's `brick_level`).
pub fn level_of(byte: u8) -> u8 {
    byte >> LEVEL_SHIFT
}

/// The distance of an adaptive grid byte.
pub fn distance_of(byte: u8) -> u8 {
    byte & MAX_ADAPTIVE_DISTANCE
}

/// The tables an adaptive frame binds: for a correction baked into the
/// table, one row of `TABLE_SIZE` entries per level (row L corrected for
/// N = 2^L), else the plain table, every level's.
pub fn level_tables(transfer: &TransferFunction, baked: bool) -> Vec<[f32; 4]> {
    match baked {
        true => (0..LEVELS)
            .flat_map(|level| transfer.corrected_table(1 << level))
            .collect(),
        false => transfer.table(),
    }
}

/// The stride in entries between the levels' rows of `level_tables` (0: one
/// table for every level).
pub fn level_table_stride(baked: bool) -> i32 {
    match baked {
        true => TABLE_SIZE as i32,
        false => 0,
    }
}

/// How many occupied bricks of `scene`'s volume take each level (none
/// without adaptive sampling): the grid its ray caster binds, built here.
pub fn bricks_per_level(scene: &Scene) -> Result<[usize; LEVELS]> {
    let Some(target) = scene.sampling.adaptive else {
        return Ok([0; LEVELS]);
    };
    let skipping = Skipping::new(scene, BRICK_SIZE)?;
    let mut params = RaycastParams::new(scene)?;
    let maps = skipping.build(&scene.volume, &scene.table(), &mut params);
    let plain = scene.transfer.table();
    Ok(level_counts(&skipping.bound_grid(
        &maps,
        Some((target, &plain)),
        &params,
    )))
}

/// How many occupied bricks of an adaptive grid take each level.
pub fn level_counts(grid: &[u8]) -> [usize; LEVELS] {
    let mut counts = [0; LEVELS];
    for &byte in grid {
        if distance_of(byte) == 0 {
            counts[level_of(byte) as usize] += 1;
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_the_smallest_power_of_two_within_the_target() {
        let target = Adaptive::new(0.01).unwrap();
        assert_eq!(target.level(0.0), 0);
        assert_eq!(target.level(0.119), 0); // 0.119 / 12 < 0.01
        assert_eq!(target.level(0.121), 1); // / 12 > 0.01, / 48 < 0.01
        assert_eq!(target.level(0.47), 1);
        assert_eq!(target.level(0.49), 2); // / 48 > 0.01, / 192 < 0.01
        assert_eq!(target.level(1.9), 2);
        assert_eq!(target.level(1.93), 3); // / 192 > 0.01
        assert_eq!(target.level(100.0), 3); // capped
    }

    #[test]
    fn targets_outside_zero_to_one_are_refused() {
        for bad in [0.0, -0.1, 1.0, f32::NAN, f32::INFINITY] {
            assert!(Adaptive::new(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn variation_sums_the_changes_of_sigma_and_emission() {
        // Opacity up and back down: sigma's variation counts both ways.
        let up = -(1.0f64 - 0.5).ln();
        let table = [
            [0.0, 0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0, 0.5],
            [0.0, 0.0, 0.0, 0.0],
        ];
        let v = Variation::new(&table);
        assert!((v.between(0, 1) - up).abs() < 1e-12);
        assert!((v.between(0, 2) - 2.0 * up).abs() < 1e-12);
        assert_eq!(v.between(2, 2), 0.0);
        assert_eq!(v.between(2, 0), v.between(0, 2));
        // An opaque entry's sigma is taken at OPAQUE, finite.
        let opaque = [[1.0, 1.0, 1.0, 0.0], [1.0, 1.0, 1.0, 1.0]];
        assert!(Variation::new(&opaque).between(0, 1).is_finite());
    }

    #[test]
    fn grid_bytes_hold_distance_and_level() {
        let grid = encode(&[0, 3, 200, 0], &[3, 0, 1, 2]);
        assert_eq!(
            grid.iter().map(|&b| distance_of(b)).collect::<Vec<_>>(),
            [0, 3, 31, 0]
        );
        assert_eq!(
            grid.iter().map(|&b| level_of(b)).collect::<Vec<_>>(),
            [3, 0, 1, 2]
        );
        assert_eq!(level_counts(&grid), [0, 0, 1, 1]);
    }

    #[test]
    fn level_tables_are_the_corrected_tables_row_by_row() {
        let tf = TransferFunction::preset("ramp", [0.0, 1.0]).unwrap();
        let rows = level_tables(&tf, true);
        assert_eq!(rows.len(), LEVELS * TABLE_SIZE);
        assert!(rows.len() <= 4096);
        for level in 0..LEVELS {
            let row = &rows[level * TABLE_SIZE..(level + 1) * TABLE_SIZE];
            assert_eq!(row, tf.corrected_table(1 << level).as_slice());
        }
        assert_eq!(level_tables(&tf, false), tf.table());
    }
}
