//! Cropping and clipping (`--crop`, `--clip`; `voxcast::scene::Cutaway`):
//! a crop box's render against the render of the cropped volume, a plane
//! through the middle for every correction, GPU = CPU, and bad boxes and
//! planes refused.

use std::process::Command;

use crate::common::{self, bounds, scenes};
use voxcast::metrics::difference;
use voxcast::scene::Cutaway;
use voxcast::transfer::TransferFunction;
use voxcast::volume::VolumeSource;
use voxcast::{cpu, gpu, Camera, Correction, Projection, Sampling, Scene, VoxelType};

/// The engine seen straight down z, orthographic, at 96x96 pixels over 200
/// world units, x5 `polyfit`, no early termination.
fn looking_down(volume: voxcast::volume::Volume, window: [f64; 2]) -> Scene {
    let camera = Camera {
        projection: Projection::Orthographic,
        eye: glam::Vec3::new(0.0, 0.0, 400.0),
        target: glam::Vec3::ZERO,
        up: glam::Vec3::Y,
        fov_y_degrees: 30.0,
        view_height: 200.0,
        width: 96,
        height: 96,
        background: [0.0; 3],
    };
    Scene {
        transfer: TransferFunction::preset("ramp", window).unwrap(),
        volume,
        camera,
        sampling: Sampling {
            termination: Sampling::NO_TERMINATION,
            ..Sampling::default()
        },
        lighting: None,
    }
}

/// Cropping the engine to its middle 128^3 voxels renders the pixels the
/// 128^3 volume cut from it renders. The crop is centred, so both volumes
/// sit at the same world positions; the view runs down z, so the whole
/// volume's rays enter at its top face (voxel 255) and their segments start
/// on whole voxels: the crop's top face (voxel 191) is a segment boundary,
/// where the cut volume's rays enter. No segment is cut differently: the
/// whole volume's segment on the crop's bottom face keeps its unit sample
/// and drops the rest, as the cut volume's partial last segment holds only
/// its exit sample. What remains is the rounding of voxel coordinates
/// (p + 127.5 against p + 63.5), within `compare::ANY_DEVICE`'s image
/// bound.
#[test]
fn a_crop_renders_what_the_cropped_volume_renders() {
    let whole = scenes::engine(8).volume;
    let window = [0.0, 255.0];
    let cut = whole.read_box([64; 3], [128; 3]).unwrap();
    let mut cropped = looking_down(whole, window);
    cropped.sampling.cutaway = Cutaway {
        crop: Some([[64.0, 191.0]; 3]),
        ..Cutaway::default()
    };
    let alone = looking_down(cut, window);
    let any = voxcast::compare::ANY_DEVICE.image;
    for correction in [Correction::Polyfit, Correction::Pow] {
        cropped.sampling.correction = correction;
        let mut alone = alone.clone();
        alone.sampling.correction = correction;
        let (a, b) = (
            cpu::render::<f32>(&cropped).unwrap(),
            cpu::render::<f32>(&alone).unwrap(),
        );
        let diff = difference(&a.image, &b.image).unwrap();
        println!(
            "{}: crop against the cut volume (CPU): {:.3e} max, {:.3e} mean",
            correction.name(),
            diff.max(),
            diff.mean()
        );
        assert!(any.admits(&diff), "{correction}: {diff:?}");
        assert!(
            b.image.pixels.iter().any(|p| p[3] > 0.5),
            "the cut volume shows nothing"
        );
        let gpu = common::gpu();
        let on_gpu = gpu::raycast::render(&gpu, &cropped).unwrap();
        common::assert_no_validation_errors(&gpu);
        let diff = difference(&on_gpu.image, &a.image).unwrap();
        assert!(
            bounds::gpu_against_cpu(&gpu).admits(&diff),
            "{correction} GPU: {diff:?}"
        );
    }
}

/// A crop of the whole volume keeps every sample: the uncropped image bit
/// for bit, on the GPU and the CPU.
#[test]
fn a_crop_of_the_whole_volume_changes_nothing() {
    let gpu = common::gpu();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        let scene = common::scene(VoxelType::F32, projection, 5, Correction::Polyfit);
        let mut cropped = scene.clone();
        cropped.sampling.cutaway.crop = Some([[0.0, 31.0]; 3]);
        assert_eq!(
            cpu::render::<f32>(&scene).unwrap().image,
            cpu::render::<f32>(&cropped).unwrap().image
        );
        let (a, b) = (
            gpu::raycast::render(&gpu, &scene).unwrap(),
            gpu::raycast::render(&gpu, &cropped).unwrap(),
        );
        assert_eq!(a.image, b.image);
        assert_eq!(a.sample_counts, b.sample_counts);
    }
}

