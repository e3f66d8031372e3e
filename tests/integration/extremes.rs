//! Numerical stability at the extremes, on the CPU and on the GPU: named
//! segments through the shader's own correction functions (the bench), and
//! named scenes through the whole ray caster. No case may produce NaN, Inf,
//! a panic or a validation error, and GPU and CPU must agree.

use crate::common::{self, bounds};
use voxcast::correction::MAX_OVERSAMPLE;
use voxcast::correction_bench::{run_cpu, run_gpu, segment_methods, BenchResult};
use voxcast::gpu::Gpu;
use voxcast::gpu_check::extremes::{
    along_the_faces, blue_to_opaque_red, checkerboard, constant_tf, grazing, orbit, scene_with,
};
use voxcast::metrics::difference;
use voxcast::transfer::TransferFunction;
use voxcast::{cpu, gpu, Correction, Sampling, Scene, Volume, Voxels};

/// N values the bench covers: 1, 2, the foundation's factors and the largest.
const BENCH_FACTORS: [u32; 8] = [1, 2, 3, 5, 8, 16, 32, MAX_OVERSAMPLE];

/// GPU against CPU on one segment. lavapipe rounds like the CPU except in
/// pow, sqrt and division (about 1 ulp). A difference in p matters as the
/// difference it makes to the segment's opacity, so each method's two factors
/// are compared by the opacity each gives, evaluated in f64: where F is flat in
/// p (opacities ~1e-7, where F is all rounding noise, or a near-multiple root
/// in a homogeneous, nearly opaque segment) p itself is ill-conditioned and may
/// differ a lot (pow-target at [1e-7, 1e-7]: p = 0.5 on the CPU, 0.75 on
/// lavapipe) while the image cannot tell. The worst cases are printed by the
/// random test; the bound leaves headroom over them.
const OPACITY_TOLERANCE: f64 = 1e-5;

/// The opacity a segment composites to with factor p, in f64.
fn opacity_f64(a: &[f32], p: f32) -> f64 {
    1.0 - a
        .iter()
        .map(|&x| 1.0 - p as f64 * x as f64)
        .product::<f64>()
}

/// Named segments for N slots (cases shorter than N are partial segments).
fn named_segments(n: usize) -> Vec<(&'static str, Vec<f32>)> {
    let fill = |first: f32, rest: f32| {
        let mut v = vec![rest; n];
        v[0] = first;
        v
    };
    let alternating: Vec<f32> = (0..n).map(|s| (s % 2) as f32).collect();
    let mut cases = vec![
        ("opacity 0 everywhere", vec![0.0; n]),
        ("opacity 1 everywhere", vec![1.0; n]),
        ("unit opacity 0, later samples > 0", fill(0.0, 0.6)),
        ("unit opacity 0, later samples 1", fill(0.0, 1.0)),
        ("unit opacity 1, later samples 0", fill(1.0, 0.0)),
        ("unit opacity 1, later samples 0.5", fill(1.0, 0.5)),
        ("opacity 1e-7 everywhere", vec![1e-7; n]),
        (
            "opacity 1 - 1e-7 everywhere (two fitted roots in [0, 1])",
            vec![1.0 - 1e-7; n],
        ),
        ("unit 1e-7, later 0.9", fill(1e-7, 0.9)),
        ("unit 1 - 1e-7, later 0", fill(1.0 - 1e-7, 0.0)),
        ("unit 1 - 1e-7, later 1e-7", fill(1.0 - 1e-7, 1e-7)),
        ("mixed 0 / 1 (checkerboard)", alternating.clone()),
        ("mixed 1 / 0", alternating.iter().map(|a| 1.0 - a).collect()),
        (
            "opacity 1 - 1e-3 everywhere (products underflow at large N)",
            vec![1.0 - 1e-3; n],
        ),
        (
            "tiny opacities: F nearly linear (leading coefficient ~ 0)",
            vec![1e-4; n],
        ),
        ("near double root: homogeneous 0.999", vec![0.999; n]),
        ("moderate homogeneous 0.3", vec![0.3; n]),
        (
            "rising ramp",
            (0..n).map(|s| (s + 1) as f32 / n as f32).collect(),
        ),
        (
            "falling ramp",
            (0..n).map(|s| 1.0 - s as f32 / n as f32).collect(),
        ),
        ("single sample (a partial last segment)", vec![0.37]),
        ("unit sample only, opaque", vec![1.0]),
    ];
    if n > 2 {
        cases.push(("partial segment of two samples", vec![0.3, 0.6]));
    }
    cases
}

