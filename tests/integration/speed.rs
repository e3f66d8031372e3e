//! Speed without a changed image: empty-space skipping leaves every pixel as
//! it is (bit for bit, on the CPU and on lavapipe; on other devices two
//! modules may round differently) and takes fewer samples;
//! GPU and CPU skip alike; frames split into several submissions and other
//! workgroup shapes give the very same image; a new transfer function
//! rebuilds the empty-space grid. The measurements of these frames that the
//! README quotes are a bench: benches/speed.rs.

use crate::common::scenes::{engine, marschner_lobb_scene, total, without_skipping};
use crate::common::{self, bounds};
use voxcast::gpu::raycast::{PreparedScene, Rebuild, Submissions, Tuning};
use voxcast::metrics::difference;
use voxcast::transfer::TransferFunction;
use voxcast::{cpu, gpu, Camera, Correction, Lighting, Projection, Sampling, Scene, VoxelType};

/// The scenes the skipping tests run: the test scene with each projection and
/// a few corrections, with lighting, with jitter, with early termination off.
fn skipping_cases() -> Vec<(String, Scene)> {
    let mut cases = Vec::new();
    for projection in [Projection::Orthographic, Projection::Perspective] {
        for (n, correction) in [
            (1, Correction::None),
            (5, Correction::Polyfit),
            (3, Correction::Pow),
            (5, Correction::Table),
        ] {
            let scene = common::scene(VoxelType::F32, projection, n, correction);
            cases.push((format!("{projection:?} N={n} {correction}"), scene));
        }
    }
    let base = || {
        common::scene(
            VoxelType::U8,
            Projection::Perspective,
            5,
            Correction::Polyfit,
        )
    };
    let mut lit = base();
    lit.lighting = Some(Lighting::default());
    cases.push(("uint8 lighting".into(), lit));
    let mut jittered = base();
    jittered.sampling.jitter = Some(7);
    cases.push(("uint8 jitter".into(), jittered));
    let mut whole = base();
    whole.sampling.termination = Sampling::NO_TERMINATION;
    cases.push(("uint8 no termination".into(), whole));
    cases
}

#[test]
fn skipping_changes_no_pixel_and_takes_fewer_samples_on_the_cpu() {
    for (label, scene) in skipping_cases() {
        let on = cpu::render::<f32>(&scene).unwrap();
        let off = cpu::render::<f32>(&without_skipping(&scene)).unwrap();
        assert_eq!(on.image.pixels, off.image.pixels, "{label}");
        for (i, (a, b)) in on.sample_counts.iter().zip(&off.sample_counts).enumerate() {
            assert!(a <= b, "{label} pixel {i}: {a} samples skipping, {b} not");
        }
        let (a, b) = (total(&on.sample_counts), total(&off.sample_counts));
        assert!(a < b, "{label}: {a} samples skipping, {b} not");
        println!(
            "{label}: {a} samples skipping, {b} not ({:.2}x)",
            b as f64 / a as f64
        );
    }
}

#[test]
fn skipping_changes_no_pixel_on_the_gpu_and_skips_as_the_cpu_does() {
    let gpu = common::gpu();
    let lavapipe = common::is_lavapipe(&gpu);
    let bound = bounds::gpu_against_cpu(&gpu);
    for (label, scene) in skipping_cases() {
        let on = gpu::raycast::render(&gpu, &scene).unwrap();
        let off = gpu::raycast::render(&gpu, &without_skipping(&scene)).unwrap();
        common::assert_no_validation_errors(&gpu);
        bounds::assert_same_image_across_modules(&gpu, &on.image, &off.image, &label);
        assert!(
            total(&on.sample_counts) < total(&off.sample_counts),
            "{label}"
        );
        let on_cpu = cpu::render::<f32>(&scene).unwrap();
        let diff = difference(&on.image, &on_cpu.image).unwrap();
        assert!(bound.admits(&diff), "{label}: {diff:?}");
        if lavapipe {
            // Bit-identical ray geometry: the same segments skipped, the same samples.
            assert_eq!(on.sample_counts, on_cpu.sample_counts, "{label}");
        }
    }
}