/// A plane through the middle of the volume, for every correction at N in
/// {1, 5, 16}, both projections: no NaN, GPU = CPU within the device's
/// bound, and no ray brighter than without the plane (a white transfer
/// function over black: a pixel's brightness is its opacity, which dropping
/// samples can only lower; a segment whose unit sample is dropped vanishes
/// whole, one that keeps it keeps its target).
#[test]
fn a_clipping_plane_drops_its_side_for_every_correction() {
    let gpu = common::gpu();
    let bound = bounds::gpu_against_cpu(&gpu);
    let lavapipe = common::is_lavapipe(&gpu);
    let mut failures = Vec::new();
    let mut brightest = 0f32;
    for correction in Correction::ALL {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            for n in [1, 5, 16] {
                let mut scene = common::scene(VoxelType::U8, projection, n, correction);
                scene.camera.background = [0.0; 3];
                let window = scene.transfer.window;
                let points =
                    TransferFunction::parse_points("0:1,1,1,0;0.5:1,1,1,0.4;1:1,1,1,0.9").unwrap();
                scene.transfer = TransferFunction::new(points, window).unwrap();
                let whole = cpu::render::<f32>(&scene).unwrap();
                scene.sampling.cutaway.planes[0] = [0.6, 0.0, 0.8, 0.0];
                scene.sampling.cutaway.plane_count = 1;
                let label = format!("{} {projection:?} x{n}", correction.name());
                let on_cpu = cpu::render::<f32>(&scene).unwrap();
                let on_gpu = gpu::raycast::render(&gpu, &scene).unwrap();
                common::assert_no_validation_errors(&gpu);
                if on_gpu.image.pixels.iter().flatten().any(|c| c.is_nan()) {
                    failures.push(format!("{label}: NaN"));
                }
                let diff = difference(&on_gpu.image, &on_cpu.image).unwrap();
                if !bound.admits(&diff) {
                    failures.push(format!("{label}: GPU against CPU {diff:?}"));
                }
                // lavapipe computes the CPU's ray geometry bit for bit, the
                // run of segments a plane leaves too.
                if lavapipe && on_gpu.sample_counts != on_cpu.sample_counts {
                    failures.push(format!("{label}: sample counts differ"));
                }
                for (clipped, full) in on_cpu.image.pixels.iter().zip(&whole.image.pixels) {
                    brightest = brightest.max(clipped[0] - full[0]);
                    if clipped[0] > full[0] + 1e-6 || clipped[3] > full[3] + 1e-6 {
                        failures.push(format!("{label}: {clipped:?} brighter than {full:?}"));
                        break;
                    }
                }
                let dropped = on_cpu
                    .image
                    .pixels
                    .iter()
                    .zip(&whole.image.pixels)
                    .any(|(c, f)| c[3] < f[3] - 0.1);
                if !dropped {
                    failures.push(format!("{label}: the plane dropped nothing"));
                }
            }
        }
    }
    println!("most a clipped ray gained: {brightest:.3e}");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A small crop box samples only the segments that reach it and renders
/// only the pixels that see it (skipping and culling narrowed to it), with
/// the image and counts of GPU and CPU alike.
#[test]
fn a_small_crop_takes_fewer_samples_and_pixels() {
    let gpu = common::gpu();
    let scene = common::scene(
        VoxelType::U8,
        Projection::Perspective,
        5,
        Correction::Polyfit,
    );
    let mut cropped = scene.clone();
    cropped.sampling.cutaway.crop = Some([[10.0, 20.0], [8.0, 24.0], [12.0, 18.0]]);
    let samples = |s: &Scene| {
        cpu::render::<f32>(s)
            .unwrap()
            .sample_counts
            .iter()
            .sum::<u32>()
    };
    let (whole, cut) = (samples(&scene), samples(&cropped));
    println!("samples: {whole} whole, {cut} cropped");
    assert!(cut * 4 < whole, "{cut} of {whole}");
    let (a, b) = (
        gpu::raycast::render(&gpu, &scene).unwrap(),
        gpu::raycast::render(&gpu, &cropped).unwrap(),
    );
    assert!(
        b.rect.pixels() * 2 < a.rect.pixels(),
        "{:?} against {:?}",
        b.rect,
        a.rect
    );
    let on_cpu = cpu::render::<f32>(&cropped).unwrap();
    assert!(bounds::gpu_against_cpu(&gpu).admits(&difference(&b.image, &on_cpu.image).unwrap()));
    if common::is_lavapipe(&gpu) {
        assert_eq!(b.sample_counts, on_cpu.sample_counts);
    }
}