/// A deterministic pseudo-random segment generator (xorshift), mixing extremes.
fn random_segments(n: usize, count: usize, mut seed: u64) -> Vec<Vec<f32>> {
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..count)
        .map(|_| {
            let len = if next() < 0.2 {
                1 + (next() * n as f32) as usize % n
            } else {
                n
            };
            (0..len)
                .map(|_| match (next() * 8.0) as u32 {
                    0 => 0.0,
                    1 => 1.0,
                    2 => 1e-7,
                    3 => 1.0 - 1e-7,
                    4 => 1.0 - next() * 1e-3,
                    _ => next(),
                })
                .collect()
        })
        .collect()
}

fn assert_sane(label: &str, r: &BenchResult) {
    for (i, p) in r.factor.iter().enumerate() {
        assert!(
            (0.0..=1.0).contains(p),
            "{label}: {} p = {p}",
            segment_methods()[i]
        );
    }
    for &a in &r.opacity {
        assert!((0.0..=1.0).contains(&a), "{label}: opacity {a}");
    }
}

/// Returns the largest |dp| and the largest opacity difference.
fn assert_agree(label: &str, a: &[f32], g: &BenchResult, c: &BenchResult) -> (f32, f64) {
    assert_sane(&format!("{label} (GPU)"), g);
    assert_sane(&format!("{label} (CPU)"), c);
    let mut worst = (0.0f32, 0.0f64);
    for (method, (&pg, &pc)) in segment_methods().iter().zip(g.factor.iter().zip(&c.factor)) {
        let d = (opacity_f64(a, pg) - opacity_f64(a, pc)).abs();
        assert!(
            d <= OPACITY_TOLERANCE,
            "{label}: {method} p GPU {pg} CPU {pc}"
        );
        worst.0 = worst.0.max((pg - pc).abs());
        worst.1 = worst.1.max(d);
    }
    for i in 0..6 {
        let d = (g.opacity[i] as f64 - c.opacity[i] as f64).abs();
        assert!(
            d <= OPACITY_TOLERANCE,
            "{label}: opacity {i} GPU {} CPU {}",
            g.opacity[i],
            c.opacity[i]
        );
        worst.1 = worst.1.max(d);
    }
    worst
}

fn bench_both(gpu: &Gpu, n: u32, cases: &[Vec<f32>]) -> (Vec<BenchResult>, Vec<BenchResult>) {
    let on_gpu = run_gpu(gpu, n, cases).unwrap();
    common::assert_no_validation_errors(gpu);
    (on_gpu, run_cpu(n, cases).unwrap())
}

#[test]
fn named_segments_through_the_shader_functions() {
    let gpu = common::gpu();
    for n in BENCH_FACTORS {
        let named = named_segments(n as usize);
        let cases: Vec<Vec<f32>> = named.iter().map(|(_, a)| a.clone()).collect();
        let (on_gpu, on_cpu) = bench_both(&gpu, n, &cases);
        for (((name, a), g), c) in named.iter().zip(&on_gpu).zip(&on_cpu) {
            let label = format!("N={n} {name}");
            assert_agree(&label, a, g, c);
            // What each named case must give (CPU and GPU alike).
            for r in [g, c] {
                // The factors of polyfit, exact, polyfit-refined and pow-target.
                let [polyfit, exact, newton, pow_target, ..] = r.factor[..] else {
                    panic!("{label}: {} factors", r.factor.len());
                };
                let [none, pow, ..] = r.opacity[..] else {
                    panic!("{label}: {} opacities", r.opacity.len());
                };
                if a.iter().all(|&x| x == 0.0) {
                    assert!(
                        r.opacity.iter().all(|&o| o == 0.0),
                        "{label}: {:?}",
                        r.opacity
                    );
                }
                if a[0] == 0.0 {
                    assert_eq!(
                        [polyfit, exact, newton],
                        [0.0; 3],
                        "{label}: the paper's target is met by p = 0"
                    );
                    // pow-target keeps what the other samples hold: most of the pow
                    // segment opacity (all of it but its fit error, which fit-error
                    // measures: 0.53 against 0.55 at N = 8 here).
                    assert!(
                        r.opacity[5] >= 0.9 * pow,
                        "{label}: pow-target {} vs pow {pow}",
                        r.opacity[5]
                    );
                }
                if a[0] == 1.0 {
                    assert_eq!([polyfit, exact, newton], [1.0; 3], "{label}");
                    assert_eq!(r.opacity[2..5], [1.0; 3], "{label}");
                }
                if a.contains(&1.0) {
                    assert_eq!(none, 1.0, "{label}");
                    assert_eq!(
                        pow_target, 1.0,
                        "{label}: a sample of opacity 1 makes the pow target 0"
                    );
                }
                if (n == 1 || a.len() == 1) && a[0] > 0.0 {
                    assert_eq!(
                        [polyfit, exact, newton],
                        [1.0; 3],
                        "{label}: a lone sample keeps its opacity"
                    );
                }
                if n == 2 {
                    // F is quadratic: the fit is exact (to rounding, in opacity).
                    let d = (opacity_f64(a, polyfit) - opacity_f64(a, exact)).abs();
                    assert!(d <= bounds::QUADRATIC_FIT_F32, "{label}");
                }
                // The per-segment methods reproduce their targets' opacity: the
                // unit opacity (paper) to within the fit's error.
                if a[0] > 0.0 && a.len() == n as usize {
                    assert!(
                        (r.opacity[3] - a[0]).abs() <= 1e-5,
                        "{label}: exact composites {} for unit {}",
                        r.opacity[3],
                        a[0]
                    );
                }
            }
        }
    }
}

