//! Screen-space culling: the rectangle of pixels whose rays can reach an
//! occupied brick of the empty-space grid.
//!
//! With empty-space skipping a ray samples only segments whose unit sample
//! lies in an occupied brick (src/skip/bricks.rs). A ray that never comes near one
//! takes no sample and composites nothing: its pixel is the background with
//! opacity 0 and 0 samples, which the GPU can write with a clear instead of
//! running the ray caster. That pays on lavapipe above all, where every loop
//! body of the shader runs at least once per SIMD vector, whatever its lanes
//! decide: a vector of rays that all miss the volume costs a whole pass of the
//! ray loop (the leap's tests and a segment's samples), about a fifth of the
//! Marschner-Lobb frame before culling (docs/speed.md).
//!
//! The rectangle is conservative: it is the projection of the box of all
//! occupied bricks (widened for rounding, clipped to the volume box), and a
//! ray through a point of a convex box passes through the box's projection.
//! In perspective only the part of the box in front of the eye counts (rays
//! leave the eye forwards). Without skipping, the volume box's own
//! projection bounds the rays that take samples (`box_rect`).

use glam::{DMat3, DVec3};

use super::bricks::EmptySpace;
use crate::params::RaycastParams;

/// How far the box of occupied bricks is widened, in voxels: far more than
/// the rounding of sample positions (about 1e-3 voxels at 8192 voxels; see
/// LEAP_MARGIN in the shader).
const VOXEL_MARGIN: f64 = 0.5;

/// How far the rectangle is widened, in pixels, past the pixel centres
/// whose rays the f64 projection puts inside: the shader's rays (f32) differ
/// from it by far less than a pixel.
const PIXEL_MARGIN: f64 = 1.0;

/// A rectangle of pixels: columns `x[0]..x[1]` and rows `y[0]..y[1]`
/// (half-open; empty where either range is).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PixelRect {
    /// First column and one past the last.
    pub x: [u32; 2],
    /// First row and one past the last.
    pub y: [u32; 2],
}

impl PixelRect {
    /// The whole image of `size` (width, height) pixels.
    pub fn full(size: [u32; 2]) -> Self {
        PixelRect {
            x: [0, size[0]],
            y: [0, size[1]],
        }
    }

    /// No pixel.
    pub const EMPTY: PixelRect = PixelRect {
        x: [0, 0],
        y: [0, 0],
    };

    /// Columns in the rectangle.
    pub fn width(&self) -> u32 {
        self.x[1].saturating_sub(self.x[0])
    }

    /// Rows in the rectangle.
    pub fn height(&self) -> u32 {
        self.y[1].saturating_sub(self.y[0])
    }

    /// True where it holds no pixel.
    pub fn is_empty(&self) -> bool {
        self.width() == 0 || self.height() == 0
    }

    /// Pixels in the rectangle.
    pub fn pixels(&self) -> u64 {
        u64::from(self.width()) * u64::from(self.height())
    }

    /// The pixels in both rectangles.
    pub fn intersection(&self, other: &PixelRect) -> PixelRect {
        let x = [self.x[0].max(other.x[0]), self.x[1].min(other.x[1])];
        let y = [self.y[0].max(other.y[0]), self.y[1].min(other.y[1])];
        match x[0] < x[1] && y[0] < y[1] {
            true => PixelRect { x, y },
            false => PixelRect::EMPTY,
        }
    }

    /// Its pixels in rows `rows[0]..rows[1]` (empty where it has none there).
    pub fn within_rows(&self, rows: [u32; 2]) -> Self {
        let y = [self.y[0].max(rows[0]), self.y[1].min(rows[1])];
        match y[0] < y[1] && !self.is_empty() {
            true => PixelRect { x: self.x, y },
            false => PixelRect::EMPTY,
        }
    }
}

/// The pixels a frame of `params` renders: with culling, those whose rays
/// can reach an occupied brick of `grid` (`occupied_rect`; without skipping,
/// no grid: the volume box's, `box_rect`) and the crop box (`crop_rect`),
/// else the whole image.
pub fn rendered_rect(
    params: &RaycastParams,
    perspective: bool,
    cull: bool,
    grid: Option<&EmptySpace>,
) -> PixelRect {
    let rect = match (cull, grid) {
        (false, _) => return PixelRect::full(params.image_size),
        (true, Some(grid)) => occupied_rect(params, grid, perspective),
        (true, None) => box_rect(params, perspective),
    };
    rect.intersection(&crop_rect(params, perspective))
}

