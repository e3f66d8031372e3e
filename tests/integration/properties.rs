//! Invariants of the corrections and of compositing, as property tests on
//! random inputs that include the extremes (0, 1, 1e-7, 1 - 1e-7, tiny and
//! near-one opacities, N = 1, 2 and 64).

use proptest::prelude::*;
use proptest::test_runner::{FileFailurePersistence, RngSeed};
use voxcast::correction::{
    exact_factor, exact_root, polyfit_factor, polyfit_refined_factor, pow_correct, pow_target,
    pow_target_factor, MAX_OVERSAMPLE,
};
use voxcast::cpu::Bound;
use voxcast::transfer::{ControlPoint, TransferFunction};
use voxcast::{Camera, Correction, Projection, Sampling, Scene, Volume, Voxels};

/// A fixed seed keeps CI repeatable; `VOXCAST_PROPTEST_SEED=N` explores other
/// inputs. A failure is saved beside this file, in
/// properties.proptest-regressions, and replayed first from then on: named
/// here, since proptest's default looks for a `main.rs` above the file and
/// would put it in tests/proptest-regressions/ instead.
fn config(cases: u32) -> ProptestConfig {
    let seed = std::env::var("VOXCAST_PROPTEST_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20261212);
    ProptestConfig {
        cases,
        rng_seed: RngSeed::Fixed(seed),
        failure_persistence: Some(Box::new(FileFailurePersistence::WithSource(
            "proptest-regressions",
        ))),
        ..ProptestConfig::default()
    }
}

/// One opacity, drawn mostly from the places where arithmetic breaks.
fn opacity() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(1.0),
        Just(1e-7),
        Just(1.0 - 1e-7),
        Just(1.0 - 1e-3),
        (-30.0f64..-1.0).prop_map(|e| 10f64.powf(e)), // tiny
        (-12.0f64..-1.0).prop_map(|e| 1.0 - 10f64.powf(e)), // near one
        0.0f64..=1.0,
    ]
}

/// A segment: N in 1..=64 (with 1, 2 and 64 often), N opacities.
fn segment() -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        Just(1usize),
        Just(2),
        Just(MAX_OVERSAMPLE as usize),
        1usize..=MAX_OVERSAMPLE as usize
    ]
    .prop_flat_map(|n| prop::collection::vec(opacity(), n))
}

/// F(p) for a target, in f64.
fn residual(a: &[f64], target: f64, p: f64) -> f64 {
    a.iter().map(|&x| 1.0 - p * x).product::<f64>() - target
}

/// The four per-segment factors, in precision f32 and f64.
fn factors_f32(a: &[f32]) -> [f32; 4] {
    let inv_n = 1.0 / a.len() as f32;
    [
        polyfit_factor(a),
        exact_factor(a),
        polyfit_refined_factor(a),
        pow_target_factor(a, inv_n),
    ]
}

/// The largest |p_fast - p_exact| seen for polyfit over 1.4 million random
/// segments weighted to near-opaque ones was 0.495 (N = 8): homogeneous
/// near-opaque segments are the worst case, where the fitted root tends to
/// 1 / (2 - 2^(2 - N)) while the exact one tends to 1, so the gap approaches
/// 1/2 and never reached it. polyfit-refined and pow-target stayed below 0.46.
const FAST_ROOT_BOUND: f64 = 0.5;

