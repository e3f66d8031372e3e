//! Anisotropic voxels: the ray marcher works in world space, so a volume
//! sampled at spacing (1, 1, 2) shows the same object as one at (1, 1, 1);
//! the unit step d0 is the smallest spacing.

use crate::common;
use crate::common::bounds::ANY_DEVICE;
use crate::common::scenes::total;
use voxcast::metrics::difference;
use voxcast::transfer::TransferFunction;
use voxcast::volume::{marschner_lobb_value, Volume, Voxels};
use voxcast::{cpu, gpu, Camera, Correction, Projection, Sampling, Scene};

/// The Marschner-Lobb signal over [-1, 1]^3 on a grid of `dims` voxels with
/// `spacing` (the same world box, (dims - 1) * spacing, for every grid).
fn signal(dims: [u32; 3], spacing: [f32; 3]) -> Volume {
    let mut voxels = Vec::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let unit = |i: u32, n: u32| 2.0 * i as f64 / (n - 1) as f64 - 1.0;
                let v = marschner_lobb_value(unit(x, dims[0]), unit(y, dims[1]), unit(z, dims[2]));
                voxels.push(v as f32);
            }
        }
    }
    Volume::new(dims, spacing, Voxels::F32(voxels.into())).unwrap()
}

fn scene(volume: Volume) -> Scene {
    // The camera frames the isotropic box, so every variant is seen alike.
    let camera = Camera::orbit([40.0; 3], 30.0, 20.0, Projection::Perspective, 64, 64);
    Scene {
        volume,
        transfer: TransferFunction::preset("rings", [0.0, 1.0]).unwrap(),
        camera,
        sampling: Sampling {
            oversample: 5,
            adaptive: None,
            correction: Correction::Polyfit,
            termination: Sampling::NO_TERMINATION,
            jitter: None,
            skip_empty: false, // every segment sampled: the counts measure the steps
            interpolation: Default::default(),
            blend: Default::default(),
            depth_threshold: Sampling::DEFAULT_DEPTH_THRESHOLD,
            cutaway: Default::default(),
        },
        lighting: None,
    }
}

#[test]
fn anisotropic_spacing_is_honoured() {
    let iso = scene(signal([41, 41, 41], [1.0; 3]));
    let aniso = scene(signal([41, 41, 21], [1.0, 1.0, 2.0]));
    // The same voxels read as if they were cubes: a box half as tall.
    let squashed = scene(signal([41, 41, 21], [1.0; 3]));
    assert_eq!(aniso.volume.unit_step(), 1.0);
    assert_eq!(aniso.volume.extent(), [40.0; 3]);

    let reference = cpu::render::<f32>(&iso).unwrap();
    let honoured = cpu::render::<f32>(&aniso).unwrap();
    let ignored = cpu::render::<f32>(&squashed).unwrap();
    let near = difference(&honoured.image, &reference.image)
        .unwrap()
        .mean();
    let far = difference(&ignored.image, &reference.image).unwrap().mean();
    println!("mean |aniso - iso| {near:.2e}; with spacing ignored {far:.2e}");
    // Coarser z sampling blurs the rings a little; ignoring the spacing
    // changes the object's shape: measured 1.4e-4 against 3.7e-2 on lavapipe.
    assert!(near * 20.0 < far, "{near} vs {far}");

    // Both renderers take the world-space steps alike.
    let gpu = common::gpu();
    let on_gpu = gpu::raycast::render(&gpu, &aniso).unwrap();
    common::assert_no_validation_errors(&gpu);
    let diff = difference(&on_gpu.image, &honoured.image).unwrap();
    assert!(
        diff.max() < ANY_DEVICE.max_abs && diff.mean() < ANY_DEVICE.mean_abs,
        "{diff:?}"
    );
    assert_eq!(on_gpu.sample_counts, honoured.sample_counts);
    // The unit step is the smallest spacing whichever axis has it: the same
    // box with its fine axis along z takes as many samples per ray.
    assert_eq!(
        total(&reference.sample_counts),
        total(&honoured.sample_counts)
    );
}
