//! The CPU port of shaders/raycast.comp. Read the two side by side: same
//! functions, same order of operations, so that in f32 they agree with
//! lavapipe to rounding (and in f64 give references). `Arithmetic::Reordered`
//! evaluates some of them in another order a Vulkan device may legally use.

use super::real::{Real, V3};
use crate::adaptive;
use crate::correction::{
    composite, composite_premultiplied, mean_depth_opacity, Correction, Scheme, MAX_OVERSAMPLE,
};
use crate::gradient_opacity::{factor_of, MAX_GRADIENT_POINTS};
use crate::params::RaycastParams;
use crate::scene::{Blend, CROP_MARGIN, MAX_CLIP_PLANES};
use crate::skip::{ClearCells, LEAP_MARGIN};

/// The shader's uniform block, in precision R.
#[derive(Debug, Clone, Copy)]
pub struct Params<R> {
    pub eye: V3<R>,
    pub unit_step: R,
    pub right: V3<R>,
    pub sample_step: R,
    pub up: V3<R>,
    pub inv_unit_step: R,
    pub forward: V3<R>,
    pub termination: R,
    pub box_min: V3<R>,
    pub tf_scale: R,
    pub box_max: V3<R>,
    pub tf_offset: R,
    pub inv_spacing: V3<R>,
    pub tf_last: R,
    pub background: V3<R>,
    pub depth_threshold: R,
    pub dims: [i32; 3],
    pub brick_shift: i32,
    pub image_size: [u32; 2],
    pub pixel_scale: [R; 2],
    pub brick_dims: [i32; 3],
    pub jitter_seed: u32,
    pub shading: [R; 4],
    pub inv_forward: V3<R>,
    pub level_table_stride: i32,
    pub volume_origin: [i32; 3],
    pub volume_size: [i32; 3],
    pub owned_lo: [i32; 3],
    pub owned_hi: [i32; 3],
    pub crop_lo: V3<R>,
    pub crop_hi: V3<R>,
    pub clip_planes: [[R; 4]; MAX_CLIP_PLANES],
    pub plane_count: usize,
    pub gradient_scale: R,
    pub gradient_points: [[R; 2]; MAX_GRADIENT_POINTS],
    pub gradient_point_count: usize,
}

impl<R: Real> Params<R> {
    /// The host-computed f32 constants, converted exactly.
    pub fn of(p: &RaycastParams) -> Self {
        Params {
            eye: V3::of(p.eye),
            unit_step: R::of(p.unit_step),
            right: V3::of(p.right),
            sample_step: R::of(p.sample_step),
            up: V3::of(p.up),
            inv_unit_step: R::of(p.inv_unit_step),
            forward: V3::of(p.forward),
            termination: R::of(p.termination),
            box_min: V3::of(p.box_min),
            tf_scale: R::of(p.tf_scale),
            box_max: V3::of(p.box_max),
            tf_offset: R::of(p.tf_offset),
            inv_spacing: V3::of(p.inv_spacing),
            tf_last: R::of(p.tf_last),
            background: V3::of(p.background),
            depth_threshold: R::of(p.depth_threshold),
            dims: p.dims,
            brick_shift: p.brick_shift,
            image_size: p.image_size,
            pixel_scale: p.pixel_scale.map(R::of),
            brick_dims: p.brick_dims,
            jitter_seed: p.jitter_seed,
            shading: p.shading.map(R::of),
            inv_forward: V3::of(p.inv_forward),
            level_table_stride: p.level_table_stride,
            volume_origin: p.volume_origin,
            volume_size: p.volume_size,
            owned_lo: p.owned_lo,
            owned_hi: p.owned_hi,
            crop_lo: V3::of(p.crop_lo),
            crop_hi: V3::of(p.crop_hi),
            clip_planes: p.clip_planes.map(|plane| plane.map(R::of)),
            plane_count: p.plane_count as usize,
            gradient_scale: R::of(p.gradient_scale),
            gradient_points: p.gradient_points.map(|q| [R::of(q[0]), R::of(q[1])]),
            gradient_point_count: p.gradient_point_count as usize,
        }
    }
}

/// The shader's variant defines and specialization constants.
#[derive(Debug, Clone, Copy)]
pub struct Spec {
    /// N.
    pub oversample: usize,
    /// The correction method.
    pub correction: Correction,
    /// Perspective (true) or orthographic.
    pub perspective: bool,
    /// LIGHTING.
    pub lighting: bool,
    /// JITTER.
    pub jitter: bool,
    /// SKIP_EMPTY.
    pub skip_empty: bool,
    /// COMPACT_SEGMENTS (the same image; only the reads differ).
    pub compact_segments: bool,
    /// BRICKED: the volume is one brick, and `march_from` composites only
    /// the segments it owns.
    pub bricked: bool,
    /// PROJECTION: an intensity projection (`project`) instead of `march`.
    pub blend: Blend,
    /// CLIP: samples outside the crop box or a clipping plane are dropped.
    pub clip: bool,
    /// GRADIENT_OPACITY: opacity times a factor of the gradient magnitude.
    pub gradient_opacity: bool,
    /// ADAPTIVE: N per brick, from the empty-space grid's levels, up to
    /// `oversample`.
    pub adaptive: bool,
}

/// The order in which the CPU evaluates the shader's arithmetic.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Arithmetic {
    /// The shader's order, as written (the reference: lavapipe evaluates so).
    #[default]
    Shader,
    /// What a Vulkan device may compute instead: outside `precise` code
    /// multiply-adds fuse (trilinear and table interpolation); a division is
    /// a product with a reciprocal two ulp high, and a square root the
    /// reciprocal of an inverse square root two ulp low (the spec allows 2.5
    /// ulp for a division, 2 for inversesqrt). It exists only to test how the
    /// GPU comparison accounts for such a device, and is never a reference.
    Reordered,
}

/// What a pipeline binds: constants, the volume (normalised values, x
/// fastest), the transfer-function table, (PREINTEGRATED) the interval
/// table (`crate::preintegration::IntervalTable::entries`) and (SKIP_EMPTY)
/// the empty-space grid (`crate::skip::bricks::EmptySpace::distances`) and
/// the clear-cell bits.
pub struct Raycaster<'a, R> {
    pub params: Params<R>,
    pub spec: Spec,
    pub arithmetic: Arithmetic,
    pub volume: &'a [R],
    pub table: &'a [[R; 4]],
    pub intervals: &'a [[R; 4]],
    pub empty_space: &'a [u8],
    pub clear_cells: Option<&'a ClearCells>,
}

/// How a ray is cut: segments of N samples from the box entry, the last one
/// holding `last_count` (1..=N) samples.
#[derive(Debug, Clone, Copy)]
pub struct SegmentLayout<R> {
    pub t_enter: R,
    pub t_exit: R,
    pub segments: usize,
    pub last_count: usize,
}

/// A ray: origin and unit direction, so t is a world distance, and the
/// direction's reciprocal (infinite where it is 0).
#[derive(Debug, Clone, Copy)]
pub struct Ray<R> {
    pub origin: V3<R>,
    pub dir: V3<R>,
    pub inv_dir: V3<R>,
}

