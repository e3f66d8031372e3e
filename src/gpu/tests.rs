//! Runs on whatever Vulkan device is present (lavapipe in CI) with validation
//! required; every test ends by asserting the layer reported no errors.

use super::*;
use crate::skip::screen_rect::PixelRect;
use crate::testing::{assert_no_errors_in, assert_no_validation_errors, gpu};

const PROBE_R8: &[u8] = include_bytes!("testdata/probe.spv");
const PROBE_R16: &[u8] = include_bytes!("testdata/probe_r16.spv");
const PROBE_R32F: &[u8] = include_bytes!("testdata/probe_r32f.spv");

/// A UNORM voxel read as float may differ from v / 255 or v / 65535 in the
/// last bit (an ulp is at most 1.2e-7 in [0, 1]).
const UNORM_ROUNDING: f32 = 1e-6;

fn spirv(bytes: &[u8]) -> Vec<u32> {
    ash::util::read_spv(&mut std::io::Cursor::new(bytes)).expect("probe SPIR-V")
}

/// Uniforms of the probe: output width (indexing) and a bias added to the counts.
fn uniforms(width: u32, bias: u32) -> Vec<u8> {
    bytemuck::cast_slice(&[width, bias]).to_vec()
}

/// Index into an x-fastest volume of the voxel the probe reads for pixel (x, y).
fn voxel([dx, dy, dz]: [u32; 3], x: u32, y: u32) -> usize {
    let z = (x / dx) % dz;
    ((z * dy + y % dy) * dx + x % dx) as usize
}

fn ramp_table(n: usize) -> Vec<[f32; 4]> {
    (0..n).map(|i| [0.0, i as f32 / 10.0, 0.0, 1.0]).collect()
}

/// Renders the probe at `size` and checks every pixel; `value(x, y)` is the
/// expected normalised voxel at pixel (x, y) (see `voxel`).
fn check_probe(
    gpu: &Gpu,
    pipeline: &Pipeline,
    volume: &VolumeImage,
    size: [u32; 2],
    value: impl Fn(u32, u32) -> f32,
) -> Frame {
    let table = gpu.upload_table(&ramp_table(5)).unwrap();
    let frame = gpu
        .dispatch(pipeline, volume, &table, &uniforms(size[0], 0), size)
        .unwrap();
    let [w, h] = size;
    assert_eq!(frame.pixels.len(), (w * h) as usize);
    assert_eq!(frame.sample_counts.len(), (w * h) as usize);
    for y in 0..h {
        for x in 0..w {
            let i = (y * w + x) as usize;
            let [v, rest @ ..] = frame.pixels[i];
            assert!(
                (v - value(x, y)).abs() <= UNORM_ROUNDING,
                "pixel ({x}, {y}): {v}"
            );
            assert_eq!(
                rest,
                [(x % 5) as f32 / 10.0, x as f32, y as f32],
                "pixel ({x}, {y})"
            );
            assert_eq!(frame.sample_counts[i], x + 1000 * y, "count ({x}, {y})");
        }
    }
    assert!(frame.device_bytes >= volume.device_bytes() + table.device_bytes());
    frame
}

#[test]
fn probe_u8_odd_sizes_and_reuse() {
    let gpu = gpu();
    let pipeline = gpu
        .pipeline(&spirv(PROBE_R8), &[(0, 8), (1, 8)], [8, 8])
        .unwrap();
    let dims = [4, 3, 2];
    let bytes: Vec<u8> = (0..24).map(|i| (i * 10) as u8).collect();
    let volume = gpu.upload_volume(dims, VoxelType::U8, &bytes).unwrap();
    assert_eq!((volume.dims(), volume.voxel_type()), (dims, VoxelType::U8));
    let value = |x, y| bytes[voxel(dims, x, y)] as f32 / 255.0;
    // Not a multiple of the workgroup; then again at the same size (cached targets); then 1x1.
    let first = check_probe(&gpu, &pipeline, &volume, [13, 7], value);
    let again = check_probe(&gpu, &pipeline, &volume, [13, 7], value);
    assert_eq!(first.device_bytes, again.device_bytes);
    check_probe(&gpu, &pipeline, &volume, [1, 1], value);
    let ms = first.gpu_ms.expect("lavapipe has timestamps");
    assert!(ms.is_finite() && ms >= 0.0, "gpu_ms = {ms}");
    assert_no_validation_errors(&gpu);
}