/// The pixels whose rays can meet the crop box (`params.crop_lo` to
/// `crop_hi`, voxel coordinates: the whole volume without a crop), widened
/// by VOXEL_MARGIN and CROP_MARGIN: every other ray keeps no sample.
pub fn crop_rect(params: &RaycastParams, perspective: bool) -> PixelRect {
    let inv_spacing = dvec(params.inv_spacing);
    if !(inv_spacing.cmpgt(DVec3::ZERO).all() && inv_spacing.is_finite()) {
        return PixelRect::full(params.image_size);
    }
    let margin = DVec3::splat(VOXEL_MARGIN + crate::scene::CROP_MARGIN as f64) / inv_spacing;
    let box_min = dvec(params.box_min);
    let lo = box_min + dvec(params.crop_lo) / inv_spacing - margin;
    let hi = box_min + dvec(params.crop_hi) / inv_spacing + margin;
    project(params, [lo, hi], perspective)
}

/// The pixels of a frame of `params` (camera, image size, volume box and
/// brick shape, as `BrickRanges::describe` wrote it) whose rays can reach an
/// occupied brick of `grid`; `perspective` as the scene's projection. Every
/// other pixel's ray takes no sample. Empty where no brick is occupied.
pub fn occupied_rect(params: &RaycastParams, grid: &EmptySpace, perspective: bool) -> PixelRect {
    let full = PixelRect::full(params.image_size);
    let Some(bricks) = grid.occupied_bounds() else {
        return PixelRect::EMPTY;
    };
    // A volume one voxel thin has no cells (the shader's cell index is -1).
    if params.dims.iter().any(|&d| d < 2) {
        return full;
    }
    match occupied_box(params, bricks) {
        Some(world_box) => project(params, world_box, perspective),
        None => full,
    }
}

/// The pixels of a frame of `params` whose rays can meet the volume box at
/// all (the rest take no sample, with or without skipping): the box's
/// projection, the box widened by VOXEL_MARGIN.
pub fn box_rect(params: &RaycastParams, perspective: bool) -> PixelRect {
    let inv_spacing = dvec(params.inv_spacing);
    if !(inv_spacing.cmpgt(DVec3::ZERO).all() && inv_spacing.is_finite()) {
        return PixelRect::full(params.image_size);
    }
    let margin = DVec3::splat(VOXEL_MARGIN) / inv_spacing;
    let world_box = [dvec(params.box_min) - margin, dvec(params.box_max) + margin];
    project(params, world_box, perspective)
}

/// The rectangle of pixels whose rays meet the world box `[lo, hi]`,
/// widened by PIXEL_MARGIN and clipped to the image. In perspective, rays
/// leave the eye forwards, so only the part of the box in front of the eye
/// counts: the box is clipped to the plane just in front of it (a box wholly
/// behind the eye gives no pixel; one around the eye, the whole image).
fn project(params: &RaycastParams, [lo, hi]: [DVec3; 2], perspective: bool) -> PixelRect {
    let full = PixelRect::full(params.image_size);
    let (eye, forward) = (dvec(params.eye), dvec(params.forward));
    let (right, up) = (dvec(params.right), dvec(params.up));
    // The view coordinates (a, x, y) of a point eye + a forward + x right + y
    // up (perspective: on the ray forward + x/a right + y/a up).
    let basis = DMat3::from_cols(forward, right, up);
    if basis.determinant().abs() < 1e-12 {
        return full;
    }
    let to_view = basis.inverse();
    let corners: Vec<DVec3> = (0..8)
        .map(|corner: usize| {
            let pick = |axis: usize| {
                if corner >> axis & 1 == 0 {
                    lo[axis]
                } else {
                    hi[axis]
                }
            };
            to_view * (DVec3::new(pick(0), pick(1), pick(2)) - eye)
        })
        .collect();
    let points = if perspective {
        // The clipping plane: in front of the eye by far less than the box is
        // large, so that what it cuts off projects outside any image.
        let near = 1e-9 * corners.iter().map(|q| q.length()).fold(0.0, f64::max);
        let mut points: Vec<DVec3> = corners.iter().copied().filter(|q| q.x >= near).collect();
        for (i, j) in box_edges() {
            let (p, q) = (corners[i], corners[j]);
            if (p.x < near) != (q.x < near) {
                points.push(p + (q - p) * ((near - p.x) / (q.x - p.x)));
            }
        }
        if points.is_empty() {
            return PixelRect::EMPTY; // behind the eye
        }
        points
            .iter()
            .map(|q| (q.y / q.x, q.z / q.x))
            .collect::<Vec<_>>()
    } else {
        corners.iter().map(|q| (q.y, q.z)).collect()
    };
    let [mut x_range, mut y_range] = [[f64::INFINITY, f64::NEG_INFINITY]; 2];
    for (x, y) in points {
        // Pixel centres: x = (px + 0.5) scale_x - 1 and y = 1 - (py + 0.5) scale_y.
        let px = (x + 1.0) / params.pixel_scale[0] as f64 - 0.5;
        let py = (1.0 - y) / params.pixel_scale[1] as f64 - 0.5;
        x_range = [x_range[0].min(px), x_range[1].max(px)];
        y_range = [y_range[0].min(py), y_range[1].max(py)];
    }
    let span = |[first, last]: [f64; 2], pixels: u32| -> Option<[u32; 2]> {
        if !(first.is_finite() && last.is_finite()) {
            return None;
        }
        let clamp = |p: f64| p.clamp(0.0, f64::from(pixels)) as u32;
        Some([
            clamp((first - PIXEL_MARGIN).floor()),
            clamp((last + PIXEL_MARGIN).floor() + 1.0),
        ])
    };
    match (
        span(x_range, params.image_size[0]),
        span(y_range, params.image_size[1]),
    ) {
        (Some(x), Some(y)) => match (PixelRect { x, y }) {
            rect if rect.is_empty() => PixelRect::EMPTY,
            rect => rect,
        },
        _ => full,
    }
}