/// The 8 voxels of the cell a ray read last (the shader's `Cell`): samples
/// in the same cell reuse them instead of loading.
#[derive(Debug, Clone, Copy)]
pub struct Cell<R> {
    /// Its lowest voxel; `NO_CELL` before the first load.
    index: [i32; 3],
    /// c000, c100, c010, c110, c001, c101, c011, c111.
    corners: [R; 8],
}

/// A `Cell::index` no cell has (every axis has at least 2 voxels, so cells
/// start at 0).
const NO_CELL: [i32; 3] = [-1; 3];

impl<R: Real> Cell<R> {
    /// No cell yet: the first sample loads.
    pub fn none() -> Self {
        Cell {
            index: NO_CELL,
            corners: [R::zero(); 8],
        }
    }
}

/// The image reads a ray makes, as the shader makes them (the CPU counts
/// them; `render --json` reports them per sample).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Reads {
    /// Volume voxels loaded: 8 each time a sample leaves its ray's cell, and
    /// those of lighting's gradients.
    pub volume: u64,
    /// Transfer-function entries loaded: 2 per classified sample.
    pub table: u64,
    /// Classified samples whose two table entries were those of the
    /// previous sample along the ray (what a kept table interval would save).
    pub table_repeats: u64,
}

impl std::ops::AddAssign for Reads {
    fn add_assign(&mut self, other: Reads) {
        self.volume += other.volume;
        self.table += other.table;
        self.table_repeats += other.table_repeats;
    }
}

/// What a ray keeps from sample to sample: its cell, the table entry it read
/// last, and the reads counted.
struct RayCache<R> {
    cell: Cell<R>,
    table_entry: Option<i32>,
    reads: Reads,
    /// ADAPTIVE: the first entry of the bound table's row for the level of
    /// the segment being sampled (the shader's `table_base`).
    table_base: usize,
}

impl<R: Real> RayCache<R> {
    fn new() -> Self {
        RayCache {
            cell: Cell::none(),
            table_entry: None,
            reads: Reads::default(),
            table_base: 0,
        }
    }
}