#[test]
fn thousands_of_random_segments_agree_on_gpu_and_cpu() {
    let gpu = common::gpu();
    let mut worst = [0.0f64; 2];
    for (i, n) in BENCH_FACTORS.into_iter().enumerate() {
        let cases = random_segments(n as usize, 4000, 0x9e3779b97f4a7c15 ^ i as u64);
        let (on_gpu, on_cpu) = bench_both(&gpu, n, &cases);
        for (k, (g, c)) in on_gpu.iter().zip(&on_cpu).enumerate() {
            let (dp, da) = assert_agree(
                &format!("N={n} random case {k} {:?}", cases[k]),
                &cases[k],
                g,
                c,
            );
            worst[0] = worst[0].max(dp as f64);
            worst[1] = worst[1].max(da);
        }
    }
    println!(
        "worst |p GPU - p CPU| {:.3e}; worst opacity difference {:.3e}",
        worst[0], worst[1]
    );
}

// ---- whole scenes -------------------------------------------------------

/// A transfer function with one opacity and colour everywhere.
/// Renders on GPU and CPU for every correction at the given N's, checks for
/// NaN/Inf and agreement, and returns the GPU frames for extra checks.
fn render_everywhere(
    gpu: &Gpu,
    label: &str,
    make: impl Fn(u32, Correction) -> Scene,
    factors: &[u32],
) -> Vec<(Scene, voxcast::gpu::raycast::GpuFrame)> {
    let mut frames = Vec::new();
    for &n in factors {
        for correction in Correction::ALL {
            let scene = make(n, correction);
            let g = gpu::raycast::render(gpu, &scene).unwrap();
            common::assert_no_validation_errors(gpu);
            let c = cpu::render::<f32>(&scene).unwrap();
            for (who, image) in [("GPU", &g.image), ("CPU", &c.image)] {
                assert!(
                    image.pixels.iter().flatten().all(|v| v.is_finite() && (0.0..=1.0).contains(v)),
                    "{label} N={n} {correction}: {who} image has a value outside [0, 1] or not finite"
                );
            }
            let d = difference(&g.image, &c.image).unwrap();
            // Differences beyond the foundation's bounds come only from rays that
            // stop at different segments (early termination); none expected here.
            assert!(
                bounds::ANY_DEVICE.admits(&d),
                "{label} N={n} {correction}: {d:?}"
            );
            frames.push((scene, g));
        }
    }
    frames
}

#[test]
fn transparent_volume_shows_only_the_background() {
    let gpu = common::gpu();
    let volume = checkerboard(6);
    let frames = render_everywhere(
        &gpu,
        "opacity 0",
        |n, c| {
            let mut cam = orbit(&volume, 9, 7);
            cam.background = [0.25, 0.5, 0.75];
            scene_with(volume.clone(), constant_tf(0.0), n, c, cam)
        },
        &[1, 5, 64],
    );
    for (_, frame) in frames {
        assert!(frame
            .image
            .pixels
            .iter()
            .all(|p| *p == [0.25, 0.5, 0.75, 0.0]));
    }
}

#[test]
fn opaque_volume_and_transfer_function_with_opacity_one() {
    let gpu = common::gpu();
    let volume = checkerboard(6);
    let frames = render_everywhere(
        &gpu,
        "opacity 1",
        |n, c| scene_with(volume.clone(), constant_tf(1.0), n, c, orbit(&volume, 9, 7)),
        &[1, 2, 16, 64],
    );
    for (scene, frame) in frames {
        let (correction, n) = (scene.sampling.correction, scene.sampling.oversample);
        for (p, &samples) in frame.image.pixels.iter().zip(&frame.sample_counts) {
            if correction.is_preintegrated() {
                // The first interval is opaque: the ray stops after the segment
                // of its second sample (the second segment at N = 1). A ray of
                // one sample composites only the interval to its exit, which
                // may be of length 0.
                if samples > 1 {
                    assert_eq!(p[3], 1.0, "{correction}");
                }
                assert!(samples <= n.max(2), "{correction} x{n}: {samples}");
            } else if samples > 0 {
                // The first sample is opaque: every method composites opacity 1
                // there (pow: 1 - 0^(1/N) = 1) and the ray stops after its segment.
                assert_eq!(p[3], 1.0, "{correction}");
                assert!(samples <= n);
            }
        }
    }
}