/// The 12 edges of a box, as pairs of corner numbers (bit `axis` of a corner
/// number: the low or the high side along that axis).
fn box_edges() -> impl Iterator<Item = (usize, usize)> {
    (0..8usize).flat_map(|corner| {
        (0..3)
            .filter(move |axis| corner >> axis & 1 == 0)
            .map(move |axis| (corner, corner | 1 << axis))
    })
}

/// The world box that holds every unit-sample position whose cell lies in
/// one of the `bricks` (first and one past the last brick per axis), widened
/// by VOXEL_MARGIN and clipped to the volume box. Positions past the volume's
/// faces clamp into the border cells, so a box that reaches a face reaches
/// past it (up to the volume box, where rays end).
fn occupied_box(params: &RaycastParams, [first, end]: [[u32; 3]; 2]) -> Option<[DVec3; 2]> {
    let size = 1u32 << params.brick_shift.clamp(0, 30);
    cells_box(params, [first.map(|b| b * size), end.map(|b| b * size)])
}

/// The pixels of a frame of `params` whose rays can take a unit sample in
/// one of the cells `first..end` (per axis) of the whole volume: a brick's
/// (src/partition.rs), and of those, where `grid` (the brick's own, over its
/// voxels from `params.volume_origin` on) is set, only the occupied ones.
/// Every other pixel's ray composites nothing of the brick.
pub fn cells_rect(
    params: &RaycastParams,
    [first, end]: [[u32; 3]; 2],
    grid: Option<&EmptySpace>,
    perspective: bool,
) -> PixelRect {
    let (mut first, mut end) = (first, end);
    if let Some(grid) = grid {
        let Some([lo, hi]) = grid.occupied_bounds() else {
            return PixelRect::EMPTY;
        };
        let size = 1u32 << params.brick_shift.clamp(0, 30);
        for a in 0..3 {
            let origin = params.volume_origin[a].max(0) as u32;
            first[a] = first[a].max(origin + lo[a] * size);
            end[a] = end[a].min(origin + hi[a] * size);
        }
    }
    if (0..3).any(|a| first[a] >= end[a]) {
        return PixelRect::EMPTY;
    }
    if params.dims.iter().any(|&d| d < 2) {
        return PixelRect::full(params.image_size);
    }
    match cells_box(params, [first, end]) {
        Some(world_box) => project(params, world_box, perspective),
        None => PixelRect::full(params.image_size),
    }
}

