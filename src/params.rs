//! The per-frame constants of the ray caster, computed once on the host and
//! used as they are by both renderers: uploaded as the GPU's uniform buffer and
//! read by the CPU reference, so both start from the very same f32 values.

use bytemuck::{Pod, Zeroable};

use crate::adaptive::level_table_stride;
use crate::camera::Camera;
use crate::gradient_opacity::MAX_GRADIENT_POINTS;
use crate::scene::{Scene, Settings, MAX_CLIP_PLANES};
use crate::transfer::TABLE_SIZE;
use crate::volume::Grid;
use crate::Result;

/// The shader's uniform block `Params` (shaders/raycast.comp, std140: every
/// `vec3` is followed by a scalar that fills its 16-byte slot); the test
/// below checks the layout against the SPIR-V by reflection.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct RaycastParams {
    /// Ray origin (perspective) or view-plane centre (orthographic).
    pub eye: [f32; 3],
    /// d0: one voxel length, the smallest spacing.
    pub unit_step: f32,
    /// Screen x axis, scaled to the view's half width.
    pub right: [f32; 3],
    /// d0 / N.
    pub sample_step: f32,
    /// Screen y axis, scaled to the view's half height.
    pub up: [f32; 3],
    /// 1 / d0.
    pub inv_unit_step: f32,
    /// Unit view direction.
    pub forward: [f32; 3],
    /// Early-termination opacity.
    pub termination: f32,
    /// Box corner, world units (the box of voxel centres, centred on the origin).
    pub box_min: [f32; 3],
    /// Normalised value -> table coordinate: scale ...
    pub tf_scale: f32,
    /// Opposite box corner.
    pub box_max: [f32; 3],
    /// ... and offset.
    pub tf_offset: f32,
    /// 1 / spacing: world -> voxel coordinates.
    pub inv_spacing: [f32; 3],
    /// Table length - 1.
    pub tf_last: f32,
    /// Background colour.
    pub background: [f32; 3],
    /// std140 padding.
    pub depth_threshold: f32,
    /// Volume size in voxels.
    pub dims: [i32; 3],
    /// log2 of the empty-space bricks' size in cells (with skipping; set by
    /// `BrickRanges::describe`, 0 otherwise).
    pub brick_shift: i32,
    /// Image size in pixels.
    pub image_size: [u32; 2],
    /// 2 / image size.
    pub pixel_scale: [f32; 2],
    /// Empty-space bricks along x, y, z (with skipping; set by
    /// `BrickRanges::describe`, 0 otherwise).
    pub brick_dims: [i32; 3],
    /// The jitter seed (scenes with jitter).
    pub jitter_seed: u32,
    /// Lighting: ambient, diffuse, specular coefficients and the shininess
    /// exponent (scenes with lighting; zero otherwise).
    pub shading: [f32; 4],
    /// 1 / forward per axis (infinite where forward's is 0), computed here
    /// once: orthographic rays share it, so every device's slab test
    /// multiplies by the same reciprocal instead of dividing by its own.
    pub inv_forward: [f32; 3],
    /// Adaptive sampling: the entries between the bound table's rows of
    /// successive levels (`crate::adaptive::level_table_stride`; 0: one
    /// table for every level, and without adaptive sampling).
    pub level_table_stride: i32,
    /// BRICKED: the voxel of the volume image's first texel (a brick holds
    /// part of the volume; 0 for a whole volume).
    pub volume_origin: [i32; 3],
    /// std140 padding.
    pub pad2: i32,
    /// Voxels along x, y, z of the bound volume image (`dims` for a whole
    /// volume).
    pub volume_size: [i32; 3],
    /// std140 padding.
    pub pad3: i32,
    /// BRICKED: the first cell per axis whose segments the pass composites
    /// (src/partition.rs: a segment belongs to the cell of its unit sample).
    pub owned_lo: [i32; 3],
    /// std140 padding.
    pub pad4: i32,
    /// BRICKED: one past the last such cell per axis.
    pub owned_hi: [i32; 3],
    /// std140 padding.
    pub pad5: i32,
    /// CLIP: the crop box's first and last kept voxel coordinates per axis
    /// (the whole volume without a crop), and the planes in use.
    pub crop_lo: [f32; 3],
    pub plane_count: u32,
    pub crop_hi: [f32; 3],
    pub pad6: f32,
    /// CLIP: the planes (nx, ny, nz, d), world units, keeping n.x + d >= 0.
    pub clip_planes: [[f32; 4]; MAX_CLIP_PLANES],
    /// GRADIENT_OPACITY: the points in use, and the factor from the shader's
    /// gradient (central differences times inv_spacing, normalised values)
    /// to a magnitude in raw values per world unit: normalisation / 2.
    pub gradient_point_count: u32,
    pub gradient_scale: f32,
    /// std140 padding.
    pub pad7: f32,
    /// std140 padding.
    pub pad8: f32,
    /// GRADIENT_OPACITY: (magnitude, factor, 0, 0) per point.
    pub gradient_points: [[f32; 4]; MAX_GRADIENT_POINTS],
}