impl<R: Real> Raycaster<'_, R> {
    /// `a + f * (b - a)`, a multiply-add the device may fuse outside precise code.
    fn lerp(&self, a: R, b: R, f: R) -> R {
        match self.arithmetic {
            Arithmetic::Shader => a + f * (b - a),
            Arithmetic::Reordered => f.mul_add(b - a, a),
        }
    }

    /// `1 / x` as the device may compute it (`Reordered`: two ulp high).
    fn reciprocal(&self, x: R) -> R {
        match self.arithmetic {
            Arithmetic::Shader => R::one() / x,
            Arithmetic::Reordered => (R::one() / x) * (R::one() + R::epsilon() + R::epsilon()),
        }
    }

    /// `a / b` as the device may compute it.
    fn divide(&self, a: R, b: R) -> R {
        match self.arithmetic {
            Arithmetic::Shader => a / b,
            Arithmetic::Reordered => a * self.reciprocal(b),
        }
    }

    /// `sqrt(x)` as the device may compute it (`Reordered`: the reciprocal of
    /// an inverse square root two ulp low).
    fn sqrt(&self, x: R) -> R {
        match self.arithmetic {
            Arithmetic::Shader => x.sqrt(),
            Arithmetic::Reordered => {
                let two_ulp = R::epsilon() + R::epsilon();
                self.reciprocal((R::one() / x.sqrt()) * (R::one() - two_ulp))
            }
        }
    }

    /// `imageLoad(volume, i).r` (BRICKED: at `i - volume_origin`, the
    /// brick's own texels).
    fn load(&self, i: [i32; 3]) -> R {
        let [nx, ny, _] = self.params.volume_size;
        let o = self.params.volume_origin;
        let at = [i[0] - o[0], i[1] - o[1], i[2] - o[2]];
        self.volume[(at[0] + nx * (at[1] + ny * at[2])) as usize]
    }

    /// The ray through the centre of a pixel; image rows go down, screen y goes up.
    pub fn camera_ray(&self, pixel: [u32; 2]) -> Ray<R> {
        let p = &self.params;
        let half = R::of(0.5);
        let x = (R::of_int(pixel[0] as i64) + half) * p.pixel_scale[0] - R::one();
        let y = R::one() - (R::of_int(pixel[1] as i64) + half) * p.pixel_scale[1];
        if self.spec.perspective {
            let d = p.forward + p.right * x + p.up * y;
            let length = self.sqrt(d.dot(d));
            let dir = V3::new(
                self.divide(d.x, length),
                self.divide(d.y, length),
                self.divide(d.z, length),
            );
            Ray {
                origin: p.eye,
                dir,
                inv_dir: V3::new(
                    self.reciprocal(dir.x),
                    self.reciprocal(dir.y),
                    self.reciprocal(dir.z),
                ),
            }
        } else {
            Ray {
                origin: p.eye + p.right * x + p.up * y,
                dir: p.forward,
                inv_dir: p.inv_forward,
            }
        }
    }

    /// Slab test: (t_enter, t_exit), empty when t_enter > t_exit; t >= 0.
    pub fn intersect_box(&self, ray: &Ray<R>) -> (R, R) {
        self.intersect_slabs(ray, self.params.box_min, self.params.box_max)
    }

    /// The shader's `intersect_slabs`: the slab test against `[box_lo, box_hi]`.
    fn intersect_slabs(&self, ray: &Ray<R>, box_lo: V3<R>, box_hi: V3<R>) -> (R, R) {
        let mut t_enter = R::zero();
        let mut t_exit = R::of(3.0e38);
        for axis in 0..3 {
            let o = ray.origin.axis(axis);
            let d = ray.dir.axis(axis);
            let lo = box_lo.axis(axis);
            let hi = box_hi.axis(axis);
            if d == R::zero() {
                if o < lo || o > hi {
                    return (R::one(), R::zero());
                }
            } else {
                let t0 = (lo - o) * ray.inv_dir.axis(axis);
                let t1 = (hi - o) * ray.inv_dir.axis(axis);
                t_enter = t_enter.max(t0.min(t1));
                t_exit = t_exit.min(t0.max(t1));
            }
        }
        (t_enter, t_exit)
    }

    /// Trilinear reconstruction at voxel coordinates v, loaded unless `cell`
    /// holds its voxels (the count of loads goes to `reads`).
    fn sample_volume(&self, v: V3<R>, cell: &mut Cell<R>, reads: &mut Reads) -> R {
        let dims = self.params.dims;
        let c = V3::new(
            clamp(v.x, R::zero(), R::of_int(dims[0] as i64 - 1)),
            clamp(v.y, R::zero(), R::of_int(dims[1] as i64 - 1)),
            clamp(v.z, R::zero(), R::of_int(dims[2] as i64 - 1)),
        );
        let i = [
            c.x.trunc_i32().min(dims[0] - 2),
            c.y.trunc_i32().min(dims[1] - 2),
            c.z.trunc_i32().min(dims[2] - 2),
        ];
        let f = c - V3::new(
            R::of_int(i[0] as i64),
            R::of_int(i[1] as i64),
            R::of_int(i[2] as i64),
        );
        if i != cell.index {
            cell.index = i;
            cell.corners = [
                self.load([i[0], i[1], i[2]]),
                self.load([i[0] + 1, i[1], i[2]]),
                self.load([i[0], i[1] + 1, i[2]]),
                self.load([i[0] + 1, i[1] + 1, i[2]]),
                self.load([i[0], i[1], i[2] + 1]),
                self.load([i[0] + 1, i[1], i[2] + 1]),
                self.load([i[0], i[1] + 1, i[2] + 1]),
                self.load([i[0] + 1, i[1] + 1, i[2] + 1]),
            ];
            reads.volume += 8;
        }
        let [c000, c100, c010, c110, c001, c101, c011, c111] = cell.corners;
        let c00 = self.lerp(c000, c100, f.x);
        let c10 = self.lerp(c010, c110, f.x);
        let c01 = self.lerp(c001, c101, f.x);
        let c11 = self.lerp(c011, c111, f.x);
        let c0 = self.lerp(c00, c10, f.y);
        let c1 = self.lerp(c01, c11, f.y);
        self.lerp(c0, c1, f.z)
    }

    /// Transfer function: the value's table coordinate, linear between
    /// entries (its two loads counted in `cache`).
    fn classify(&self, value: R, cache: &mut RayCache<R>) -> [R; 4] {
        self.classify_at(self.table_coordinate(value), cache)
    }

    /// A value's transfer-function table coordinate.
    fn table_coordinate(&self, value: R) -> R {
        let p = &self.params;
        clamp(value * p.tf_scale + p.tf_offset, R::zero(), R::one()) * p.tf_last
    }

    /// The transfer function at table coordinate x (ADAPTIVE: in the row of
    /// the segment's level), linear between entries.
    fn classify_at(&self, x: R, cache: &mut RayCache<R>) -> [R; 4] {
        self.classify_in_row(x, cache.table_base, cache)
    }

    /// The transfer function at table coordinate x in the bound table's row
    /// that starts at entry `row`, linear between entries.
    fn classify_in_row(&self, x: R, row: usize, cache: &mut RayCache<R>) -> [R; 4] {
        let p = &self.params;
        let i = x.trunc_i32().min(p.tf_last.trunc_i32() - 1);
        let f = x - R::of_int(i as i64);
        cache.reads.table += 2;
        if cache.table_entry.replace(i) == Some(i) {
            cache.reads.table_repeats += 1;
        }
        let at = row + i as usize;
        let lo = self.table[at];
        let hi = self.table[at + 1];
        std::array::from_fn(|c| self.lerp(lo[c], hi[c], f))
    }

    /// The value gradient at voxel coordinates `v` by central differences
    /// one voxel apart, per world unit (LIGHTING, GRADIENT_OPACITY).
    fn gradient(&self, v: V3<R>, reads: &mut Reads) -> V3<R> {
        let (one, zero) = (R::one(), R::zero());
        let (ex, ey, ez) = (
            V3::new(one, zero, zero),
            V3::new(zero, one, zero),
            V3::new(zero, zero, one),
        );
        let mut around = Cell::none(); // the gradient's reads, apart from the ray's cell
        let g = V3::new(
            self.sample_volume(v + ex, &mut around, reads)
                - self.sample_volume(v - ex, &mut around, reads),
            self.sample_volume(v + ey, &mut around, reads)
                - self.sample_volume(v - ey, &mut around, reads),
            self.sample_volume(v + ez, &mut around, reads)
                - self.sample_volume(v - ez, &mut around, reads),
        );
        g * self.params.inv_spacing
    }

    /// The opacity factor of gradient `g` (GRADIENT_OPACITY).
    fn gradient_factor(&self, g: V3<R>) -> R {
        let p = &self.params;
        let m = g.dot(g).sqrt() * p.gradient_scale;
        factor_of(&p.gradient_points[..p.gradient_point_count], m)
    }

    /// Blinn-Phong with a headlight, the normal the gradient `g` (LIGHTING).
    fn shade(&self, rgb: V3<R>, g: V3<R>, dir: V3<R>) -> V3<R> {
        let p = &self.params;
        let one = R::one();
        let length2 = g.dot(g);
        if length2 == R::zero() {
            return rgb;
        }
        let facing = g.dot(dir).abs() / length2.sqrt();
        let diffuse = p.shading[0] + p.shading[1] * facing;
        let specular = p.shading[2] * facing.powf(p.shading[3]);
        let lit = rgb * diffuse;
        V3::new(
            (lit.x + specular).min(one),
            (lit.y + specular).min(one),
            (lit.z + specular).min(one),
        )
    }

    /// The world position of sample number j (counted from the ray's start).
    fn sample_point(&self, ray: &Ray<R>, t_start: R, j: usize) -> V3<R> {
        ray.origin + ray.dir * (t_start + R::of_int(j as i64) * self.params.sample_step)
    }

    /// The voxel coordinates of world position `pos`.
    fn voxel_of(&self, pos: V3<R>) -> V3<R> {
        (pos - self.params.box_min) * self.params.inv_spacing
    }

    /// The voxel coordinates of sample number j (counted from the ray's start).
    fn sample_position(&self, ray: &Ray<R>, t_start: R, j: usize) -> V3<R> {
        self.voxel_of(self.sample_point(ray, t_start, j))
    }

    /// The run `[first, end)` of the ray's segments that can hold a kept
    /// sample (the shader's `kept_segments`): those reaching the crop box
    /// (widened by CROP_MARGIN) and every plane's kept side, a segment to
    /// spare at either end.
    fn kept_segments(&self, ray: &Ray<R>, t_start: R, segments: usize) -> (usize, usize) {
        let p = &self.params;
        let margin = R::of(CROP_MARGIN);
        let corner = |crop: V3<R>, m: R| {
            let at = |axis: usize| {
                p.box_min.axis(axis) + self.divide(crop.axis(axis) + m, p.inv_spacing.axis(axis))
            };
            V3::new(at(0), at(1), at(2))
        };
        let (lo, hi) = (corner(p.crop_lo, -margin), corner(p.crop_hi, margin));
        let (mut t0, mut t1) = self.intersect_slabs(ray, lo, hi);
        for plane in &p.clip_planes[..p.plane_count] {
            let (o, d) = (ray.origin, ray.dir);
            let along = plane[0] * d.x + plane[1] * d.y + plane[2] * d.z;
            let at = plane[0] * o.x + plane[1] * o.y + plane[2] * o.z + plane[3];
            if along == R::zero() {
                if at < R::zero() {
                    return (0, 0);
                }
            } else {
                let t = self.divide(-at, along);
                if along > R::zero() {
                    t0 = t0.max(t);
                } else {
                    t1 = t1.min(t);
                }
            }
        }
        if t0 > t1 {
            return (0, 0);
        }
        let last = R::of_int(segments as i64);
        let first = clamp(
            ((t0 - t_start) * p.inv_unit_step).floor() - R::one(),
            R::zero(),
            last,
        );
        let end = clamp(
            ((t1 - t_start) * p.inv_unit_step).floor() + R::of(2.0),
            R::zero(),
            last,
        );
        (first.trunc_i32() as usize, end.trunc_i32() as usize)
    }

    /// Whether the sample at world position `pos`, voxel coordinates `v`, is
    /// kept (the shader's `kept`): within the crop box give or take
    /// CROP_MARGIN, and on the kept side of every clipping plane.
    fn kept(&self, pos: V3<R>, v: V3<R>) -> bool {
        let p = &self.params;
        let margin = R::of(CROP_MARGIN);
        for axis in 0..3 {
            let c = v.axis(axis);
            if c < p.crop_lo.axis(axis) - margin || c > p.crop_hi.axis(axis) + margin {
                return false;
            }
        }
        p.clip_planes[..p.plane_count].iter().all(|plane| {
            plane[0] * pos.x + plane[1] * pos.y + plane[2] * pos.z + plane[3] >= R::zero()
        })
    }

    /// A sample classified at v, shaded with LIGHTING (transparent samples
    /// composite nothing: they skip their gradient).
    fn lit(&self, rgba: [R; 4], v: V3<R>, dir: V3<R>, reads: &mut Reads) -> [R; 4] {
        let mut rgba = rgba;
        if (self.spec.lighting || self.spec.gradient_opacity) && rgba[3] > R::zero() {
            let g = self.gradient(v, reads);
            if self.spec.gradient_opacity {
                rgba[3] = rgba[3] * self.gradient_factor(g);
            }
            if self.spec.lighting {
                let lit = self.shade(rgb(&rgba), g, dir);
                rgba = [lit.x, lit.y, lit.z, rgba[3]];
            }
        }
        rgba
    }

    /// The colour of table coordinate `x` at `v`, shaded with LIGHTING: the
    /// compact segments' compositing pass, whose opacity `opacity_at` gave
    /// (the gradient is taken again only to shade, never for the factor).
    fn colour_at(&self, x: R, v: V3<R>, dir: V3<R>, cache: &mut RayCache<R>) -> V3<R> {
        let rgba = self.classify_at(x, cache);
        if self.spec.lighting && rgba[3] > R::zero() {
            return self.shade(rgb(&rgba), self.gradient(v, &mut cache.reads), dir);
        }
        rgb(&rgba)
    }

    /// The opacity of table coordinate `x` at `v`: the table's, times the
    /// gradient's factor with GRADIENT_OPACITY (what `lit` leaves in alpha).
    fn opacity_at(&self, x: R, v: V3<R>, cache: &mut RayCache<R>) -> R {
        let mut a = self.classify_at(x, cache)[3];
        if self.spec.gradient_opacity && a > R::zero() {
            a = a * self.gradient_factor(self.gradient(v, &mut cache.reads));
        }
        a
    }

    /// The classified (and, with LIGHTING, shaded) sample number j along the
    /// ray, which keeps `cache` from sample to sample.
    fn sample_ray(&self, ray: &Ray<R>, t_start: R, j: usize, cache: &mut RayCache<R>) -> [R; 4] {
        let pos = self.sample_point(ray, t_start, j);
        let v = self.voxel_of(pos);
        if self.spec.clip && !self.kept(pos, v) {
            return [R::zero(); 4]; // dropped: transparent, and no read
        }
        let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
        let rgba = self.classify(value, cache);
        self.lit(rgba, v, ray.dir, &mut cache.reads)
    }

    /// ADAPTIVE: sample j, a segment's first, classified and lit as
    /// `sample_ray` does; a correction baked into the table takes the
    /// opacity of the trapezoid weight from the segment's level's row and
    /// the one at `other_row` (the same row but at a seam; the shader's
    /// `first_sample` says more).
    fn first_sample(
        &self,
        ray: &Ray<R>,
        t_start: R,
        j: usize,
        other_row: usize,
        cache: &mut RayCache<R>,
    ) -> [R; 4] {
        let pos = self.sample_point(ray, t_start, j);
        let v = self.voxel_of(pos);
        if self.spec.clip && !self.kept(pos, v) {
            return [R::zero(); 4]; // dropped: transparent, and no read
        }
        let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
        let x = self.table_coordinate(value);
        let mut rgba = self.classify_at(x, cache);
        if other_row != cache.table_base {
            let other = self.classify_in_row(x, other_row, cache)[3];
            rgba[3] = mean_depth_opacity(rgba[3], other);
        }
        self.lit(rgba, v, ray.dir, &mut cache.reads)
    }

    /// The interval from table coordinate `front` to `back`, bilinear
    /// between the interval table's entries (PREINTEGRATED).
    fn interval_at(&self, front: R, back: R) -> [R; 4] {
        let p = &self.params;
        let last = p.tf_last.trunc_i32() - 1;
        let i = front.trunc_i32().min(last);
        let j = back.trunc_i32().min(last);
        let fi = front - R::of_int(i as i64);
        let fj = back - R::of_int(j as i64);
        let size = last as usize + 2;
        let at = |i: i32, j: i32| self.intervals[j as usize * size + i as usize];
        let (c00, c10, c01, c11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
        std::array::from_fn(|c| {
            let lo = self.lerp(c00[c], c10[c], fi);
            let hi = self.lerp(c01[c], c11[c], fi);
            self.lerp(lo, hi, fj)
        })
    }

    /// Composites, times `weight` (1 or 0), the interval `([front, back],
    /// j_back, length, weight)`: from table coordinate `front` to `back`,
    /// ending at sample `j_back` (the exit for the ray's last), `length`
    /// sample steps long (the shader's `composite_interval`).
    fn composite_interval(
        &self,
        (color, alpha): (&mut V3<R>, &mut R),
        ray: &Ray<R>,
        t_start: R,
        ([front, back], j_back, length, weight): ([R; 2], usize, R, R),
        reads: &mut Reads,
    ) {
        let interval = self.interval_at(front, back);
        let mut premultiplied = rgb(&interval);
        let mut a = interval[3];
        let one = R::one();
        if (self.spec.lighting || self.spec.gradient_opacity) && a > R::zero() {
            // The interval's midpoint (j_back is 0 only where the weight is).
            let steps = R::of_int(j_back as i64 - 1) + R::of(0.5) * length;
            let mid = ray.origin + ray.dir * (t_start + steps * self.params.sample_step);
            let g = self.gradient(self.voxel_of(mid), reads);
            let mut b = a;
            if self.spec.gradient_opacity {
                let n = R::of_int(self.spec.oversample as i64);
                let unit = one - (one - a).powf(n);
                b = one - (one - self.gradient_factor(g) * unit).powf(length * (one / n));
            } else if length < one {
                b = one - (one - a).powf(length);
            }
            if self.spec.lighting {
                let mean = V3::new(
                    self.divide(premultiplied.x, a),
                    self.divide(premultiplied.y, a),
                    self.divide(premultiplied.z, a),
                );
                premultiplied = self.shade(mean, g, ray.dir) * b;
            } else {
                premultiplied = premultiplied * self.divide(b, a);
            }
            a = b;
        } else if !(self.spec.lighting || self.spec.gradient_opacity)
            && length < one
            && a > R::zero()
        {
            // The ray's last interval.
            let b = one - (one - a).powf(length);
            premultiplied = premultiplied * self.divide(b, a);
            a = b;
        }
        composite_premultiplied(color, alpha, premultiplied * weight, weight * a);
    }

    /// The length in sample steps, in [0, 1], of the interval from the ray's
    /// last sample to its exit (PREINTEGRATED; see `layout_between`).
    fn exit_length(&self, t_enter: R, t_exit: R, segments: usize, last_count: usize) -> R {
        let unit_length = (t_exit - t_enter) * self.params.inv_unit_step;
        let n = R::of_int(self.spec.oversample as i64);
        let past_last =
            (unit_length - R::of_int(segments as i64 - 1)) * n - R::of_int(last_count as i64 - 1);
        clamp(past_last, R::zero(), R::one())
    }

    /// The cell (its lowest voxel) of the sample at voxel coordinates `v`:
    /// the 2x2x2 voxels `sample_volume` reads (the shader's `cell_of`).
    fn cell_of(&self, v: V3<R>) -> [i32; 3] {
        let dims = self.params.dims;
        let v = [v.x, v.y, v.z];
        std::array::from_fn(|a| {
            let c = clamp(v[a], R::zero(), R::of_int(dims[a] as i64 - 1));
            c.trunc_i32().min(dims[a] - 2)
        })
    }

    /// How many voxel segments from segment k on composite nothing: 0 when
    /// the brick of `cell`, the cell of segment k's unit sample (at voxel
    /// coordinates `v`), is occupied, else 1 plus
    /// the segments after it whose unit samples surely stay in the cube of
    /// empty bricks around it (SKIP_EMPTY; the shader's `empty_segments`, see
    /// src/skip/bricks.rs); and the grid's byte for the brick (ADAPTIVE: its
    /// level too).
    pub fn empty_segments(
        &self,
        cell: [i32; 3],
        v: V3<R>,
        segment_voxels: V3<R>,
        segment_rate: V3<R>,
    ) -> (usize, u8) {
        let p = &self.params;
        let v = [v.x, v.y, v.z];
        let step = [segment_voxels.x, segment_voxels.y, segment_voxels.z];
        let rate = [segment_rate.x, segment_rate.y, segment_rate.z];
        let b = cell.map(|c| c >> p.brick_shift);
        let [bx, by, _] = p.brick_dims;
        let brick = self.empty_space[((b[2] * by + b[1]) * bx + b[0]) as usize]; // imageLoad(empty_space, b)
        let d = match self.spec.adaptive {
            true => adaptive::distance_of(brick) as i32,
            false => brick as i32,
        };
        if d == 0 {
            return (0, brick);
        }
        let size = R::of_int(1 << p.brick_shift);
        let margin = R::of(LEAP_MARGIN);
        let mut steps = R::of(1.0e6);
        for a in 0..3 {
            let (first, last) = (b[a] - (d - 1), b[a] + (d - 1));
            let lo = if first <= 0 {
                R::of(-1.0e30)
            } else {
                R::of_int(first as i64) * size
            };
            let hi = if last >= p.brick_dims[a] - 1 {
                R::of(1.0e30)
            } else {
                R::of_int(last as i64 + 1) * size
            };
            if step[a] > R::zero() {
                steps = steps.min((hi - v[a] - margin) * rate[a]);
            } else if step[a] < R::zero() {
                steps = steps.min((v[a] - lo - margin) * -rate[a]);
            }
        }
        (1 + steps.max(R::zero()).trunc_i32() as usize, brick)
    }

    /// The pixel's offset of the ray start in [0, 1) unit steps (JITTER).
    pub fn jitter_offset(&self, pixel: [u32; 2]) -> R {
        let index = pixel[1]
            .wrapping_mul(self.params.image_size[0])
            .wrapping_add(pixel[0]);
        let h = pcg_hash(index ^ pcg_hash(self.params.jitter_seed));
        R::of_int((h >> 8) as i64) * R::of(1.0 / 16777216.0)
    }

    /// How a pixel's ray is cut into segments (the first lines of the shader's
    /// `march`): `None` for a ray that misses the box (or, with jitter, ends
    /// before its offset start).
    pub fn segment_layout(&self, ray: &Ray<R>, pixel: [u32; 2]) -> Option<SegmentLayout<R>> {
        let (mut t_enter, t_exit) = self.intersect_box(ray);
        if self.spec.jitter {
            t_enter = t_enter + self.jitter_offset(pixel) * self.params.unit_step;
        }
        self.layout_between(t_enter, t_exit)
    }

    /// How the ray from `t_enter` to `t_exit` is cut into segments.
    fn layout_between(&self, t_enter: R, t_exit: R) -> Option<SegmentLayout<R>> {
        let n = self.spec.oversample;
        if t_enter > t_exit {
            return None;
        }
        let unit_length = (t_exit - t_enter) * self.params.inv_unit_step;
        let segments = unit_length.trunc_i32() as usize + 1;
        let last_count = self.last_segment_samples(t_enter, t_exit, segments, n);
        Some(SegmentLayout {
            t_enter,
            t_exit,
            segments,
            last_count,
        })
    }

    /// The samples (1..=n) of the last of the `segments` voxel segments of
    /// the ray from `t_enter` to `t_exit` at n samples per voxel length.
    fn last_segment_samples(&self, t_enter: R, t_exit: R, segments: usize, n: usize) -> usize {
        let unit_length = (t_exit - t_enter) * self.params.inv_unit_step;
        let last_samples = (unit_length - R::of_int(segments as i64 - 1)) * R::of_int(n as i64);
        n.min(last_samples.trunc_i32() as usize + 1)
    }

    /// Calls `visit` with the classified opacities of every segment of the
    /// ray, N slots each (those past a partial segment's end are 0), from the
    /// box entry to the exit, ignoring early termination.
    pub fn for_each_segment(&self, ray: &Ray<R>, pixel: [u32; 2], mut visit: impl FnMut(&[R])) {
        let n = self.spec.oversample;
        let Some(layout) = self.segment_layout(ray, pixel) else {
            return;
        };
        let mut alphas = [R::zero(); MAX_OVERSAMPLE as usize];
        let mut cache = RayCache::new();
        for k in 0..layout.segments {
            let count = if k == layout.segments - 1 {
                layout.last_count
            } else {
                n
            };
            for (s, a) in alphas[..n].iter_mut().enumerate() {
                *a = if s < count {
                    self.sample_ray(ray, layout.t_enter, k * n + s, &mut cache)[3]
                } else {
                    R::zero()
                };
            }
            visit(&alphas[..n]);
        }
    }

    /// The probe (the shader's `probe_march`; `PreparedScene::probe`): the
    /// maximum value of every sample from the box entry to the exit, each
    /// loaded from a fresh cell, in grey and opaque (a ray that takes no
    /// sample leaves the background, opacity 0), and the samples taken.
    pub fn probe_march(&self, ray: &Ray<R>) -> ([R; 4], u32, Reads) {
        let n = self.spec.oversample;
        let (t_enter, t_exit) = self.intersect_box(ray);
        let mut reads = Reads::default();
        let Some(layout) = self.layout_between(t_enter, t_exit) else {
            let bg = self.params.background;
            return ([bg.x, bg.y, bg.z, R::zero()], 0, reads);
        };
        let samples = (layout.segments - 1) * n + layout.last_count;
        let mut m = R::zero();
        for j in 0..samples {
            let v = self.sample_position(ray, t_enter, j);
            m = m.max(self.sample_volume(v, &mut Cell::none(), &mut reads));
        }
        ([m, m, m, R::one()], samples as u32, reads)
    }

    /// Whether `cell`, the cell of a segment's unit sample, is clear (the
    /// shader's `clear_cell`; src/skip/clear_cells.rs).
    fn clear_cell(&self, cell: [i32; 3]) -> bool {
        let i = cell.map(|c| c as u32);
        self.clear_cells.is_some_and(|cells| cells.is_clear(i))
    }

    /// Whether the unit sample of segment k has passed `plane` along `axis`
    /// (BRICKED; the shader's `past_plane`).
    fn past_plane(&self, ray: &Ray<R>, t_start: R, k: usize, axis: usize, plane: i32) -> bool {
        let n = self.spec.oversample;
        let c = self.cell_of(self.sample_position(ray, t_start, k * n))[axis];
        match ray.dir.axis(axis) > R::zero() {
            true => c >= plane,
            false => c < plane,
        }
    }

    /// The first segment (0..=segments) whose unit sample has passed `plane`
    /// along `axis` (the shader's `first_past`): an estimate, then exact steps.
    fn first_past(
        &self,
        ray: &Ray<R>,
        t_start: R,
        segments: usize,
        axis: usize,
        plane: i32,
    ) -> usize {
        let p = &self.params;
        let world = p.box_min.axis(axis) + R::of_int(plane as i64) / p.inv_spacing.axis(axis);
        let t = (world - ray.origin.axis(axis)) * ray.inv_dir.axis(axis);
        let estimate = ((t - t_start) * p.inv_unit_step).floor();
        let mut k = clamp(estimate, R::zero(), R::of_int(segments as i64)).trunc_i32() as usize;
        while k > 0 && self.past_plane(ray, t_start, k - 1, axis, plane) {
            k -= 1;
        }
        while k < segments && !self.past_plane(ray, t_start, k, axis, plane) {
            k += 1;
        }
        k
    }

    /// The segments `first..end` of the ray that the brick owns: those whose
    /// unit sample's cell lies in `owned_lo..owned_hi` (the shader's
    /// `owned_segments`).
    pub fn owned_segments(&self, ray: &Ray<R>, t_start: R, segments: usize) -> (usize, usize) {
        let p = &self.params;
        let (mut first, mut end) = (0, segments);
        for axis in 0..3 {
            let (lo, hi) = (p.owned_lo[axis], p.owned_hi[axis]);
            let d = ray.dir.axis(axis);
            if d == R::zero() {
                // The ray keeps one cell along the axis.
                let c = self.cell_of(self.sample_position(ray, t_start, 0))[axis];
                if c < lo || c >= hi {
                    return (0, 0);
                }
            } else {
                let (enter, leave) = if d > R::zero() { (lo, hi) } else { (hi, lo) };
                first = first.max(self.first_past(ray, t_start, segments, axis, enter));
                end = end.min(self.first_past(ray, t_start, segments, axis, leave));
            }
        }
        (first, end.max(first))
    }

    /// One pixel: composited colour over the background, accumulated opacity,
    /// and the number of samples taken. Segments, partial last segments and
    /// early termination as described in shaders/raycast.comp (`march`).
    pub fn march(&self, ray: &Ray<R>, pixel: [u32; 2]) -> ([R; 4], u32) {
        let (rgba, samples, _) = self.march_observed(ray, pixel, |_| {});
        (rgba, samples)
    }

    /// `march`, with the ray's depth (the shader's DEPTH): the ray distance
    /// of the sample after which its accumulated opacity first reached the
    /// depth threshold, +inf where it never did.
    pub fn march_with_depth(&self, ray: &Ray<R>, pixel: [u32; 2]) -> ([R; 4], u32, R) {
        let marched = self.march_pass(ray, pixel, ([R::zero(); 4], 0), |_| {});
        // Not reached (-1, as the shader leaves it): +inf.
        let depth = match marched.depth < R::zero() {
            true => R::infinity(),
            false => marched.depth,
        };
        (marched.rgba, marched.samples, depth)
    }

    /// A BRICKED pass over one pixel: the brick's segments composited on
    /// `before` (premultiplied colour and opacity, and samples, that the
    /// bricks in front of it left); premultiplied, without the background.
    pub fn march_from(
        &self,
        ray: &Ray<R>,
        pixel: [u32; 2],
        before: ([R; 4], u32),
    ) -> ([R; 4], u32) {
        let marched = self.march_pass(ray, pixel, before, |_| {});
        (marched.rgba, marched.samples)
    }

    /// `march` (or, for a projection, `project`), with the image reads the
    /// ray made.
    pub fn march_counted(&self, ray: &Ray<R>, pixel: [u32; 2]) -> ([R; 4], u32, Reads) {
        match self.spec.blend.is_projection() {
            true => self.project(ray, pixel),
            false => self.march_observed(ray, pixel, |_| {}),
        }
    }

    /// An intensity projection (the shader's PROJECTION function): the
    /// largest, smallest or mean window coordinate of every sample of the
    /// ray, the same samples as `march`'s, and the transfer function there
    /// over the background; a maximum stops at the table's top and a
    /// minimum at its bottom, where further samples change nothing.
    pub fn project(&self, ray: &Ray<R>, pixel: [u32; 2]) -> ([R; 4], u32, Reads) {
        let n = self.spec.oversample;
        let p = &self.params;
        let mut cache = RayCache::new();
        let bg = p.background;
        let Some(layout) = self.segment_layout(ray, pixel) else {
            return ([bg.x, bg.y, bg.z, R::zero()], 0, cache.reads);
        };
        let mut total = (layout.segments - 1) * n + layout.last_count;
        let mut j_first = 0;
        if self.spec.clip {
            let (first, end) = self.kept_segments(ray, layout.t_enter, layout.segments);
            (j_first, total) = (first * n, total.min(end * n));
        }
        let mut u = match self.spec.blend {
            Blend::Maximum => R::of(-3.0e38),
            Blend::Minimum => R::of(3.0e38),
            _ => R::zero(),
        };
        let mut samples = 0u32;
        for j in j_first..total {
            let pos = self.sample_point(ray, layout.t_enter, j);
            let v = self.voxel_of(pos);
            if self.spec.clip && !self.kept(pos, v) {
                continue; // dropped: not a sample of the projection
            }
            let w =
                self.sample_volume(v, &mut cache.cell, &mut cache.reads) * p.tf_scale + p.tf_offset;
            samples += 1;
            match self.spec.blend {
                Blend::Maximum => {
                    u = u.max(w);
                    if u >= R::one() {
                        break;
                    }
                }
                Blend::Minimum => {
                    u = u.min(w);
                    if u <= R::zero() {
                        break;
                    }
                }
                _ => u = u + w,
            }
        }
        if samples == 0 {
            return ([bg.x, bg.y, bg.z, R::zero()], 0, cache.reads); // every sample dropped
        }
        if self.spec.blend == Blend::Average {
            u = u / R::of_int(samples as i64);
        }
        let rgba = self.classify_at(clamp(u, R::zero(), R::one()) * p.tf_last, &mut cache);
        let rest = R::one() - rgba[3];
        let out = [
            rgba[3] * rgba[0] + rest * bg.x,
            rgba[3] * rgba[1] + rest * bg.y,
            rgba[3] * rgba[2] + rest * bg.z,
            rgba[3],
        ];
        (out, samples, cache.reads)
    }

    /// `march_counted`, calling `observe` with the accumulated opacity after
    /// every composited sample (for tests of the compositing invariants).
    pub fn march_observed(
        &self,
        ray: &Ray<R>,
        pixel: [u32; 2],
        observe: impl FnMut(R),
    ) -> ([R; 4], u32, Reads) {
        let marched = self.march_pass(ray, pixel, ([R::zero(); 4], 0), observe);
        (marched.rgba, marched.samples, marched.reads)
    }

    /// The shader's `march`, from `before` (zero but for BRICKED passes).
    fn march_pass(
        &self,
        ray: &Ray<R>,
        pixel: [u32; 2],
        before: ([R; 4], u32),
        mut observe: impl FnMut(R),
    ) -> Marched<R> {
        let n = self.spec.oversample;
        // The variant's correction (the shader's PER_SEGMENT, SEGMENT_FACTOR
        // and SAMPLE_CORRECTION).
        let scheme = self.spec.correction.method::<R>().scheme;
        let ([r, g, b, a], mut samples) = before;
        let mut color = V3::new(r, g, b);
        let mut alpha = a;
        let mut cache = RayCache::new(); // the cell the ray's samples last read
                                         // DEPTH: -1 until the opacity reaches the threshold (`take_depth`).
        let mut depth = -R::one();
        let mut take_depth = |alpha: R, t: R| {
            if depth < R::zero() && alpha >= self.params.depth_threshold {
                depth = t;
            }
        };
        if self.spec.bricked && alpha >= self.params.termination {
            return Marched {
                rgba: before.0,
                samples,
                reads: cache.reads,
                depth,
            };
        }
        if let Some(SegmentLayout {
            t_enter,
            t_exit,
            segments,
            last_count,
        }) = self.segment_layout(ray, pixel)
        {
            let inv_n = R::one() / R::of_int(n as i64);
            let segment_voxels =
                ray.dir * (R::of_int(n as i64) * self.params.sample_step) * self.params.inv_spacing;
            // Used only where segment_voxels is not 0.
            let segment_rate = V3::new(
                R::one() / segment_voxels.x,
                R::one() / segment_voxels.y,
                R::one() / segment_voxels.z,
            );
            // One segment's samples (per-segment corrections only).
            let mut segment = [[R::zero(); 4]; MAX_OVERSAMPLE as usize];
            let mut segment_alpha = [R::zero(); MAX_OVERSAMPLE as usize];
            let mut segment_x = [R::zero(); MAX_OVERSAMPLE as usize]; // COMPACT_SEGMENTS
            let (mut k, mut end) = match self.spec.bricked {
                true => self.owned_segments(ray, t_enter, segments),
                false => (0, segments),
            };
            if self.spec.clip {
                let (first, last) = self.kept_segments(ray, t_enter, segments);
                (k, end) = (k.max(first), end.min(last));
            }
            // PREINTEGRATED: the last sample taken (None: none yet) and its
            // table coordinate, the front of the next interval; for a pass or
            // a clipped run that starts past the first segment, the sample
            // before it.
            let mut front_sample: Option<usize> = None;
            let mut front_x = R::zero();
            let first = k; // this pass's (or clipped run's) first segment
            if self.spec.correction.is_preintegrated() && k > 0 && k < end {
                front_sample = Some(k * n - 1);
                let v = self.sample_position(ray, t_enter, k * n - 1);
                let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
                front_x = self.table_coordinate(value);
            }
            // The grid's byte for segment k's brick (ADAPTIVE: its N's level).
            let mut unit_brick = 0u8;
            // ADAPTIVE: the last segment sampled and its level.
            let mut sampled: Option<(usize, u32)> = None;
            while k < end {
                if self.spec.skip_empty {
                    // Leap over empty segments (their samples would all be transparent).
                    while k < end {
                        // Segment k's unit sample's position, where the leap tests.
                        let v = self.sample_position(ray, t_enter, k * n);
                        // BRICKED: the brick's own grid and bits (from volume_origin on).
                        let o = self.params.volume_origin;
                        let at = v - V3::new(
                            R::of_int(o[0] as i64),
                            R::of_int(o[1] as i64),
                            R::of_int(o[2] as i64),
                        );
                        let c = self.cell_of(v);
                        let at_cell = [c[0] - o[0], c[1] - o[1], c[2] - o[2]];
                        let mut leap;
                        (leap, unit_brick) =
                            self.empty_segments(at_cell, at, segment_voxels, segment_rate);
                        if leap == 0 && self.clear_cell(at_cell) {
                            leap = 1; // the segment composites nothing
                        }
                        if leap == 0 {
                            break;
                        }
                        k += leap;
                    }
                    if k >= end {
                        break;
                    }
                }
                // The segment's N (ADAPTIVE: its brick's, 2^level), the
                // steps of the sample index between its samples, 1 / its N,
                // and its samples (the shader's comment says more).
                let level = adaptive::level_of(unit_brick) as u32;
                let (segment_n, stride, segment_inv_n, count) = match self.spec.adaptive {
                    true => {
                        let segment_n = 1usize << level;
                        cache.table_base = level as usize * self.params.level_table_stride as usize;
                        let count = match k == segments - 1 {
                            true => self.last_segment_samples(t_enter, t_exit, segments, segment_n),
                            false => segment_n,
                        };
                        let inv = R::one() / R::of_int(segment_n as i64);
                        (segment_n, n >> level, inv, count)
                    }
                    false => (n, 1, inv_n, if k == segments - 1 { last_count } else { n }),
                };
                if let Scheme::PerSegment {
                    cpu: segment_factor,
                    ..
                } = scheme
                {
                    // All N slots, the ones past a partial segment's end transparent.
                    for s in 0..n {
                        segment_alpha[s] = R::zero();
                        if self.spec.compact_segments {
                            // COMPACT_SEGMENTS: the opacity and the table coordinate.
                            segment_x[s] = R::zero();
                            if s < count {
                                let pos = self.sample_point(ray, t_enter, k * n + s * stride);
                                let v = self.voxel_of(pos);
                                if !self.spec.clip || self.kept(pos, v) {
                                    let value =
                                        self.sample_volume(v, &mut cache.cell, &mut cache.reads);
                                    segment_x[s] = self.table_coordinate(value);
                                    segment_alpha[s] = self.opacity_at(segment_x[s], v, &mut cache);
                                }
                            }
                        } else {
                            segment[s] = if s < count {
                                self.sample_ray(ray, t_enter, k * n + s * stride, &mut cache)
                            } else {
                                [R::zero(); 4]
                            };
                            segment_alpha[s] = segment[s][3];
                        }
                    }
                    let mut p = R::one(); // N = 1: the unit sample alone, uncorrected
                    if segment_n > 1 {
                        p = segment_factor(&segment_alpha[..segment_n], segment_inv_n);
                    }
                    for s in 0..n {
                        let colour = match self.spec.compact_segments {
                            // Classified (and shaded) again from the same coordinate.
                            true if s < count => {
                                let v = self.sample_position(ray, t_enter, k * n + s * stride);
                                self.colour_at(segment_x[s], v, ray.dir, &mut cache)
                            }
                            true => V3::new(R::zero(), R::zero(), R::zero()),
                            false => rgb(&segment[s]),
                        };
                        composite(&mut color, &mut alpha, colour, p * segment_alpha[s]);
                        observe(alpha);
                        let j = R::of_int((k * n + s * stride) as i64);
                        take_depth(alpha, t_enter + j * self.params.sample_step);
                    }
                } else if let Scheme::Preintegrated = scheme {
                    // Segment k composites the intervals that end at its
                    // samples, from the sample before its first on (the
                    // shader's comment says why).
                    let j = k * n;
                    if self.spec.skip_empty && j > 0 && front_sample != Some(j - 1) {
                        // After a leap.
                        let v = self.sample_position(ray, t_enter, j - 1);
                        let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
                        front_x = self.table_coordinate(value);
                    }
                    for s in 0..count {
                        let pos = self.sample_point(ray, t_enter, j + s);
                        let v = self.voxel_of(pos);
                        let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
                        let back_x = self.table_coordinate(value);
                        let kept = !self.spec.clip || self.kept(pos, v);
                        let interval = (
                            [front_x, back_x],
                            j + s,
                            R::one(),
                            weight(j + s > 0 && kept),
                        );
                        self.composite_interval(
                            (&mut color, &mut alpha),
                            ray,
                            t_enter,
                            interval,
                            &mut cache.reads,
                        );
                        observe(alpha);
                        let t = t_enter + R::of_int((j + s) as i64) * self.params.sample_step;
                        take_depth(alpha, t);
                        front_x = back_x;
                    }
                    front_sample = Some(j + count - 1);
                } else {
                    // ADAPTIVE: the first sample's weight, the trapezoid
                    // rule's where the segment before was sampled at
                    // another N, and the other row it reads (the shader's
                    // comment says why not after a leap).
                    let seam = match sampled {
                        Some((segment, before)) if segment + 1 == k && before != level => {
                            Some(before)
                        }
                        _ => None,
                    };
                    let (first_inv_n, other_row) = match seam {
                        Some(before) => {
                            let inv_before = R::one() / R::of_int(1 << before);
                            let row = before as usize * self.params.level_table_stride as usize;
                            (R::of(0.5) * (segment_inv_n + inv_before), row)
                        }
                        None => (segment_inv_n, cache.table_base),
                    };
                    // The shader's `composite_sample`, and for a segment's
                    // first sample (ADAPTIVE) `first_sample`: each then
                    // `composite_weighted`.
                    for s in 0..count {
                        let j = k * n + s * stride;
                        let (rgba, sample_inv_n) = match self.spec.adaptive && s == 0 {
                            true => (
                                self.first_sample(ray, t_enter, j, other_row, &mut cache),
                                first_inv_n,
                            ),
                            false => (self.sample_ray(ray, t_enter, j, &mut cache), segment_inv_n),
                        };
                        let mut a = rgba[3];
                        if let Scheme::PerSample {
                            cpu: sample_correction,
                            ..
                        } = scheme
                        {
                            // A weight of 1 (N = 1) is the identity: no arithmetic.
                            if sample_inv_n < R::one() {
                                a = sample_correction(a, sample_inv_n);
                            }
                        }
                        // A baked correction: the table itself holds corrected opacities.
                        composite(&mut color, &mut alpha, rgb(&rgba), a);
                        observe(alpha);
                        let t = t_enter + R::of_int(j as i64) * self.params.sample_step;
                        take_depth(alpha, t);
                    }
                }
                samples += count as u32;
                sampled = Some((k, level));
                k += 1;
                if alpha >= self.params.termination {
                    break;
                }
            }
            // PREINTEGRATED: the ray's last interval, from its last sample to
            // the exit over its true length, where this pass owns the last
            // segment (its run is not empty and ends there) and took or leapt
            // over it (after a leap, the last
            // sample read again; the shader's comment says why).
            let last_sample = (segments - 1) * n + last_count - 1;
            let owns_last = first < end && end == segments;
            if self.spec.correction.is_preintegrated() && owns_last && k >= segments {
                if front_sample != Some(last_sample) {
                    let v = self.sample_position(ray, t_enter, last_sample);
                    let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
                    front_x = self.table_coordinate(value);
                }
                let tail = self.exit_length(t_enter, t_exit, segments, last_count);
                let pos = ray.origin + ray.dir * t_exit;
                let v = self.voxel_of(pos);
                let value = self.sample_volume(v, &mut cache.cell, &mut cache.reads);
                let back_x = self.table_coordinate(value);
                // An exit at the last sample composites nothing (and takes no
                // pow of length 0).
                let kept = !self.spec.clip || self.kept(pos, v);
                let length = if tail > R::zero() { tail } else { R::one() };
                let composites = tail > R::zero() && kept;
                let interval = (
                    [front_x, back_x],
                    last_sample + 1,
                    length,
                    weight(composites),
                );
                self.composite_interval(
                    (&mut color, &mut alpha),
                    ray,
                    t_enter,
                    interval,
                    &mut cache.reads,
                );
                observe(alpha);
                take_depth(alpha, t_exit);
            }
        }
        if self.spec.bricked {
            // Premultiplied: the background is added once, after the last brick.
            return Marched {
                rgba: [color.x, color.y, color.z, alpha],
                samples,
                reads: cache.reads,
                depth,
            };
        }
        let bg = self.params.background;
        let rest = R::one() - alpha;
        Marched {
            rgba: [
                color.x + rest * bg.x,
                color.y + rest * bg.y,
                color.z + rest * bg.z,
                alpha,
            ],
            samples,
            reads: cache.reads,
            depth,
        }
    }
}

/// What `march_pass` leaves of a ray.
struct Marched<R> {
    rgba: [R; 4],
    samples: u32,
    reads: Reads,
    depth: R,
}

/// PCG hash (Jarzynski & Olano 2020), as the shader's `pcg_hash`.
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277803737);
    (word >> 22) ^ word
}

/// An interval's weight (PREINTEGRATED): 1 where it composites, else 0.
fn weight<R: Real>(composites: bool) -> R {
    match composites {
        true => R::one(),
        false => R::zero(),
    }
}

/// GLSL's `clamp`: `min(max(x, lo), hi)`.
fn clamp<R: Real>(x: R, lo: R, hi: R) -> R {
    x.max(lo).min(hi)
}

/// GLSL's `rgba.rgb`.
fn rgb<R: Real>(rgba: &[R; 4]) -> V3<R> {
    V3::new(rgba[0], rgba[1], rgba[2])
}