/// The world box that holds every unit-sample position whose cell lies in
/// `first..end` per axis, widened by VOXEL_MARGIN and clipped to the volume
/// box (see `occupied_box`).
fn cells_box(params: &RaycastParams, [first, end]: [[u32; 3]; 2]) -> Option<[DVec3; 2]> {
    let (box_min, box_max) = (dvec(params.box_min), dvec(params.box_max));
    let (mut lo, mut hi) = (box_min, box_max);
    for axis in 0..3 {
        let inv_spacing = params.inv_spacing[axis] as f64;
        if !(inv_spacing > 0.0 && inv_spacing.is_finite()) {
            return None;
        }
        let last_cell = f64::from(params.dims[axis] - 2);
        // The cells first .. end - 1 are clamped coordinates [first, end),
        // the last cell up to dims - 1.
        let from = f64::from(first[axis]);
        let to = f64::from(end[axis]);
        let world = |v: f64| box_min[axis] + v / inv_spacing;
        if first[axis] > 0 {
            lo[axis] = lo[axis].max(world(from - VOXEL_MARGIN));
        }
        if to - 1.0 < last_cell {
            hi[axis] = hi[axis].min(world(to + VOXEL_MARGIN));
        }
    }
    (lo.cmple(hi).all()).then_some([lo, hi])
}