impl RaycastParams {
    /// The constants for a scene (validated here).
    pub fn new(scene: &Scene) -> Result<Self> {
        Self::with_grid(&scene.settings(), scene.volume.grid())
    }

    /// The constants for `scene`'s camera, transfer function and sampling
    /// over a volume of shape `volume` (a bricked render's whole volume).
    pub fn with_grid(scene: &Settings, volume: Grid) -> Result<Self> {
        scene.validate()?;
        let cutaway = &scene.sampling.cutaway;
        cutaway.validate(volume.dims)?;
        let whole = volume.dims.map(|d| [0.0, (d - 1) as f32]);
        let crop = cutaway.crop.unwrap_or([whole[0], whole[1], whole[2]]);
        let camera = &scene.camera;
        let extent = volume.extent();
        let spacing = volume.spacing;
        let unit_step = volume.unit_step();
        let norm = volume.voxel_type.normalisation() as f64;
        let [lo, hi] = scene.transfer.window;
        let mut params = RaycastParams {
            eye: [0.0; 3], // `aim` sets the camera's fields
            unit_step,
            right: [0.0; 3],
            sample_step: unit_step / scene.sampling.oversample as f32,
            up: [0.0; 3],
            inv_unit_step: 1.0 / unit_step,
            forward: [0.0; 3],
            termination: scene.sampling.termination,
            box_min: extent.map(|e| -0.5 * e),
            tf_scale: (norm / (hi - lo)) as f32,
            box_max: extent.map(|e| 0.5 * e),
            tf_offset: (-lo / (hi - lo)) as f32,
            inv_spacing: spacing.map(|s| 1.0 / s),
            tf_last: (TABLE_SIZE - 1) as f32,
            background: [0.0; 3],
            depth_threshold: scene.sampling.depth_threshold,
            dims: volume.dims.map(|d| d as i32),
            brick_shift: 0,
            image_size: [0; 2],
            pixel_scale: [0.0; 2],
            brick_dims: [0; 3],
            jitter_seed: scene.sampling.jitter.unwrap_or(0),
            shading: scene.lighting.map_or([0.0; 4], |l| {
                [l.ambient, l.diffuse, l.specular, l.shininess]
            }),
            inv_forward: [0.0; 3],
            level_table_stride: match scene.sampling.adaptive {
                Some(_) => level_table_stride(scene.sampling.correction.is_baked()),
                None => 0,
            },
            volume_origin: [0; 3],
            pad2: 0,
            volume_size: volume.dims.map(|d| d as i32),
            pad3: 0,
            owned_lo: [0; 3],
            pad4: 0,
            owned_hi: volume.dims.map(|d| d as i32 - 1),
            pad5: 0,
            crop_lo: crop.map(|c| c[0]),
            plane_count: cutaway.plane_count as u32,
            crop_hi: crop.map(|c| c[1]),
            pad6: 0.0,
            clip_planes: cutaway.planes,
            gradient_point_count: 0,
            gradient_scale: volume.voxel_type.normalisation() / 2.0,
            pad7: 0.0,
            pad8: 0.0,
            gradient_points: [[0.0; 4]; MAX_GRADIENT_POINTS],
        };
        if let Some(g) = &scene.transfer.gradient_opacity {
            params.gradient_point_count = g.points().len() as u32;
            for (to, &[m, f]) in params.gradient_points.iter_mut().zip(g.points()) {
                *to = [m, f, 0.0, 0.0];
            }
        }
        params.aim(camera);
        Ok(params)
    }