/// Uploads in chunks fill every texel: whole slices where they fit the
/// staging buffer, rows of one slice where not, and a last partial chunk.
#[test]
fn chunked_uploads_fill_every_texel() {
    use resources::{chunks, Chunk};
    let extent = |width, height, depth| vk::Extent3D {
        width,
        height,
        depth,
    };
    // 4x3 rows of 4 bytes: 12 bytes a slice.
    let slices = chunks(extent(4, 3, 5), 4, 24);
    let chunk = |z, depth, y, rows| Chunk { z, depth, y, rows };
    assert_eq!(
        slices,
        [chunk(0, 2, 0, 3), chunk(2, 2, 0, 3), chunk(4, 1, 0, 3)]
    );
    let rows = chunks(extent(4, 3, 2), 4, 8);
    let expected = [
        chunk(0, 1, 0, 2),
        chunk(0, 1, 2, 1),
        chunk(1, 1, 0, 2),
        chunk(1, 1, 2, 1),
    ];
    assert_eq!(rows, expected);
    // A row larger than the staging buffer still goes whole.
    assert_eq!(chunks(extent(4, 1, 1), 4, 1), [chunk(0, 1, 0, 1)]);

    let gpu = gpu();
    let pipeline = gpu
        .pipeline(&spirv(PROBE_R8), &[(0, 8), (1, 8)], [8, 8])
        .unwrap();
    let dims = [4, 3, 2];
    let bytes: Vec<u8> = (0..24).map(|i| (i * 10 + 3) as u8).collect();
    let value = |x, y| bytes[voxel(dims, x, y)] as f32 / 255.0;
    for staging in [24, 12, 8, 4, 1] {
        let volume = gpu.upload_volume(dims, VoxelType::U8, &[0; 24]).unwrap();
        let ctx = &gpu.ctx;
        let mut state = gpu.state();
        resources::upload_chunked(
            ctx,
            &mut state.commands,
            &volume.image,
            &bytes,
            "volume",
            staging,
        )
        .unwrap();
        drop(state);
        check_probe(&gpu, &pipeline, &volume, [13, 7], value);
    }
    assert_no_validation_errors(&gpu);
}

/// A frame plan's rectangle is dispatched and the rest of the image is the
/// fill with 0 samples; with nothing to render no dispatch runs at all. (The
/// probe ignores the tile's pixel offset, so its one 8x8 workgroup writes
/// columns 0..8, whatever the rectangle's width.)
#[test]
fn a_plan_renders_its_rectangle_and_clears_the_rest() {
    let gpu = gpu();
    let pipeline = gpu
        .pipeline(&spirv(PROBE_R8), &[(0, 8), (1, 8)], [8, 8])
        .unwrap();
    let volume = gpu.upload_volume([1, 1, 1], VoxelType::U8, &[255]).unwrap();
    let table = gpu.upload_table(&ramp_table(5)).unwrap();
    let size = [13, 7];
    let fill = [0.25, 0.5, 0.75, 0.0];
    let render = |rect| {
        let inputs = FrameInputs {
            volume: &volume,
            table: &table,
            empty_space: None,
            clear_cells: None,
        };
        let plan = FramePlan {
            rect,
            fill,
            ..FramePlan::whole(size)
        };
        gpu.dispatch_tiled(&pipeline, inputs, &uniforms(size[0], 0), size, plan)
    };

    let nothing = render(PixelRect::EMPTY).unwrap();
    assert_eq!(nothing.tiles, 0);
    assert!(nothing.pixels.iter().all(|&p| p == fill));
    assert!(nothing.sample_counts.iter().all(|&n| n == 0));
    assert!(nothing.gpu_ms.is_some(), "the clear is timed");

    let part = render(PixelRect {
        x: [0, 5],
        y: [0, 7],
    })
    .unwrap();
    assert_eq!(part.tiles, 1);
    for (i, (&p, &n)) in part.pixels.iter().zip(&part.sample_counts).enumerate() {
        let (x, y) = (i as u32 % size[0], i as u32 / size[0]);
        if x < 8 {
            assert_eq!(
                (p[2], p[3], n),
                (x as f32, y as f32, x + 1000 * y),
                "({x}, {y})"
            );
        } else {
            assert_eq!((p, n), (fill, 0), "({x}, {y})");
        }
    }

    let outside = render(PixelRect {
        x: [0, 14],
        y: [0, 7],
    });
    assert!(matches!(outside, Err(Error::Input(_))));
    assert_no_validation_errors(&gpu);
}