#[test]
fn engine_takes_several_times_fewer_samples_with_skipping() {
    let gpu = common::gpu();
    let scene = engine(96);
    let on = gpu::raycast::render(&gpu, &scene).unwrap();
    let off = gpu::raycast::render(&gpu, &without_skipping(&scene)).unwrap();
    common::assert_no_validation_errors(&gpu);
    bounds::assert_same_image_across_modules(&gpu, &on.image, &off.image, "engine");
    let (a, b) = (total(&on.sample_counts), total(&off.sample_counts));
    println!(
        "engine, 96x96, x5 polyfit: {a} samples skipping, {b} not ({:.1}x fewer)",
        b as f64 / a as f64
    );
    // Measured 12-16x (docs/speed.md); the bar leaves headroom.
    assert!(a * 8 < b, "{a} samples skipping, {b} not");
    if common::is_lavapipe(&gpu) {
        let on_cpu = cpu::render::<f32>(&scene).unwrap();
        assert_eq!(on.sample_counts, on_cpu.sample_counts);
        let diff = difference(&on.image, &on_cpu.image).unwrap();
        assert!(diff.max() <= bounds::LAVAPIPE.max_abs, "{diff:?}");
    }
}

#[test]
fn split_frames_are_the_same_frame() {
    let gpu = common::gpu();
    for skip_empty in [true, false] {
        let mut scene = common::scene(
            VoxelType::U16,
            Projection::Perspective,
            5,
            Correction::Polyfit,
        );
        scene.sampling.skip_empty = skip_empty;
        let prepared = PreparedScene::new(&gpu, &scene).unwrap();
        let height = scene.camera.height;
        let whole = prepared.frame_tiled(&gpu, height).unwrap();
        assert_eq!(whole.tiles, 1);
        // Rows round up to whole workgroups (8): 1 -> 8 rows, 13 -> 16. The
        // bands cover the rows that can see occupied bricks (without
        // skipping: the volume box).
        let visible = prepared.rect().height();
        for (rows, tiles) in [
            (1, visible.div_ceil(8)),
            (13, visible.div_ceil(16)),
            (40, visible.div_ceil(40)),
        ] {
            let split = prepared.frame_tiled(&gpu, rows).unwrap();
            assert_eq!(split.tiles, tiles, "{rows} rows");
            common::assert_same_frame(&split, &whole, &format!("{rows} rows"));
        }
        common::assert_no_validation_errors(&gpu);
    }
}

#[test]
fn large_frames_are_split_by_the_work_budget() {
    let gpu = common::gpu();
    let scene = marschner_lobb_scene(32, 64);
    let tuning = Tuning {
        submissions: Submissions::Budget(1 << 18),
        ..Tuning::default()
    };
    let small = PreparedScene::with_tuning(&gpu, &scene, tuning).unwrap();
    // A ray along the diagonal: (ceil(31 sqrt 3 voxels) + 1) x 5 = 275 samples;
    // 64 pixels a row: 2^18 / (275 * 64) = 14 rows, 16 with whole workgroups.
    assert_eq!(small.tile_rows(), 14);
    let split = small.frame(&gpu).unwrap();
    assert_eq!(split.tiles, small.rect().height().div_ceil(16));
    assert!(split.tiles >= 3, "{} bands", split.tiles);
    let whole = PreparedScene::new(&gpu, &scene)
        .unwrap()
        .frame(&gpu)
        .unwrap();
    if !gpu.info().may_drive_a_display() {
        assert_eq!(whole.tiles, 1, "no display: one submission");
    }
    common::assert_same_frame(&split, &whole, "split by the budget");
    // Bands sized by time: at a target far below any band's time, 16 rows
    // and then a quarter of the band before, at least one workgroup row (8).
    let timed = small.frame_planned(&gpu, 16, Some(1e-6)).unwrap();
    assert!(timed.tiles >= 4, "{} bands", timed.tiles);
    common::assert_same_frame(&timed, &whole, "split by time");
    common::assert_no_validation_errors(&gpu);
}

