//! Empty-space skipping and screen-space culling, built once per scene for
//! both renderers:
//!
//! - `bricks`: per-brick value ranges over the volume (once per volume) and,
//!   under a transfer function, the empty-space grid the ray caster leaps
//!   over whole empty bricks with;
//! - `clear_cells`: one bit per cell, set where a segment whose unit sample
//!   lies in it composites nothing (single segments inside occupied bricks);
//! - `screen_rect`: the rectangle of pixels whose rays can reach an occupied
//!   brick (the GPU clears the others instead of ray casting them).
//!
//! The image is bit for bit the one without skipping: only the sample counts
//! change.

pub mod bricks;
pub mod clear_cells;
pub mod screen_rect;

use bricks::OpaqueEntries;
pub use bricks::{BrickRanges, EmptySpace, BRICK_SIZE};
pub use clear_cells::{ClearCells, Reach};
pub use screen_rect::PixelRect;

use crate::adaptive::{self, Adaptive};
use crate::params::RaycastParams;
use crate::scene::Scene;
use crate::volume::Volume;
use crate::Result;

/// How far a leap past an empty brick stays inside it, in voxels: a bound on
/// the rounding of sample positions (about 1e-3 voxels at 8192 voxels).
pub const LEAP_MARGIN: f32 = 0.0625;

/// What skipping keeps of a volume for a correction: its bricks' value
/// ranges and the reach of its clear cells. Built once per volume; `build`
/// makes the structures for each transfer function.
#[derive(Debug, Clone)]
pub struct Skipping {
    ranges: BrickRanges,
    /// `clear_cells::slice_ranges` of the volume.
    slice_ranges: Vec<[f32; 2]>,
    reach: Reach,
}

/// The structures the ray caster skips with under one transfer function.
#[derive(Debug, Clone)]
pub struct SkipMaps {
    /// The empty-space grid (binding 5).
    pub empty_space: EmptySpace,
    /// The clear-cell bits (binding 6).
    pub clear_cells: ClearCells,
}

impl Skipping {
    /// The brick ranges (bricks of `brick_size` cells per axis) and the reach
    /// that `scene`'s volume and sampling need.
    pub fn new(scene: &Scene, brick_size: u32) -> Result<Self> {
        Self::of(&scene.volume, Reach::of(&scene.sampling), brick_size)
    }

    /// `new` for `volume` (a brick's) and `reach`.
    pub fn of(volume: &Volume, reach: Reach, brick_size: u32) -> Result<Self> {
        Ok(Skipping {
            ranges: BrickRanges::for_reach(volume, brick_size, reach)?,
            slice_ranges: clear_cells::slice_ranges(volume),
            reach,
        })
    }

    /// What the structures `build` makes of a transfer-function `table`
    /// depend on: the same value for two tables, the same structures.
    pub(crate) fn depends_on(&self, table: &[[f32; 4]], params: &RaycastParams) -> OpaqueEntries {
        OpaqueEntries::new(table, params)
    }

    /// The bytes of the grid the ray caster binds (binding 5) of `maps`:
    /// the empty-space grid's distances, or with adaptive sampling for a
    /// target under the plain (uncorrected) table, each brick's distance
    /// and level (`crate::adaptive::encode`).
    pub fn bound_grid(
        &self,
        maps: &SkipMaps,
        adaptive: Option<(Adaptive, &[[f32; 4]])>,
        params: &RaycastParams,
    ) -> Vec<u8> {
        let distances = maps.empty_space.distances();
        match adaptive {
            None => distances.to_vec(),
            Some((target, plain)) => {
                let levels = adaptive::levels(&self.ranges, plain, params, target);
                adaptive::encode(distances, &levels)
            }
        }
    }

    /// Writes the brick grid's shape into `params` (as `build` does).
    pub(crate) fn describe(&self, params: &mut RaycastParams) {
        self.ranges.describe(params);
    }

    /// The empty-space grid and the clear-cell bits of `volume` (the one
    /// `new` saw) under a transfer-function `table`; writes the grid's shape
    /// into `params`.
    pub fn build(
        &self,
        volume: &Volume,
        table: &[[f32; 4]],
        params: &mut RaycastParams,
    ) -> SkipMaps {
        let empty_space = self.ranges.empty_space(table, params);
        let slices = &self.slice_ranges;
        let clear_cells = ClearCells::with_slice_ranges(volume, slices, table, params, self.reach);
        self.ranges.describe(params);
        SkipMaps {
            empty_space,
            clear_cells,
        }
    }
}