/// Bad crop boxes and planes end with a message and exit 1, no PNG.
#[test]
fn bad_crops_and_planes_are_refused() {
    let dir = common::files::scratch_dir("cutaway");
    let png = dir.join("refused.png");
    let seven: Vec<&str> = std::iter::repeat_n(["--clip", "1,0,0,0"], 7)
        .flatten()
        .collect();
    let cases: [(Vec<&str>, &str); 5] = [
        (
            vec!["--crop", "0,70,0,10,0,10"],
            "not within the volume's voxels",
        ),
        (vec!["--crop", "20,10,0,10,0,10"], "first <= last"),
        (vec!["--crop", "1,2,3"], "expected 6 numbers"),
        (vec!["--clip", "0,0,0,1"], "not zero"),
        (seven, "at most 6"),
    ];
    for (flags, words) in cases {
        let _ = std::fs::remove_file(&png);
        let out = Command::new(env!("CARGO_BIN_EXE_voxcast"))
            .args(["render", "--size", "16x16", "--out"])
            .arg(&png)
            .args(&flags)
            .output()
            .unwrap();
        let message = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {message}");
        assert!(message.contains(words), "{flags:?}: {message}");
        assert!(!png.exists());
    }
}

/// Only a scene with a crop box or a plane compiles the test (`kept`).
#[test]
fn only_cut_scenes_compile_the_cut() {
    use voxcast::shader::{inventory, raycast};
    let mut scene = common::scene(
        VoxelType::U8,
        Projection::Perspective,
        5,
        Correction::Polyfit,
    );
    let has_kept = |scene: &Scene| {
        let found = inventory(&raycast(voxcast::gpu::raycast::variant(scene)).unwrap());
        found.functions.iter().any(|f| f == "kept")
    };
    assert!(!has_kept(&scene));
    scene.sampling.cutaway.plane_count = 1;
    scene.sampling.cutaway.planes[0] = [1.0, 0.0, 0.0, 0.0];
    assert!(has_kept(&scene));
}

/// The same through the binary and files, as a user crops: the engine's
/// file rendered with `--crop 64,191,64,191,64,191` against a raw file of
/// those voxels (written here), both down z, compared as their
/// `--out-float` images under the same bound as above.
#[test]
fn cropping_the_file_and_rendering_the_crop_box_give_the_same_pixels() {
    let dir = common::files::scratch_dir("cutaway-files");
    let engine = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/engine.nrrd");
    let whole = scenes::engine(8).volume;
    let cut = whole.read_box([64; 3], [128; 3]).unwrap();
    let raw = dir.join("cut-128.raw");
    std::fs::write(&raw, &*cut.voxels().as_le_bytes()).unwrap();
    // The view of `looking_down` (a scene file: the flags have no view height).
    let scene = dir.join("down-z.toml");
    std::fs::write(
        &scene,
        "[volume]\nwindow = [0, 255]\n[transfer]\npreset = \"ramp\"\n\
         [camera]\nprojection = \"orthographic\"\neye = [0, 0, 400]\ntarget = [0, 0, 0]\n\
         up = [0, 1, 0]\nview_height = 200\nsize = [96, 96]\n[sampling]\ntermination = 2\n",
    )
    .unwrap();
    let render = |volume: &[&str], name: &str| {
        let npy = dir.join(format!("{name}.npy"));
        let out = Command::new(env!("CARGO_BIN_EXE_voxcast"))
            .arg("render")
            .arg("--scene")
            .arg(&scene)
            .args(volume)
            // A volume flag drops the file's window: the same one for both.
            .args(["--window", "0,255"])
            .arg("--out")
            .arg(dir.join(format!("{name}.png")))
            .arg("--out-float")
            .arg(&npy)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        voxcast::image::Image::load_npy(&npy).unwrap()
    };
    let cropped = render(
        &["--volume", engine, "--crop", "64,191,64,191,64,191"],
        "cropped",
    );
    let raw = raw.to_str().unwrap();
    let alone = render(
        &["--volume", raw, "--dims", "128x128x128", "--type", "uint8"],
        "alone",
    );
    let diff = difference(&cropped, &alone).unwrap();
    println!(
        "the cropped file against the cut file: {:.3e} max, {:.3e} mean",
        diff.max(),
        diff.mean()
    );
    assert!(voxcast::compare::ANY_DEVICE.image.admits(&diff), "{diff:?}");
    assert!(
        alone.pixels.iter().any(|p| p[3] > 0.5),
        "the cut file shows nothing"
    );
}