/// An 8192x8192 frame, whose sample counts (256 MiB) exceed lavapipe's
/// maxStorageBufferRange (128 MiB): each tile binds its range of the counts,
/// and the pixels agree with the CPU reference on the rows where the ranges
/// meet and on rows spread over the image.
#[test]
fn frames_beyond_the_storage_buffer_range_bind_their_counts_by_tile() {
    use voxcast::gpu_check::extremes::{checkerboard, constant_tf, scene_with};
    let gpu = common::gpu();
    let volume = checkerboard(4);
    let side = 8192;
    let camera = Camera::orbit(
        volume.extent(),
        0.0,
        0.0,
        Projection::Orthographic,
        side,
        side,
    );
    let mut scene = scene_with(volume, constant_tf(0.5), 1, Correction::None, camera);
    scene.sampling.termination = Sampling::NO_TERMINATION;
    let limits = gpu.info().limits.clone();
    let counts_bytes = side as u64 * side as u64 * 4;
    let prepared = PreparedScene::new(&gpu, &scene).unwrap();
    let frame = prepared.frame(&gpu).unwrap();
    common::assert_no_validation_errors(&gpu);
    let range_rows = limits.max_storage_buffer_range as u64 / (side as u64 * 4);
    let rect = prepared.rect();
    println!(
        "{side}x{side}: {counts_bytes} bytes of counts, maxStorageBufferRange {}, \
         {} rendered rows in {} tiles",
        limits.max_storage_buffer_range,
        rect.height(),
        frame.tiles
    );
    if counts_bytes > limits.max_storage_buffer_range as u64 {
        assert!(
            rect.height() as u64 > range_rows,
            "the rows fit one range: {rect:?}"
        );
        assert!(frame.tiles as u64 >= (rect.height() as u64).div_ceil(range_rows));
    }
    let max_abs = bounds::gpu_against_cpu(&gpu).max_abs;
    let bound = cpu::Bound::<f32>::new(&scene).unwrap();
    let caster = bound.raycaster();
    let (first, last) = (rect.y[0], rect.y[1] - 1);
    let mut rows: Vec<u32> = (first..=last).step_by(509).chain([first, last]).collect();
    for boundary in (1..=4).map(|k| first + k * range_rows as u32) {
        rows.extend(
            [boundary.saturating_sub(1), boundary]
                .into_iter()
                .filter(|&r| r <= last),
        );
    }
    let mut sampled = 0;
    for y in rows {
        for x in (0..side).step_by(31) {
            let ray = caster.camera_ray([x, y]);
            let (rgba, samples) = caster.march(&ray, [x, y]);
            let i = (y * side + x) as usize;
            assert_eq!(frame.sample_counts[i], samples, "pixel ({x}, {y})");
            let gpu_rgba = frame.image.pixels[i];
            let d = (0..4)
                .map(|c| (gpu_rgba[c] - rgba[c]).abs())
                .fold(0.0, f32::max);
            assert!(d as f64 <= max_abs, "pixel ({x}, {y}): {d}");
            sampled += (samples > 0) as usize;
        }
    }
    assert!(sampled > 1000, "only {sampled} checked pixels took samples");
}