#[test]
fn probe_u16_and_f32() {
    let gpu = gpu();
    let dims = [3, 2, 1];
    let u16s: [u16; 6] = [0, 1, 65535, 32768, 1000, 20000];
    let bytes: Vec<u8> = u16s.iter().flat_map(|v| v.to_le_bytes()).collect();
    let pipeline = gpu
        .pipeline(&spirv(PROBE_R16), &[(0, 4), (1, 2)], [4, 2])
        .unwrap();
    let volume = gpu.upload_volume(dims, VoxelType::U16, &bytes).unwrap();
    let unorm = |x, y| u16s[voxel(dims, x, y)] as f32 / 65535.0;
    let table = gpu.upload_table(&ramp_table(5)).unwrap();
    let frame = gpu
        .dispatch(&pipeline, &volume, &table, &uniforms(5, 7), [5, 4])
        .unwrap();
    for (i, (p, &n)) in frame.pixels.iter().zip(&frame.sample_counts).enumerate() {
        let (x, y) = (i as u32 % 5, i as u32 / 5);
        assert!(
            (p[0] - unorm(x, y)).abs() < UNORM_ROUNDING,
            "u16 pixel ({x}, {y}) = {p:?}"
        );
        assert_eq!(n, x + 1000 * y + 7, "uniform bias arrives");
    }

    let dims = [3, 2, 2];
    let floats: [f32; 12] = [
        -1.5, 0.0, 0.25, 1e6, 3.0, 0.125, 7.0, -0.0, 2.5, 9.0, 1e-3, 4.0,
    ];
    let bytes: Vec<u8> = floats.iter().flat_map(|v| v.to_le_bytes()).collect();
    let pipeline = gpu
        .pipeline(&spirv(PROBE_R32F), &[(0, 16), (1, 16)], [16, 16])
        .unwrap();
    let volume = gpu.upload_volume(dims, VoxelType::F32, &bytes).unwrap();
    let value = |x, y| floats[voxel(dims, x, y)];
    check_probe(&gpu, &pipeline, &volume, [17, 3], value);
    assert_no_validation_errors(&gpu);
}

#[test]
fn lists_devices_and_selects() {
    let devices = list_devices().unwrap();
    assert!(!devices.is_empty());
    for (i, d) in devices.iter().enumerate() {
        assert_eq!(d.index, i);
        assert!(super::DEVICE_TYPE_PREFERENCE.contains(&d.device_type.as_str()));
        assert_eq!(d.api_version.split('.').count(), 3, "{}", d.api_version);
    }
    // By index and by a case-changed substring of the name: the same device.
    let first = &devices[0];
    let by_name = GpuOptions {
        device: Some(DeviceSelector::Name(first.name[..3].to_uppercase())),
        validation: crate::testing::validation(),
        ..Default::default()
    };
    let gpu = Gpu::new(&by_name).unwrap();
    assert_eq!(gpu.info().name, first.name);
    assert_no_validation_errors(&gpu);
    let by_index = GpuOptions {
        device: Some(DeviceSelector::Index(0)),
        ..by_name
    };
    assert_eq!(Gpu::new(&by_index).unwrap().info(), first);

    let bad = GpuOptions {
        device: Some(DeviceSelector::Name("no such device xyz".into())),
        validation: Validation::Off,
        ..Default::default()
    };
    match Gpu::new(&bad) {
        Err(Error::NoDevice(msg)) => assert!(msg.contains(&first.name), "{msg}"),
        other => panic!(
            "expected NoDevice, got {:?}",
            other.map(|g| g.info().clone())
        ),
    }
    let bad = GpuOptions {
        device: Some(DeviceSelector::Index(devices.len())),
        validation: Validation::Off,
        ..Default::default()
    };
    assert!(matches!(Gpu::new(&bad), Err(Error::NoDevice(_))));
}

