//! Scenes at the numerical extremes: opacity 0 and 1, a checkerboard of
//! both, opacities a hair above 0 and below 1, rays along the box's faces
//! and grazing its silhouette, odd image sizes, N up to MAX_OVERSAMPLE.

use crate::correction::{Correction, MAX_OVERSAMPLE};
use crate::transfer::{ControlPoint, TransferFunction};
use crate::volume::{marschner_lobb, Volume, Voxels};
use crate::{Camera, Projection, Sampling, Scene};

/// One colour at one opacity for every value.
pub fn constant_tf(opacity: f32) -> TransferFunction {
    let point = ControlPoint {
        x: 0.0,
        rgba: [0.9, 0.5, 0.2, opacity],
    };
    TransferFunction::new(vec![point], [0.0, 1.0]).expect("one control point is valid")
}

/// Values 0 to transparent blue, 1 to opaque red.
pub fn blue_to_opaque_red() -> TransferFunction {
    let points = vec![
        ControlPoint {
            x: 0.0,
            rgba: [0.0, 0.0, 1.0, 0.0],
        },
        ControlPoint {
            x: 1.0,
            rgba: [1.0, 0.0, 0.0, 1.0],
        },
    ];
    TransferFunction::new(points, [0.0, 1.0]).expect("two control points are valid")
}

/// A checkerboard of 0 and 1 voxels, n^3.
pub fn checkerboard(n: u32) -> Volume {
    let values = (0..n * n * n)
        .map(|i| ((i % n + (i / n) % n + i / (n * n)) % 2) as f32)
        .collect();
    Volume::new([n; 3], [1.0; 3], Voxels::F32(values)).expect("a checkerboard is valid")
}

/// A scene of `volume` through `transfer` at N = `n` with `correction`,
/// early termination at 0.99 and skipping on.
pub fn scene_with(
    volume: Volume,
    transfer: TransferFunction,
    n: u32,
    correction: Correction,
    camera: Camera,
) -> Scene {
    Scene {
        volume,
        transfer,
        camera,
        sampling: Sampling {
            oversample: n,
            adaptive: None,
            correction,
            termination: 0.99,
            jitter: None,
            skip_empty: true,
            interpolation: Default::default(),
            blend: Default::default(),
            depth_threshold: Sampling::DEFAULT_DEPTH_THRESHOLD,
            cutaway: Default::default(),
        },
        lighting: None,
    }
}

/// A perspective orbit of `volume` at w x h pixels.
pub fn orbit(volume: &Volume, w: u32, h: u32) -> Camera {
    Camera::orbit(volume.extent(), 25.0, 30.0, Projection::Perspective, w, h)
}

/// An 8^3 checkerboard seen along -x, orthographic, 16x16 pixels over a
/// 16-unit view: pixel centres exact in f32, pixels 4 and 11 on each axis
/// exactly along the box's faces and edges.
pub fn along_the_faces(volume: &Volume) -> Camera {
    let mut camera = Camera::orbit(volume.extent(), 0.0, 0.0, Projection::Orthographic, 16, 16);
    camera.view_height = 16.0;
    camera.background = [0.1, 0.1, 0.1];
    camera
}

/// Perspective rays that clip the box's silhouette, in and out within a
/// voxel length.
pub fn grazing(volume: &Volume) -> Camera {
    let mut camera = Camera::orbit(
        volume.extent(),
        45.0,
        35.26,
        Projection::Perspective,
        31,
        29,
    );
    camera.fov_y_degrees = 40.0;
    camera
}

/// A family of scenes by N and correction.
type MakeScene<'a> = Box<dyn Fn(u32, Correction) -> Scene + 'a>;

/// The extreme scenes, labelled, for every correction. Early termination
/// is off (a threshold: a 1-ulp difference may stop two devices' rays a
/// segment apart) except where every sample is opaque, which stops every
/// device's ray after its first segment; `quick` keeps fewer factors.
pub fn cases(quick: bool) -> Vec<(String, Scene)> {
    let board6 = checkerboard(6);
    let board8 = checkerboard(8);
    let smooth12 = marschner_lobb(12).expect("a 12^3 volume is valid");
    let smooth10 = marschner_lobb(10).expect("a 10^3 volume is valid");
    let rings = TransferFunction::preset("rings", [0.0, 1.0]).expect("a built-in preset");
    let mut families: Vec<(String, MakeScene<'_>, Vec<u32>)> = vec![
        (
            "opacity 0".into(),
            Box::new(|n, c| {
                let mut camera = orbit(&board6, 9, 7);
                camera.background = [0.25, 0.5, 0.75];
                scene_with(board6.clone(), constant_tf(0.0), n, c, camera)
            }),
            vec![1, 5, MAX_OVERSAMPLE],
        ),
        (
            "opacity 1".into(),
            Box::new(|n, c| {
                scene_with(board6.clone(), constant_tf(1.0), n, c, orbit(&board6, 9, 7))
            }),
            vec![1, 2, 16, MAX_OVERSAMPLE],
        ),
        (
            "checkerboard".into(),
            Box::new(|n, c| {
                let tf = blue_to_opaque_red();
                scene_with(board8.clone(), tf, n, c, orbit(&board8, 11, 9))
            }),
            vec![1, 3, 8, MAX_OVERSAMPLE],
        ),
        (
            "box faces".into(),
            Box::new(|n, c| {
                scene_with(
                    board8.clone(),
                    constant_tf(0.5),
                    n,
                    c,
                    along_the_faces(&board8),
                )
            }),
            vec![1, 5],
        ),
        (
            "grazing".into(),
            Box::new(|n, c| scene_with(board8.clone(), constant_tf(0.5), n, c, grazing(&board8))),
            vec![1, 16],
        ),
    ];
    for opacity in [1e-7, 1.0 - 1e-7, 1.0 - 1e-3] {
        let volume = smooth12.clone();
        families.push((
            format!("opacity {opacity:e}"),
            Box::new(move |n, c| {
                scene_with(
                    volume.clone(),
                    constant_tf(opacity),
                    n,
                    c,
                    orbit(&volume, 9, 7),
                )
            }),
            vec![2, MAX_OVERSAMPLE],
        ));
    }
    for (w, h) in [(1, 1), (1, 17), (9, 1), (13, 7), (65, 3)] {
        let (volume, tf) = (smooth10.clone(), rings.clone());
        families.push((
            format!("{w}x{h} pixels"),
            Box::new(move |n, c| {
                scene_with(volume.clone(), tf.clone(), n, c, orbit(&volume, w, h))
            }),
            vec![3],
        ));
    }
    let mut cases = Vec::new();
    for (family, make, factors) in &families {
        let factors = match quick {
            true => &factors[..1],
            false => &factors[..],
        };
        for &n in factors {
            for correction in Correction::ALL {
                let mut scene = make(n, correction);
                if !scene.table().iter().all(|entry| entry[3] == 1.0) {
                    scene.sampling.termination = Sampling::NO_TERMINATION;
                }
                cases.push((format!("{family} N={n} {correction}"), scene));
            }
        }
    }
    cases
}