/// Screen-space culling (src/screen_rect.rs) leaves every pixel and sample
/// count as it is: the engine (mostly empty, so the rectangle is a part of
/// the image) with skipping and without (the volume box's rectangle),
/// Marschner-Lobb from inside the volume and orthographic, with jitter, and
/// a transfer function that leaves nothing to render (no dispatch at all:
/// the cleared background).
#[test]
fn culling_changes_no_pixel() {
    let gpu = common::gpu();
    let no_cull = Tuning {
        cull: false,
        ..Tuning::default()
    };
    let mut inside = marschner_lobb_scene(32, 48);
    inside.camera.eye = glam::Vec3::new(0.1, -0.2, 0.15);
    let mut orthographic = marschner_lobb_scene(32, 48);
    orthographic.camera.projection = Projection::Orthographic;
    orthographic.sampling.jitter = Some(7);
    let mut nothing = marschner_lobb_scene(32, 48);
    nothing.transfer = TransferFunction::preset("rings", [5.0, 6.0]).unwrap();
    nothing.camera.background = [0.25, 0.5, 0.75];
    let scenes = [
        ("engine", engine(64)),
        ("engine, no skipping", without_skipping(&engine(64))),
        ("inside", inside),
        ("orthographic, jitter", orthographic),
        ("nothing to see", nothing),
    ];
    for (label, scene) in scenes {
        let culled = PreparedScene::new(&gpu, &scene).unwrap();
        let whole = PreparedScene::with_tuning(&gpu, &scene, no_cull).unwrap();
        let (a, b) = (culled.frame(&gpu).unwrap(), whole.frame(&gpu).unwrap());
        common::assert_same_frame(&a, &b, label);
        assert_eq!(
            b.rect,
            voxcast::skip::PixelRect::full([b.image.width, b.image.height])
        );
        println!(
            "{label}: renders {:?} of {}x{}",
            a.rect, a.image.width, a.image.height
        );
        match label {
            "engine" => assert!(a.rect.pixels() * 2 < b.rect.pixels(), "{:?}", a.rect),
            "nothing to see" => {
                assert_eq!((a.tiles, a.rect.is_empty()), (0, true));
                assert_eq!(a.image.pixel(3, 5), [0.25, 0.5, 0.75, 0.0]);
            }
            _ => {}
        }
    }
    common::assert_no_validation_errors(&gpu);
}

#[test]
fn workgroup_shapes_give_the_same_image() {
    let gpu = common::gpu();
    for voxel_type in VoxelType::ALL {
        let scene = common::scene(voxel_type, Projection::Perspective, 3, Correction::Polyfit);
        let reference = PreparedScene::new(&gpu, &scene)
            .unwrap()
            .frame(&gpu)
            .unwrap();
        // 16x4 permutes its 8x2 strips (see `main` in the shader); 4x8 and
        // 32x1 cannot and map invocations to pixels as they are. The last
        // renders the workgroup rows in their own order.
        let shapes = [[16, 4], [4, 8], [32, 1], [8, 2]].map(|workgroup| Tuning {
            workgroup,
            ..Tuning::default()
        });
        let unpermuted = Tuning {
            permute_rows: Some(false),
            ..Tuning::default()
        };
        for tuning in shapes.into_iter().chain([unpermuted]) {
            let workgroup = tuning.workgroup;
            let other = PreparedScene::with_tuning(&gpu, &scene, tuning)
                .unwrap()
                .frame(&gpu)
                .unwrap();
            let label = format!(
                "{} {workgroup:?} {:?}",
                voxel_type.name(),
                tuning.permute_rows
            );
            common::assert_same_frame(&other, &reference, &label);
        }
        common::assert_no_validation_errors(&gpu);
    }
}

#[test]
fn a_new_transfer_function_rebuilds_the_empty_space() {
    let gpu = common::gpu();
    let scene = common::scene(
        VoxelType::F32,
        Projection::Perspective,
        5,
        Correction::Polyfit,
    );
    let mut other = scene.clone();
    other.transfer = TransferFunction::preset("ramp", [0.0, 1.0]).unwrap();
    let mut prepared = PreparedScene::new(&gpu, &scene).unwrap();
    let before = prepared.frame(&gpu).unwrap();
    prepared.set_transfer(&gpu, &other).unwrap();
    let after = prepared.frame(&gpu).unwrap();
    let fresh = PreparedScene::new(&gpu, &other)
        .unwrap()
        .frame(&gpu)
        .unwrap();
    common::assert_same_frame(&after, &fresh, "new transfer function");
    assert_ne!(after.sample_counts, before.sample_counts);
    assert_eq!(
        after.rect, fresh.rect,
        "the culling rectangle follows the grid"
    );
    // Not a scene of another pipeline.
    let mut lit = other.clone();
    lit.lighting = Some(Lighting::default());
    assert!(prepared.set_transfer(&gpu, &lit).is_err());
    common::assert_no_validation_errors(&gpu);
}