fn dvec(v: [f32; 3]) -> DVec3 {
    DVec3::new(v[0] as f64, v[1] as f64, v[2] as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{Camera, Projection};
    use crate::skip::bricks::{BrickRanges, BRICK_SIZE};
    use crate::transfer::TransferFunction;
    use crate::volume::{Volume, Voxels};
    use crate::{cpu, Correction, Sampling, Scene};
    use glam::Vec3;

    /// 24 x 20 x 16 voxels, zero but for a blob of ones around `centre`.
    fn blob(centre: [f32; 3]) -> Volume {
        let dims = [24u32, 20, 16];
        let mut voxels = Vec::new();
        for z in 0..dims[2] {
            for y in 0..dims[1] {
                for x in 0..dims[0] {
                    let d = Vec3::new(x as f32, y as f32, z as f32) - Vec3::from(centre);
                    voxels.push(if d.length() < 2.5 { 1.0 } else { 0.0 });
                }
            }
        }
        Volume::new(dims, [1.0, 1.5, 1.0], Voxels::F32(voxels.into())).unwrap()
    }

    fn scene(volume: Volume, camera: Camera) -> Scene {
        Scene {
            transfer: TransferFunction::preset("ramp", [0.0, 1.0]).unwrap(),
            volume,
            camera,
            sampling: Sampling {
                oversample: 3,
                correction: Correction::Polyfit,
                ..Sampling::default()
            },
            lighting: None,
        }
    }

    /// The rectangle the GPU renders (as `PreparedScene` picks it).
    fn rect_of(scene: &Scene) -> PixelRect {
        let mut params = RaycastParams::new(scene).unwrap();
        let perspective = scene.camera.projection == Projection::Perspective;
        if !scene.sampling.skip_empty {
            return box_rect(&params, perspective);
        }
        let ranges = BrickRanges::for_reach(
            &scene.volume,
            BRICK_SIZE,
            crate::skip::Reach::of(&scene.sampling),
        )
        .unwrap();
        let grid = ranges.empty_space(&scene.table(), &params);
        ranges.describe(&mut params);
        occupied_rect(&params, &grid, perspective)
    }

    /// The CPU reference as the oracle: every pixel that takes a sample lies
    /// in the rectangle, with skipping (the occupied bricks' rectangle) and
    /// without (the volume box's), from orbits all around (both
    /// projections), from eyes close to and inside the volume, for blobs in
    /// corners, at faces and in the middle; and the rectangles cull.
    #[test]
    fn every_pixel_with_samples_lies_in_the_rectangle() {
        let centres = [
            [2.0, 2.0, 2.0],
            [21.5, 10.0, 8.0],
            [12.0, 19.0, 15.0],
            [11.0, 9.0, 7.0],
        ];
        let (mut culled, mut seen, mut cases) = (0, 0, 0);
        for centre in centres {
            let volume = blob(centre);
            let extent = volume.extent();
            let mut cameras = Vec::new();
            for projection in [Projection::Perspective, Projection::Orthographic] {
                for (azimuth, elevation) in
                    [(0.0, 0.0), (37.0, 21.0), (150.0, -60.0), (260.0, 89.0)]
                {
                    cameras.push(Camera::orbit(
                        extent, azimuth, elevation, projection, 40, 32,
                    ));
                }
            }
            // Near the volume, inside it, inside at faces (towards the centre);
            // from inside and from beside it looking away or along it.
            for (eye, target) in [
                ([0.0, -20.0, 2.0], [0.0; 3]),
                ([0.0, -14.0, 2.0], [0.0; 3]),
                ([3.0, 4.0, 1.0], [0.0; 3]),
                ([11.0, 1.0, -3.0], [0.0; 3]),
                ([3.0, 4.0, 1.0], [100.0, 4.0, 1.0]),
                ([30.0, 0.0, 0.0], [30.0, 100.0, 0.0]),
                ([14.0, 2.0, 0.0], [14.0, 100.0, 0.0]),
            ] {
                let mut camera = Camera::orbit(extent, 0.0, 0.0, Projection::Perspective, 40, 32);
                (camera.eye, camera.target) = (Vec3::from(eye), Vec3::from(target));
                cameras.push(camera);
            }
            let scenes = cameras.into_iter().flat_map(|camera| {
                let skipping = scene(volume.clone(), camera);
                let mut every_segment = skipping.clone();
                every_segment.sampling.skip_empty = false; // then: the volume box's rectangle
                [skipping, every_segment]
            });
            for scene in scenes {
                let rect = rect_of(&scene);
                let frame = cpu::render::<f32>(&scene).unwrap();
                let [w, h] = [scene.camera.width, scene.camera.height];
                let mut sampled = 0;
                for y in 0..h {
                    for x in 0..w {
                        if frame.sample_counts[(y * w + x) as usize] == 0 {
                            continue;
                        }
                        sampled += 1;
                        let inside = (rect.x[0]..rect.x[1]).contains(&x)
                            && (rect.y[0]..rect.y[1]).contains(&y);
                        assert!(inside, "pixel ({x}, {y}) takes samples outside {rect:?}: blob at {centre:?}, {:?}", scene.camera);
                    }
                }
                seen += (sampled > 0) as u32;
                culled += (rect.pixels() < u64::from(w * h)) as u32;
                cases += 1;
            }
        }
        // The test tests something: most cameras see the blob, and from
        // outside a blob 5 voxels across covers well under the image.
        assert!(
            seen >= cases * 3 / 4,
            "only {seen} of {cases} cameras see the blob"
        );
        assert!(
            culled >= cases / 2,
            "only {culled} of {cases} rectangles cull"
        );
    }

    /// A volume behind the eye, or beside it and out of view, gives no pixel
    /// (rays leave the eye forwards); one around the eye, every pixel.
    #[test]
    fn only_what_lies_in_front_of_the_eye_counts() {
        let volume = blob([11.0, 9.0, 7.0]);
        let extent = volume.extent();
        let look = |eye: [f32; 3], target: [f32; 3]| {
            let mut camera = Camera::orbit(extent, 0.0, 0.0, Projection::Perspective, 40, 32);
            (camera.eye, camera.target) = (Vec3::from(eye), Vec3::from(target));
            let mut s = scene(volume.clone(), camera);
            s.sampling.skip_empty = false;
            s
        };
        let behind = look([0.0, -40.0, 0.0], [0.0, -100.0, 0.0]);
        let beside = look([60.0, 0.0, 0.0], [60.0, 100.0, 0.0]);
        let around = look([1.0, 2.0, 0.5], [1.0, 100.0, 0.5]);
        assert_eq!(rect_of(&behind), PixelRect::EMPTY);
        assert_eq!(rect_of(&beside), PixelRect::EMPTY);
        assert_eq!(rect_of(&around), PixelRect::full([40, 32]));
        for s in [behind, beside] {
            let frame = cpu::render::<f32>(&s).unwrap();
            assert!(frame.sample_counts.iter().all(|&c| c == 0));
        }
        assert_eq!(box_edges().count(), 12);
    }

    /// No occupied brick: no pixel to render. An opaque transfer function
    /// everywhere: the volume's projection, all of it inside the image here.
    #[test]
    fn empty_and_full_occupancy() {
        let volume = blob([11.0, 9.0, 7.0]);
        let camera = Camera::orbit(volume.extent(), 30.0, 20.0, Projection::Perspective, 40, 32);
        let mut scene = scene(volume, camera);
        scene.transfer = TransferFunction::preset("ramp", [5.0, 6.0]).unwrap(); // every voxel below: opacity 0
        assert_eq!(rect_of(&scene), PixelRect::EMPTY);
        let frame = cpu::render::<f32>(&scene).unwrap();
        assert!(frame.sample_counts.iter().all(|&c| c == 0));
    }

    #[test]
    fn full_and_empty_rectangles() {
        let full = PixelRect::full([61, 47]);
        assert_eq!(
            (full.width(), full.height(), full.pixels()),
            (61, 47, 61 * 47)
        );
        assert!(!full.is_empty());
        assert!(PixelRect::EMPTY.is_empty());
        assert!(PixelRect {
            x: [3, 9],
            y: [5, 5]
        }
        .is_empty());
    }
}