#[test]
fn rejects_bad_input_before_allocating() {
    let gpu = gpu();
    let input = |r: Result<VolumeImage>| matches!(r, Err(Error::Input(_)));
    assert!(
        input(gpu.upload_volume([2, 2, 2], VoxelType::U16, &[0; 15])),
        "wrong length"
    );
    assert!(
        input(gpu.upload_volume([0, 2, 2], VoxelType::U8, &[])),
        "zero side"
    );
    let huge = [u32::MAX; 3];
    assert!(
        input(gpu.upload_volume(huge, VoxelType::F32, &[])),
        "overflow"
    );
    match gpu.upload_volume([100_000; 3], VoxelType::U8, &[0; 8]) {
        Err(Error::Unsupported(msg)) => assert!(msg.contains("maxImageDimension3D"), "{msg}"),
        Err(e) => panic!("expected Unsupported, got {e}"),
        Ok(_) => panic!("a 100000^3 volume was accepted"),
    }
    assert!(matches!(
        gpu.upload_table(&[[0.0; 4]]),
        Err(Error::Input(_))
    ));

    let code = spirv(PROBE_R8);
    assert!(
        matches!(gpu.pipeline(&code, &[(0, 4)], [8, 8]), Err(Error::Input(_))),
        "spec != workgroup"
    );
    assert!(
        matches!(gpu.pipeline(&[1, 2, 3], &[], [8, 8]), Err(Error::Input(_))),
        "not SPIR-V"
    );
    assert!(matches!(
        gpu.pipeline(&code, &[], [1 << 20, 1]),
        Err(Error::Unsupported(_))
    ));

    // Workgroup ids may be left out of `spec`.
    let pipeline = gpu.pipeline(&code, &[], [8, 8]).unwrap();
    assert_eq!(pipeline.workgroup(), [8, 8]);
    let volume = gpu.upload_volume([1, 1, 1], VoxelType::U8, &[255]).unwrap();
    let table = gpu.upload_table(&ramp_table(2)).unwrap();
    let frame = |u: &[u8], size| gpu.dispatch(&pipeline, &volume, &table, u, size);
    assert!(matches!(
        frame(&uniforms(1, 0), [0, 4]),
        Err(Error::Input(_))
    ));
    assert!(matches!(frame(&[], [1, 1]), Err(Error::Input(_))));
    // One block past the device's maxUniformBufferRange (lavapipe 64 KiB;
    // RADV and ANV report 4 GiB, more than a test should allocate).
    let range = gpu.info().limits.max_uniform_buffer_range as usize;
    if range < 1 << 28 {
        assert!(matches!(
            frame(&vec![0; range + 16], [1, 1]),
            Err(Error::Unsupported(_))
        ));
    }
    assert!(matches!(
        frame(&uniforms(1, 0), [1 << 20, 1]),
        Err(Error::Unsupported(_))
    ));
    assert_eq!(frame(&uniforms(1, 0), [1, 1]).unwrap().pixels[0][0], 1.0);

    // Handles from another Gpu are refused.
    let other = Gpu::new(&GpuOptions {
        device: None,
        validation: Validation::Off,
        ..Default::default()
    })
    .unwrap();
    let foreign = other.upload_table(&ramp_table(2)).unwrap();
    let r = gpu.dispatch(&pipeline, &volume, &foreign, &uniforms(1, 0), [1, 1]);
    assert!(matches!(r, Err(Error::Input(_))));
    assert_no_validation_errors(&gpu);
}

#[test]
fn handles_outlive_gpu() {
    let gpu = gpu();
    let table = gpu.upload_table(&ramp_table(3)).unwrap();
    drop(gpu); // the device stays until the table goes
    assert_eq!(table.len(), 3);
}

#[test]
fn validation_errors_are_recorded_and_drained() {
    let gpu = gpu();
    if !gpu.validation_enabled() {
        // Nothing records errors, and the invalid call below is not for a bare driver.
        eprintln!(
            "validation_errors_are_recorded_and_drained: validation is off, nothing to check"
        );
        return;
    }
    let d = &gpu.ctx.device;
    // Anisotropy without the samplerAnisotropy feature (never enabled): a benign error.
    let info = vk::SamplerCreateInfo::default()
        .anisotropy_enable(true)
        .max_anisotropy(4.0);
    let sampler = unsafe { d.create_sampler(&info, None) }.unwrap();
    unsafe { d.destroy_sampler(sampler, None) };
    let errors = gpu.take_validation_errors();
    assert!(
        errors.iter().any(|e| e.contains("anisotropyEnable")),
        "{errors:#?}"
    );
    assert_no_validation_errors(&gpu);
}

#[test]
fn teardown_is_clean() {
    // Objects still alive at vkDestroyDevice / vkDestroyInstance are validation errors.
    let gpu = gpu();
    let log = gpu.error_log();
    let pipeline = gpu.pipeline(&spirv(PROBE_R8), &[], [8, 8]).unwrap();
    let volume = gpu.upload_volume([1, 1, 1], VoxelType::U8, &[7]).unwrap();
    let table = gpu.upload_table(&ramp_table(2)).unwrap();
    gpu.dispatch(&pipeline, &volume, &table, &uniforms(2, 0), [2, 2])
        .unwrap();
    drop(gpu); // handles first or last: both orders must be clean
    drop((volume, pipeline));
    drop(table);
    assert_no_errors_in(&log.lock().unwrap());
}