    /// Writes `camera`'s fields: its basis, film size and background (the
    /// rest, volume, transfer function and sampling, stay).
    pub fn aim(&mut self, camera: &Camera) {
        let basis = camera.basis();
        self.eye = basis.eye.into();
        self.right = basis.right.into();
        self.up = basis.up.into();
        self.forward = basis.forward.into();
        self.inv_forward = basis.forward.recip().into();
        self.background = camera.background;
        self.image_size = [camera.width, camera.height];
        self.pixel_scale = [2.0 / camera.width as f32, 2.0 / camera.height as f32];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    /// The offset of a field of `RaycastParams` by its name in the shader.
    fn rust_offset(name: &str) -> usize {
        match name {
            "eye" => offset_of!(RaycastParams, eye),
            "unit_step" => offset_of!(RaycastParams, unit_step),
            "right" => offset_of!(RaycastParams, right),
            "sample_step" => offset_of!(RaycastParams, sample_step),
            "up" => offset_of!(RaycastParams, up),
            "inv_unit_step" => offset_of!(RaycastParams, inv_unit_step),
            "forward" => offset_of!(RaycastParams, forward),
            "termination" => offset_of!(RaycastParams, termination),
            "box_min" => offset_of!(RaycastParams, box_min),
            "tf_scale" => offset_of!(RaycastParams, tf_scale),
            "box_max" => offset_of!(RaycastParams, box_max),
            "tf_offset" => offset_of!(RaycastParams, tf_offset),
            "inv_spacing" => offset_of!(RaycastParams, inv_spacing),
            "tf_last" => offset_of!(RaycastParams, tf_last),
            "background" => offset_of!(RaycastParams, background),
            "depth_threshold" => offset_of!(RaycastParams, depth_threshold),
            "dims" => offset_of!(RaycastParams, dims),
            "brick_shift" => offset_of!(RaycastParams, brick_shift),
            "image_size" => offset_of!(RaycastParams, image_size),
            "pixel_scale" => offset_of!(RaycastParams, pixel_scale),
            "brick_dims" => offset_of!(RaycastParams, brick_dims),
            "jitter_seed" => offset_of!(RaycastParams, jitter_seed),
            "shading" => offset_of!(RaycastParams, shading),
            "inv_forward" => offset_of!(RaycastParams, inv_forward),
            "level_table_stride" => offset_of!(RaycastParams, level_table_stride),
            "volume_origin" => offset_of!(RaycastParams, volume_origin),
            "pad2" => offset_of!(RaycastParams, pad2),
            "volume_size" => offset_of!(RaycastParams, volume_size),
            "pad3" => offset_of!(RaycastParams, pad3),
            "owned_lo" => offset_of!(RaycastParams, owned_lo),
            "pad4" => offset_of!(RaycastParams, pad4),
            "owned_hi" => offset_of!(RaycastParams, owned_hi),
            "pad5" => offset_of!(RaycastParams, pad5),
            "crop_lo" => offset_of!(RaycastParams, crop_lo),
            "plane_count" => offset_of!(RaycastParams, plane_count),
            "crop_hi" => offset_of!(RaycastParams, crop_hi),
            "pad6" => offset_of!(RaycastParams, pad6),
            "clip_planes" => offset_of!(RaycastParams, clip_planes),
            "gradient_point_count" => offset_of!(RaycastParams, gradient_point_count),
            "gradient_scale" => offset_of!(RaycastParams, gradient_scale),
            "pad7" => offset_of!(RaycastParams, pad7),
            "pad8" => offset_of!(RaycastParams, pad8),
            "gradient_points" => offset_of!(RaycastParams, gradient_points),
            other => panic!("the shader's Params has a member `{other}` that RaycastParams lacks"),
        }
    }

    /// The struct's layout equals the shader's, as naga reads it from the SPIR-V.
    #[test]
    fn layout_matches_the_shader() {
        let (members, size) = crate::shader::tests::params_layout();
        assert_eq!(size_of::<RaycastParams>(), size as usize);
        // 43 fields on the Rust side: the shader must name every one of them.
        assert_eq!(members.len(), 43);
        for (name, offset) in &members {
            assert_eq!(rust_offset(name), *offset as usize, "member {name}");
        }
    }
}