#[test]
fn checkerboard_of_transparent_and_opaque_voxels() {
    let gpu = common::gpu();
    let volume = checkerboard(8);
    let tf = blue_to_opaque_red();
    render_everywhere(
        &gpu,
        "checkerboard",
        |n, c| scene_with(volume.clone(), tf.clone(), n, c, orbit(&volume, 11, 9)),
        &[1, 3, 8, 64],
    );
}

#[test]
fn tiny_and_nearly_one_opacities() {
    let gpu = common::gpu();
    let volume = voxcast::volume::marschner_lobb(12).unwrap();
    for opacity in [1e-7, 1.0 - 1e-7, 1.0 - 1e-3] {
        render_everywhere(
            &gpu,
            &format!("opacity {opacity}"),
            |n, c| {
                let mut scene = scene_with(
                    volume.clone(),
                    constant_tf(opacity),
                    n,
                    c,
                    orbit(&volume, 9, 7),
                );
                scene.sampling.termination = Sampling::NO_TERMINATION;
                scene
            },
            &[2, 64],
        );
    }
}

#[test]
fn rays_that_miss_graze_and_run_along_the_box_faces() {
    let gpu = common::gpu();
    // An 8^3 box (extent 7, faces at +-3.5) seen along -x, orthographic, 16x16
    // pixels over a 16-unit view: pixel centres at y, z = -7.5 .. 7.5 in steps
    // of 1, all exact in f32. Pixels 4 and 11 on each axis run exactly along
    // the faces (and edges), on rays parallel to the slabs they lie on; those
    // outside them miss.
    let volume = checkerboard(8);
    let make = |n, c| {
        scene_with(
            volume.clone(),
            constant_tf(0.5),
            n,
            c,
            along_the_faces(&volume),
        )
    };
    let frames = render_everywhere(&gpu, "box faces", make, &[1, 5]);
    for (_, frame) in frames {
        for y in 0..16 {
            for x in 0..16 {
                let i = (y * 16 + x) as usize;
                let inside = (4..=11).contains(&x) && (4..=11).contains(&y);
                assert_eq!(
                    frame.sample_counts[i] > 0,
                    inside,
                    "pixel ({x}, {y}): {} samples",
                    frame.sample_counts[i]
                );
                if !inside {
                    assert_eq!(frame.image.pixels[i], [0.1, 0.1, 0.1, 0.0]);
                }
            }
        }
    }
    // Grazing: perspective rays that clip the box's silhouette, in and out
    // within one voxel length, still take their unit sample and nothing breaks.
    let grazing = render_everywhere(
        &gpu,
        "grazing",
        |n, c| scene_with(volume.clone(), constant_tf(0.5), n, c, grazing(&volume)),
        &[1, 16],
    );
    // At N = 16 a ray that stays less than a voxel length in the box takes
    // 1..=15 samples (one partial segment): some must.
    let short_rays = grazing
        .iter()
        .filter(|(scene, _)| scene.sampling.oversample == 16)
        .flat_map(|(_, frame)| frame.sample_counts.iter())
        .filter(|&&s| (1..16).contains(&s))
        .count();
    assert!(short_rays > 0, "no ray grazed the box");
}

#[test]
fn odd_image_sizes() {
    let gpu = common::gpu();
    let volume = voxcast::volume::marschner_lobb(10).unwrap();
    for (w, h) in [(1, 1), (1, 17), (9, 1), (13, 7), (65, 3)] {
        render_everywhere(
            &gpu,
            &format!("{w}x{h}"),
            |n, c| {
                let tf = TransferFunction::preset("rings", [0.0, 1.0]).unwrap();
                scene_with(volume.clone(), tf, n, c, orbit(&volume, w, h))
            },
            &[3],
        );
    }
}

#[test]
fn non_finite_float_voxels_are_refused_at_load() {
    for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
        let mut values = vec![0.5f32; 8];
        values[5] = bad;
        let error = Volume::new([2, 2, 2], [1.0; 3], Voxels::F32(values.into()))
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("non-finite") && error.contains("index 5"),
            "{error}"
        );
    }
}
