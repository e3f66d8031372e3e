//! The references the study measures against, all on the CPU in f64.

use rayon::prelude::*;

use crate::correction::{composite, pow_correct, Correction};
use crate::cpu::real::V3;
use crate::cpu::{self, Bound};
use crate::image::Image;
use crate::scene::{Sampling, Scene};
use crate::volume::marschner_lobb_value;
use crate::Result;

/// The unit-sampling image: N = 1, no correction (what the paper's correction
/// preserves), with the scene's early termination.
pub fn unit_reference(scene: &Scene) -> Result<Image> {
    let mut s = scene.clone();
    s.sampling.oversample = 1;
    s.sampling.adaptive = None;
    s.sampling.correction = Correction::None;
    Ok(cpu::render::<f64>(&s)?.image)
}

/// The converged reference: N samples per voxel length with the exact
/// exponential (pow) correction, in f64, without early termination.
pub fn converged_reference(scene: &Scene, oversample: u32) -> Result<Image> {
    Ok(cpu::render::<f64>(&exponential(scene, oversample))?.image)
}

/// The scene sampled N times per voxel length with the exact exponential
/// (pow) correction and no early termination: how every reference composites.
fn exponential(scene: &Scene, oversample: u32) -> Scene {
    let mut s = scene.clone();
    s.sampling = Sampling {
        oversample,
        adaptive: None,
        correction: Correction::Pow,
        termination: Sampling::NO_TERMINATION,
        ..s.sampling
    };
    s
}

/// The Marschner-Lobb signal itself integrated along each ray: the continuous
/// function (no grid, no trilinear reconstruction) classified by the
/// continuous transfer function (no table), sampled `oversample` times per
/// voxel length with the exact exponential correction, in f64. The scene's
/// volume must be the built-in signal (its box spans [-1, 1]^3).
pub fn analytic_marschner_lobb(scene: &Scene, oversample: u32) -> Result<Image> {
    let bound = Bound::<f64>::new(&exponential(scene, oversample))?;
    let caster = bound.raycaster();
    let [width, height] = bound.size();
    let half = caster.params.box_max; // the box is centred: [-half, half] is [-1, 1]^3
    let step = caster.params.sample_step;
    let n = oversample as usize;
    let inv_n = 1.0 / n as f64;
    let [lo, hi] = scene.transfer.window;
    // The window is in raw units; the signal in [0, 1] reads as rho * scale there.
    let scale = scene.volume.voxel_type().normalisation() as f64;
    let background = caster.params.background;
    let pixels = (0..width * height)
        .into_par_iter()
        .map(|i| {
            let pixel = [i % width, i / width];
            let ray = caster.camera_ray(pixel);
            let mut color = V3::new(0.0, 0.0, 0.0);
            let mut alpha = 0.0f64;
            if let Some(layout) = caster.segment_layout(&ray, pixel) {
                let samples = (layout.segments - 1) * n + layout.last_count;
                for j in 0..samples {
                    let p = ray.origin + ray.dir * (layout.t_enter + j as f64 * step);
                    let rho = marschner_lobb_value(p.x / half.x, p.y / half.y, p.z / half.z);
                    let x = ((rho * scale - lo) / (hi - lo)).clamp(0.0, 1.0);
                    let rgba = scene.transfer.evaluate(x as f32).map(f64::from);
                    let a = pow_correct(rgba[3], inv_n);
                    composite(
                        &mut color,
                        &mut alpha,
                        V3::new(rgba[0], rgba[1], rgba[2]),
                        a,
                    );
                }
            }
            let rest = 1.0 - alpha;
            [
                (color.x + rest * background.x) as f32,
                (color.y + rest * background.y) as f32,
                (color.z + rest * background.z) as f32,
                alpha as f32,
            ]
        })
        .collect();
    Ok(Image {
        width,
        height,
        pixels,
    })
}