/// A transfer function that leaves every table entry as transparent or not
/// as it was (other colours, other non-zero opacities) keeps the skipping
/// structures (`Rebuild::WhereNeeded`): the frame is still, bit for bit, a
/// freshly prepared scene's, as with the structures rebuilt.
#[test]
fn a_transfer_function_with_the_same_transparent_entries_keeps_the_structures() {
    let gpu = common::gpu();
    for correction in [Correction::Polyfit, Correction::Table] {
        let scene = common::scene(VoxelType::U8, Projection::Perspective, 5, correction);
        let mut other = scene.clone();
        let points = scene
            .transfer
            .points()
            .iter()
            .map(|p| voxcast::transfer::ControlPoint {
                x: p.x,
                rgba: [p.rgba[2], p.rgba[0], p.rgba[1], 0.5 * p.rgba[3]],
            })
            .collect();
        other.transfer = TransferFunction::new(points, scene.transfer.window).unwrap();
        let fresh = PreparedScene::new(&gpu, &other)
            .unwrap()
            .frame(&gpu)
            .unwrap();
        for rebuild in [Rebuild::WhereNeeded, Rebuild::Always] {
            let mut prepared = PreparedScene::new(&gpu, &scene).unwrap();
            let before = prepared.frame(&gpu).unwrap();
            prepared.set_transfer_with(&gpu, &other, rebuild).unwrap();
            let after = prepared.frame(&gpu).unwrap();
            let label = format!("{correction} {rebuild:?}");
            common::assert_same_frame(&after, &fresh, &label);
            assert_ne!(after.image.pixels, before.image.pixels, "{label}");
        }
    }
    common::assert_no_validation_errors(&gpu);
}

/// The ray's kept cell (shaders/raycast.comp, `Cell`): at N samples per
/// voxel length most samples reuse their cell's voxels, so the CPU port
/// counts fewer than 8 volume loads per sample, and fewer the larger N; the
/// probe loads all 8 for every sample; classification reads 2 table entries.
#[test]
fn samples_reuse_their_cell_and_the_probe_loads_every_voxel() {
    let mut per_sample = Vec::new();
    for n in [1, 5, 16] {
        let mut scene = common::scene(
            VoxelType::U8,
            Projection::Orthographic,
            n,
            Correction::Polyfit,
        );
        scene.sampling.termination = Sampling::NO_TERMINATION;
        let frame = cpu::render::<f32>(&scene).unwrap();
        let samples = total(&frame.sample_counts);
        assert!(samples > 5_000, "N={n}: {samples} samples");
        assert_eq!(frame.reads.table, 2 * samples, "N={n}");
        per_sample.push(frame.reads.volume as f64 / samples as f64);
        let probe = cpu::probe::<f32>(&scene).unwrap();
        assert_eq!(probe.reads.volume, 8 * total(&probe.sample_counts), "N={n}");
    }
    println!("volume loads per sample at N = 1, 5, 16: {per_sample:?}");
    // Unit steps cross about one cell per sample on each axis the ray runs
    // along; N steps per voxel cross about one in N.
    assert!(
        per_sample[0] <= 8.0 && per_sample[0] > 4.0,
        "{per_sample:?}"
    );
    assert!(per_sample[1] < 0.5 * per_sample[0], "{per_sample:?}");
    assert!(per_sample[2] < 0.5 * per_sample[1], "{per_sample:?}");
}