#[test]
fn validation_from_env_value() {
    use std::env::VarError;
    assert_eq!(Validation::from_var(Ok("1".into())), Validation::Required);
    assert_eq!(Validation::from_var(Ok("0".into())), Validation::Off);
    assert_eq!(
        Validation::from_var(Err(VarError::NotPresent)),
        Validation::Auto
    );
    assert_eq!(Validation::from_var(Ok("yes".into())), Validation::Auto);
}

#[test]
fn handles_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<Gpu>();
    check::<VolumeImage>();
    check::<TableImage>();
    check::<Pipeline>();
    check::<Kernel>();
}

const KERNEL_PROBE: &[u8] = include_bytes!("testdata/kernel_probe.spv");

/// The kernel probe's push constants: offset added to every result, element count.
fn kernel_push(offset: f32, count: u32) -> Vec<u8> {
    bytemuck::cast_slice(&[offset.to_bits(), count]).to_vec()
}

/// Runs the probe (results[i] = values[i] * scale + offset for i < count) over
/// 0, 1, 2, ... and checks every output float, the unwritten tail included.
fn check_kernel(gpu: &Gpu, kernel: &Kernel, count: u32, output_floats: usize, scale: f32) {
    let values: Vec<f32> = (0..count).map(|i| i as f32).collect();
    let out = gpu
        .run_kernel(
            kernel,
            bytemuck::cast_slice(&values),
            output_floats * 4,
            &kernel_push(0.5, count),
            count,
        )
        .unwrap();
    assert_eq!(out.bytes.len(), output_floats * 4);
    let results: Vec<f32> = bytemuck::pod_collect_to_vec(&out.bytes);
    for (i, &r) in results.iter().enumerate() {
        let expected = if i < count as usize {
            i as f32 * scale + 0.5
        } else {
            0.0 // zero-initialised, never written
        };
        assert_eq!(r, expected, "result {i} of {count}");
    }
    let ms = out.gpu_ms.expect("lavapipe has timestamps");
    assert!(ms.is_finite() && ms >= 0.0, "gpu_ms = {ms}");
}

#[test]
fn kernel_odd_counts_and_spec_constants() {
    let gpu = gpu();
    let code = spirv(KERNEL_PROBE);
    let kernel = gpu.kernel(&code, &[], 64, 8).unwrap();
    assert_eq!((kernel.workgroup(), kernel.push_constant_bytes()), (64, 8));
    check_kernel(&gpu, &kernel, 1000, 1000, 2.0); // not a multiple of 64
    check_kernel(&gpu, &kernel, 1, 17, 2.0); // one invocation; the rest stays zero
    check_kernel(&gpu, &kernel, 1000, 1000, 2.0); // again: the descriptor pool is reused

    // Id 1 is the shader's own (SCALE); id 0 may be given if it matches.
    let scaled = gpu.kernel(&code, &[(0, 32), (1, 3f32.to_bits())], 32, 8);
    check_kernel(&gpu, &scaled.unwrap(), 77, 80, 3.0);

    // A ray-caster frame in between: the two interfaces share the descriptor pool.
    let pipeline = gpu.pipeline(&spirv(PROBE_R8), &[], [8, 8]).unwrap();
    let volume = gpu.upload_volume([1, 1, 1], VoxelType::U8, &[255]).unwrap();
    let table = gpu.upload_table(&ramp_table(2)).unwrap();
    gpu.dispatch(&pipeline, &volume, &table, &uniforms(1, 0), [1, 1])
        .unwrap();
    check_kernel(&gpu, &kernel, 65, 65, 2.0);
    assert_no_validation_errors(&gpu);
}

#[test]
fn kernel_grid_splits_into_rows() {
    let max = [65535, 65535, 65535];
    assert_eq!(kernel::grid(1000, 64, max).unwrap(), [16, 1]);
    assert_eq!(kernel::grid(1, 64, max).unwrap(), [1, 1]);
    assert_eq!(kernel::grid(65535 * 64, 64, max).unwrap(), [65535, 1]);
    // 78125 groups: two rows of 39063 cover them.
    assert_eq!(kernel::grid(5_000_000, 64, max).unwrap(), [39063, 2]);
    assert!(matches!(
        kernel::grid(u32::MAX, 1, [1000, 1000, 1]),
        Err(Error::Unsupported(_))
    ));
    assert_eq!(
        kernel::grid(u32::MAX, 1, [u32::MAX; 3]).unwrap(),
        [u32::MAX, 1]
    );

    // More groups than one row holds on lavapipe (65535); NVIDIA allows 2^31 - 1 in x.
    let gpu = gpu();
    let kernel = gpu.kernel(&spirv(KERNEL_PROBE), &[], 64, 8).unwrap();
    check_kernel(&gpu, &kernel, 5_000_000, 5_000_000, 2.0);
    assert_no_validation_errors(&gpu);
}

