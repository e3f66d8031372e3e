//! The CPU reference renderer: the shader's algorithm in Rust, one pixel per
//! rayon task, in f32 (to compare with the GPU) or f64 (for references).

pub mod raycast;
pub mod real;

use rayon::prelude::*;

use crate::camera::Projection;
use crate::image::Image;
use crate::params::RaycastParams;
use crate::scene::Scene;
use crate::Result;
use raycast::{Params, Raycaster, Spec};
use real::Real;

/// A CPU frame: the image and the samples each pixel took.
#[derive(Debug, Clone)]
pub struct CpuFrame {
    /// The image.
    pub image: Image,
    /// Samples per pixel, row-major.
    pub sample_counts: Vec<u32>,
}

/// Renders a scene on the CPU in precision R.
pub fn render<R: Real>(scene: &Scene) -> Result<CpuFrame> {
    let constants = RaycastParams::new(scene)?;
    let voxels = scene.volume.voxels();
    let volume: Vec<R> = (0..voxels.len())
        .map(|i| R::of(voxels.normalised(i)))
        .collect();
    let table: Vec<[R; 4]> = scene.table().iter().map(|e| e.map(R::of)).collect();
    let caster = Raycaster {
        params: Params::of(&constants),
        spec: Spec {
            oversample: scene.sampling.oversample as usize,
            correction: scene.sampling.correction,
            perspective: scene.camera.projection == Projection::Perspective,
        },
        volume: &volume,
        table: &table,
    };
    let (width, height) = (scene.camera.width, scene.camera.height);
    let results: Vec<([f32; 4], u32)> = (0..width * height)
        .into_par_iter()
        .map(|i| {
            let ray = caster.camera_ray([i % width, i / width]);
            let (rgba, samples) = caster.march(&ray);
            (rgba.map(R::as_f32), samples)
        })
        .collect();
    let (pixels, sample_counts) = results.into_iter().unzip();
    Ok(CpuFrame {
        image: Image {
            width,
            height,
            pixels,
        },
        sample_counts,
    })
}