proptest! {
    #![proptest_config(config(4000))]

    /// 0 <= p <= 1 and finite, for every method in f32 and f64, and the
    /// composited opacity of the segment stays in [0, 1].
    #[test]
    fn factors_lie_in_the_unit_interval(a in segment()) {
        let a32: Vec<f32> = a.iter().map(|&x| x as f32).collect();
        let inv_n = 1.0 / a.len() as f64;
        let f64s = [polyfit_factor(&a), exact_factor(&a), polyfit_refined_factor(&a), pow_target_factor(&a, inv_n)];
        for p in f64s {
            prop_assert!((0.0..=1.0).contains(&p), "p = {p}");
        }
        for p in factors_f32(&a32) {
            prop_assert!((0.0..=1.0).contains(&p), "p = {p}");
            let opacity = 1.0 - a32.iter().map(|&x| 1.0 - p * x).product::<f32>();
            prop_assert!((0.0..=1.0).contains(&opacity), "opacity = {opacity}");
        }
        for &x in &a32 {
            let corrected = pow_correct(x, 1.0 / a.len() as f32);
            prop_assert!((0.0..=1.0).contains(&corrected), "pow: {corrected}");
        }
    }

    /// The exact root solves F in f64 to 1e-6 (it stops at steps below 1e-12).
    #[test]
    fn exact_root_solves_the_polynomial(a in segment()) {
        let p = exact_factor(&a);
        if a[0] > 0.0 {
            let r = residual(&a, 1.0 - a[0], p);
            prop_assert!(r.abs() <= 1e-6, "F(p) = {r}");
        } else {
            prop_assert_eq!(p, 0.0);
        }
        let target = pow_target(&a, 1.0 / a.len() as f64);
        if target < 1.0 {
            let q = exact_root(&a, target, 1.0 - target);
            prop_assert!(residual(&a, target, q).abs() <= 1e-6);
        }
    }

    /// The fast roots lie within FAST_ROOT_BOUND of the exact roots of their targets.
    #[test]
    fn fast_roots_lie_near_the_exact_ones(a in segment()) {
        let exact = exact_factor(&a);
        prop_assert!((polyfit_factor(&a) - exact).abs() < FAST_ROOT_BOUND);
        prop_assert!((polyfit_refined_factor(&a) - exact).abs() < FAST_ROOT_BOUND);
        let target = pow_target(&a, 1.0 / a.len() as f64);
        let exact_pow = if target < 1.0 { exact_root(&a, target, 1.0 - target) } else { 0.0 };
        prop_assert!((pow_target_factor(&a, 1.0 / a.len() as f64) - exact_pow).abs() < FAST_ROOT_BOUND);
        if a.len() == 2 {
            // F is quadratic: the fit is exact, up to rounding. Compared by the
            // segment opacity each p gives: for tiny opacities F is nearly flat
            // and p itself is ill-conditioned (1e-9 apart at a = [7e-11, 1e-7]).
            let opacity = |p: f64| 1.0 - a.iter().map(|&x| 1.0 - p * x).product::<f64>();
            prop_assert!((opacity(polyfit_factor(&a)) - opacity(exact)).abs() <= 1e-12);
        }
    }
}

/// A random small scene: a 2..6 cube volume of random values, a random
/// transfer function (opacities up to exactly 1), a random view, N, method.
fn scene() -> impl Strategy<Value = Scene> {
    let dims = prop::array::uniform3(2u32..6);
    let tf = prop::collection::vec((0.0f32..=1.0, opacity()), 1..5);
    (
        dims,
        tf,
        -180.0f32..180.0,
        -89.0f32..89.0,
        any::<bool>(),
        1u32..=16,
        0..Correction::ALL.len(),
    )
        .prop_flat_map(|(dims, tf, az, el, persp, n, method)| {
            let count = (dims[0] * dims[1] * dims[2]) as usize;
            (
                prop::collection::vec(prop_oneof![Just(0.0f32), Just(1.0), 0.0f32..=1.0], count),
                Just((dims, tf, az, el, persp, n, method)),
            )
        })
        .prop_map(|(values, (dims, tf, az, el, persp, n, method))| {
            let volume = Volume::new(dims, [1.0; 3], Voxels::F32(values.into())).unwrap();
            let mut points: Vec<ControlPoint> = tf
                .iter()
                .map(|&(x, a)| ControlPoint {
                    x,
                    rgba: [x, 1.0 - x, 0.5, a as f32],
                })
                .collect();
            points.sort_by(|p, q| p.x.total_cmp(&q.x));
            let projection = if persp {
                Projection::Perspective
            } else {
                Projection::Orthographic
            };
            Scene {
                camera: Camera::orbit(volume.extent(), az, el, projection, 7, 5),
                volume,
                transfer: TransferFunction::new(points, [0.0, 1.0]).unwrap(),
                sampling: Sampling {
                    oversample: n,
                    adaptive: None,
                    correction: Correction::ALL[method],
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
        })
}

proptest! {
    #![proptest_config(config(300))]

    /// Along every ray: no NaN or Inf, accumulated opacity in [0, 1] and
    /// non-decreasing, final colour finite.
    #[test]
    fn compositing_stays_bounded_and_monotone(scene in scene()) {
        let bound = Bound::<f32>::new(&scene).unwrap();
        let caster = bound.raycaster();
        for y in 0..scene.camera.height {
            for x in 0..scene.camera.width {
                let mut previous = 0.0f32;
                let mut ok = true;
                let ray = caster.camera_ray([x, y]);
                let (rgba, _, _) = caster.march_observed(&ray, [x, y], |alpha| {
                    ok &= alpha.is_finite() && (0.0..=1.0).contains(&alpha) && alpha >= previous;
                    previous = alpha;
                });
                prop_assert!(ok, "pixel ({x}, {y}): opacity left [0, 1] or decreased");
                prop_assert!(rgba.iter().all(|c| c.is_finite()), "pixel ({x}, {y}): {rgba:?}");
                prop_assert!((0.0..=1.0).contains(&rgba[3]));
            }
        }
    }
}