#[test]
fn kernel_rejects_bad_runs_before_allocating() {
    let gpu = gpu();
    let code = spirv(KERNEL_PROBE);
    let input = |r: &Result<Kernel>| matches!(r, Err(Error::Input(_)));
    assert!(input(&gpu.kernel(&code, &[], 0, 8)), "zero workgroup");
    assert!(
        input(&gpu.kernel(&code, &[(0, 32)], 64, 8)),
        "spec != workgroup"
    );
    assert!(
        input(&gpu.kernel(&code, &[], 64, 6)),
        "push not a multiple of 4"
    );
    assert!(input(&gpu.kernel(&[1, 2, 3], &[], 64, 8)), "not SPIR-V");
    let too_many = gpu.ctx.limits.max_push_constants_size + 4;
    assert!(matches!(
        gpu.kernel(&code, &[], 64, too_many),
        Err(Error::Unsupported(_))
    ));
    assert!(matches!(
        gpu.kernel(&code, &[], 1 << 20, 8),
        Err(Error::Unsupported(_))
    ));

    let kernel = gpu.kernel(&code, &[], 64, 8).unwrap();
    let push = kernel_push(0.0, 4);
    let run = |input: &[u8], output_len, push: &[u8], n| {
        gpu.run_kernel(&kernel, input, output_len, push, n)
    };
    let is_input = |r: Result<KernelOutput>| matches!(r, Err(Error::Input(_)));
    assert!(is_input(run(&[0; 16], 16, &push[..4], 4)), "short push");
    assert!(is_input(run(&[0; 16], 16, &[], 4)), "no push");
    assert!(is_input(run(&[], 16, &push, 4)), "empty input");
    assert!(is_input(run(&[0; 16], 0, &push, 4)), "empty output");
    assert!(
        is_input(run(&[0; 15], 16, &push, 4)),
        "input not a multiple of 4"
    );
    assert!(
        is_input(run(&[0; 16], 18, &push, 4)),
        "output not a multiple of 4"
    );
    assert!(is_input(run(&[0; 16], 16, &push, 0)), "no invocations");
    // One past maxStorageBufferRange (rounded to 4 bytes): refused without allocating.
    let range = gpu.ctx.limits.max_storage_buffer_range as usize;
    match run(&[0; 16], (range + 4) & !3, &push, 4) {
        Err(Error::Unsupported(msg)) => assert!(msg.contains("maxStorageBufferRange"), "{msg}"),
        Err(Error::OutOfMemory(_)) => {}
        other => panic!(
            "expected Unsupported, got {:?}",
            other.map(|o| o.bytes.len())
        ),
    }
    // Still usable after the refusals.
    let out = run(bytemuck::cast_slice(&[1f32, 2.0, 3.0, 4.0]), 16, &push, 4).unwrap();
    assert_eq!(
        bytemuck::pod_collect_to_vec::<u8, f32>(&out.bytes),
        [2.0, 4.0, 6.0, 8.0]
    );

    // A kernel from another Gpu is refused.
    let other = Gpu::new(&GpuOptions {
        device: None,
        validation: Validation::Off,
        ..Default::default()
    })
    .unwrap();
    let foreign = other.kernel(&code, &[], 64, 8).unwrap();
    let r = gpu.run_kernel(&foreign, &[0; 16], 16, &push, 4);
    assert!(matches!(r, Err(Error::Input(_))));
    assert_no_validation_errors(&gpu);
}

#[test]
fn kernel_teardown_is_clean() {
    let gpu = gpu();
    let log = gpu.error_log();
    let kernel = gpu.kernel(&spirv(KERNEL_PROBE), &[], 16, 8).unwrap();
    check_kernel(&gpu, &kernel, 20, 20, 2.0);
    drop(gpu); // the kernel keeps the device alive
    drop(kernel);
    assert_no_errors_in(&log.lock().unwrap());
}
