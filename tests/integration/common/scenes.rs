//! The scenes several tests render, and the speed measurements
//! (benches/speed.rs includes this file, so it names nothing of the tests').

use std::path::Path;

use voxcast::scene::{DEFAULT_AZIMUTH, DEFAULT_ELEVATION};
use voxcast::transfer::TransferFunction;
use voxcast::volume::{marschner_lobb, read_nrrd, Volume};
use voxcast::{Camera, Projection, Sampling, Scene};

/// The small Marschner-Lobb scene of the GPU = CPU matrix (61x47 pixels,
/// not a multiple of the workgroup).
pub use voxcast::gpu_check::matrix::scene;

/// The engine CT (256^3 uint8, empty below slice 73 and above 180) with the
/// `ramp` transfer function over its range, from the default camera.
pub fn engine(size: u32) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/engine.nrrd");
    let volume = read_nrrd(&path).expect("../shared/data/engine.nrrd");
    let (lo, hi) = volume.voxels().range();
    orbit_scene(
        volume,
        TransferFunction::preset("ramp", [lo, hi]).unwrap(),
        size,
    )
}

/// The built-in Marschner-Lobb scene on `side`^3 voxels at `size`^2 pixels.
pub fn marschner_lobb_scene(side: u32, size: u32) -> Scene {
    let volume = marschner_lobb(side).unwrap();
    orbit_scene(
        volume,
        TransferFunction::preset("rings", [0.0, 1.0]).unwrap(),
        size,
    )
}

/// `volume` and `transfer` seen from the default orbit, perspective, `size`^2
/// pixels, default sampling, unlit.
fn orbit_scene(volume: Volume, transfer: TransferFunction, size: u32) -> Scene {
    let camera = Camera::orbit(
        volume.extent(),
        DEFAULT_AZIMUTH,
        DEFAULT_ELEVATION,
        Projection::Perspective,
        size,
        size,
    );
    Scene {
        transfer,
        volume,
        camera,
        sampling: Sampling::default(),
        lighting: None,
    }
}

/// `scene` with empty-space skipping off.
pub fn without_skipping(scene: &Scene) -> Scene {
    let mut s = scene.clone();
    s.sampling.skip_empty = false;
    s
}

/// The samples of a frame, from its per-pixel counts.
pub fn total(counts: &[u32]) -> u64 {
    counts.iter().map(|&c| c as u64).sum()
}
