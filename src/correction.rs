//! Every opacity correction, as plain functions. Each one is mirrored in
//! `shaders/correction.glsl`: keep the two in sync, line by line and in the
//! same order of operations.
//!
//! With N samples per voxel length, compositing the transfer function's
//! opacity (defined for one voxel length) at every sample over-composites.
//!
//! - `none`: no correction, the reference point for cost.
//! - `pow`: Lacroute / Lichtenbelt, `a' = 1 - (1 - a)^(1/N)` per sample.
//! - `table`: the same formula baked into the transfer-function table once
//!   per N on the host (VTK's way; no per-sample cost, but the table's linear
//!   interpolation then interpolates corrected opacities).
//! - `polyfit`: Lee & Newman. Per segment of samples `a_1..a_m` (one voxel
//!   length, `a_1` the unit sample), one factor `p` with
//!   `prod (1 - p a_s) = 1 - a_1`, from a quadratic fit of that polynomial.
//! - `exact`: the same `p`, but the true root (Newton inside bisection).
//! - `polyfit-refined`: polyfit's root refined by one step on the true
//!   polynomial: the root of the quadratic with its value and slope at the
//!   fitted root and its value at 0 (one more pass, one sqrt; no pow/exp/log).
//! - `pow-target`: one `p` per segment aimed at the pow correction's segment
//!   transmittance `(prod (1 - a_s))^(1/N)` (one pow per segment instead of N),
//!   so a segment with a transparent unit sample does not vanish.
//!
//! At N = 1 every correction is the identity: no arithmetic is applied, so all
//! of them give the `none` image bit for bit.

use crate::cpu::real::{Real, V3};

/// The largest oversampling factor of the per-segment corrections, which keep
/// a segment's samples in an array. Keep in sync with shaders/correction.glsl (MAX_OVERSAMPLE).
pub const MAX_OVERSAMPLE: u32 = 64;

/// The largest oversampling factor of the per-sample corrections (none, pow,
/// table), used for converged references.
pub const MAX_OVERSAMPLE_PER_SAMPLE: u32 = 1024;

/// `exact` gives up after this many steps. Keep in sync with shaders/correction.glsl.
pub const EXACT_MAX_ITERATIONS: usize = 64;

/// An opacity correction method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Correction {
    /// The transfer function's opacity at every sample.
    None,
    /// `1 - (1 - a)^(1/N)` per sample, in the shader.
    Pow,
    /// `1 - (1 - a)^(1/N)` baked into the transfer-function table on the host.
    Table,
    /// Lee & Newman: one factor per voxel segment from a quadratic fit.
    Polyfit,
    /// One factor per voxel segment, the true root (Newton + bisection).
    Exact,
    /// The paper's target and fit, refined by one step on the true polynomial.
    PolyfitRefined,
    /// The pow correction's segment transmittance as the target (one pow per
    /// segment), the fit and one refining step.
    PowTarget,
}

impl Correction {
    /// Every method, in the order reports list them.
    pub const ALL: [Correction; 7] = [
        Correction::None,
        Correction::Pow,
        Correction::Table,
        Correction::Polyfit,
        Correction::Exact,
        Correction::PolyfitRefined,
        Correction::PowTarget,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Correction::None => "none",
            Correction::Pow => "pow",
            Correction::Table => "table",
            Correction::Polyfit => "polyfit",
            Correction::Exact => "exact",
            Correction::PolyfitRefined => "polyfit-refined",
            Correction::PowTarget => "pow-target",
        }
    }

    /// The value of the shaders' CORRECTION (a `#define` in the ray caster, a
    /// run-time value in the correction bench).
    /// Keep in sync with shaders/correction.glsl (CORRECTION_*).
    pub fn shader_code(self) -> u32 {
        match self {
            Correction::None => 0,
            Correction::Pow => 1,
            Correction::Table => 2,
            Correction::Polyfit => 3,
            Correction::Exact => 4,
            Correction::PolyfitRefined => 5,
            Correction::PowTarget => 6,
        }
    }

    /// Whether the method solves for the paper's target `1 - a_u`, under which
    /// a segment whose unit sample is transparent composites nothing (p = 0).
    pub fn has_unit_target(self) -> bool {
        matches!(
            self,
            Correction::Polyfit | Correction::Exact | Correction::PolyfitRefined
        )
    }

    /// Whether the method corrects per voxel segment (needs a segment's samples first).
    pub fn is_per_segment(self) -> bool {
        matches!(
            self,
            Correction::Polyfit
                | Correction::Exact
                | Correction::PolyfitRefined
                | Correction::PowTarget
        )
    }
}

impl std::fmt::Display for Correction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Lacroute / Lichtenbelt: one of n equal sub-steps of a homogeneous voxel
/// length with opacity `a`; `inv_n = 1 / n`.
pub fn pow_correct<R: Real>(a: R, inv_n: R) -> R {
    R::one() - (R::one() - a).powf(inv_n)
}

// Every per-segment correction solves, for one segment's opacities `a`
// (`a[0]` the unit sample), for one factor p in [0, 1]:
//     F(p) = prod_s (1 - p a[s]) - target = 0,
// and composites every sample with opacity p a[s]. F(0) = 1 - target = f0 > 0
// and F(1) <= 0; F is convex and decreasing on [0, 1], so the root is unique.

/// The paper's fast approximation of the root: the quadratic through
/// F(0) = `f0`, F(1/2), F(1), solved in the cancellation-free form.
pub fn fitted_root<R: Real>(a: &[R], target: R, f0: R) -> R {
    let (one, half) = (R::one(), R::of(0.5));
    let mut half_product = one;
    let mut full_product = one;
    for &a_s in a {
        half_product = half_product * (one - half * a_s);
        full_product = full_product * (one - a_s);
    }
    quadratic_root(f0, half_product - target, full_product - target)
}

/// The root in [0, 1] of the quadratic through (0, f0), (1/2, fh), (1, f1).
pub fn quadratic_root<R: Real>(f0: R, fh: R, f1: R) -> R {
    let (two, three, four) = (R::of(2.0), R::of(3.0), R::of(4.0));
    if f1 >= R::zero() {
        return R::one(); // p = 1 is an exact root (a sample of opacity 1, or nothing to correct)
    }
    // Q(p) = qa p^2 + qb p + qc through the three points, with the
    // discriminant qb^2 - 4 qa qc written as (f0 + f1 - 4 fh)^2 - 4 f0 f1: a sum
    // of non-negative terms (f0 > 0 > f1), free of cancellation.
    let qb = four * fh - three * f0 - f1;
    let qc = f0;
    let spread = f0 + f1 - four * fh;
    let disc = spread * spread - four * f0 * f1;
    // Q(0) > 0 > Q(1): the root in (0, 1) is the smaller one, 2 qc / (-qb + sqrt(disc)).
    clamp01(two * qc / (disc.sqrt() - qb))
}

/// F(p) and F'(p) in one pass over the segment, by the product rule.
pub fn residual_and_slope<R: Real>(a: &[R], target: R, p: R) -> (R, R) {
    let mut f = R::one();
    let mut df = R::zero();
    for &a_s in a {
        let factor = R::one() - p * a_s;
        df = df * factor - a_s * f;
        f = f * factor;
    }
    (f - target, df)
}

/// One step from p towards the true root: the root next to p of the quadratic
/// with F's value and slope at p and its value `f0` at 0 (Newton where that
/// quadratic has no root). None where |F(p)| is within F's rounding error,
/// about `a.len() * eps * (target + |F'|)`, where the step would follow noise.
// `!(df < 0)` as in the shader: a NaN slope must take the early return too.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn refine_root<R: Real>(a: &[R], target: R, f0: R, p: R) -> R {
    let (f, df) = residual_and_slope(a, target, p);
    if f.abs() <= R::of_int(a.len() as i64) * R::epsilon() * (target - df) || !(df < R::zero()) {
        return p; // at the root as far as F can tell, or F flat: nothing to refine
    }
    let c = (f0 - f + df * p) / (p * p);
    let disc = df * df - R::of(4.0) * c * f;
    let h = if disc >= R::zero() {
        -R::of(2.0) * f / (df - disc.sqrt())
    } else {
        -f / df
    };
    clamp01(p + h)
}

/// The true root: Newton from the fitted root inside a bisection bracket
/// (bisecting when Newton leaves the bracket or does not halve the previous
/// step); stops when a step is below `R::EXACT_TOLERANCE`.
pub fn exact_root<R: Real>(a: &[R], target: R, f0: R) -> R {
    let one = R::one();
    let half = R::of(0.5);
    let mut full_product = one;
    for &a_s in a {
        full_product = full_product * (one - a_s);
    }
    if full_product - target >= R::zero() {
        return one;
    }
    let mut lo = R::zero();
    let mut hi = one;
    let mut p = fitted_root(a, target, f0);
    let mut last_step = one;
    for _ in 0..EXACT_MAX_ITERATIONS {
        let (f, df) = residual_and_slope(a, target, p);
        if f == R::zero() {
            break;
        }
        if f > R::zero() {
            lo = p;
        } else {
            hi = p;
        }
        let mut next = p - f / df;
        if !(next > lo && next < hi) || (next - p).abs() > half * last_step {
            next = half * (lo + hi);
        }
        last_step = (next - p).abs();
        p = next;
        if last_step < R::EXACT_TOLERANCE {
            break;
        }
    }
    p
}

/// `polyfit` (Lee & Newman): the target 1 - a_u and the fitted root;
/// a_u = 0 gives p = 0 whatever the other samples hold.
pub fn polyfit_factor<R: Real>(a: &[R]) -> R {
    let unit = a[0];
    if unit <= R::zero() {
        return R::zero();
    }
    fitted_root(a, R::one() - unit, unit)
}

/// `exact`: the target 1 - a_u and the true root.
pub fn exact_factor<R: Real>(a: &[R]) -> R {
    let unit = a[0];
    if unit <= R::zero() {
        return R::zero();
    }
    exact_root(a, R::one() - unit, unit)
}

/// `polyfit-refined`: the target 1 - a_u, the fitted root and one refining step.
pub fn polyfit_refined_factor<R: Real>(a: &[R]) -> R {
    let unit = a[0];
    if unit <= R::zero() {
        return R::zero();
    }
    let target = R::one() - unit;
    refine_root(a, target, unit, fitted_root(a, target, unit))
}

/// The target of `pow-target`: the segment's transmittance under the pow
/// correction, `(prod_s (1 - a[s]))^(1/N)`.
pub fn pow_target<R: Real>(a: &[R], inv_n: R) -> R {
    pow_target_and_products(a, inv_n).0
}

/// The pow target and the segment's products `prod (1 - a[s] / 2)` and
/// `prod (1 - a[s])` that the fit needs, in one pass. The product is kept
/// scaled by exact powers of 2, as it underflows where many samples are
/// nearly opaque (its N-th root would then read 0).
pub fn pow_target_and_products<R: Real>(a: &[R], inv_n: R) -> (R, R, R) {
    let (one, half) = (R::one(), R::of(0.5));
    let (low, scale) = (R::of(5.421011e-20), R::of(1.8446744e19)); // 2^-64, 2^64
    let mut half_product = one;
    let mut product = one;
    let mut exponent = R::zero();
    for &a_s in a {
        half_product = half_product * (one - half * a_s);
        product = product * (one - a_s);
        if product < low {
            product = product * scale;
            exponent = exponent - R::of(64.0);
        }
    }
    // GLSL's ldexp(product, int(exponent)): exact (or 0 where it underflows).
    let full_product = product * R::of(2.0).powi(exponent.trunc_i32());
    let target = product.powf(inv_n) * (exponent * inv_n).exp2();
    (target, half_product, full_product)
}

/// `pow-target`: the pow correction's segment transmittance as the target
/// (one pow per segment), the fitted root and one refining step.
pub fn pow_target_factor<R: Real>(a: &[R], inv_n: R) -> R {
    let (target, half_product, full_product) = pow_target_and_products(a, inv_n);
    let f0 = R::one() - target;
    if f0 <= R::zero() {
        return R::zero(); // a transparent segment
    }
    let p = quadratic_root(f0, half_product - target, full_product - target);
    refine_root(a, target, f0, p)
}

/// The factor p of a per-segment correction, for N > 1 (`inv_n = 1 / N`).
pub fn segment_factor<R: Real>(correction: Correction, a: &[R], inv_n: R) -> R {
    match correction {
        Correction::Polyfit => polyfit_factor(a),
        Correction::Exact => exact_factor(a),
        Correction::PolyfitRefined => polyfit_refined_factor(a),
        _ => pow_target_factor(a, inv_n),
    }
}

/// Front to back, premultiplied: what lies in front hides what comes after.
pub fn composite<R: Real>(color: &mut V3<R>, alpha: &mut R, sample_color: V3<R>, sample_alpha: R) {
    let weight = (R::one() - *alpha) * sample_alpha;
    *color = *color + sample_color * weight;
    *alpha = *alpha + weight;
}

/// GLSL's `clamp(x, 0.0, 1.0)`: `min(max(x, 0), 1)`, so +inf gives 1.
fn clamp01<R: Real>(x: R) -> R {
    x.max(R::zero()).min(R::one())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// F(p) in f64, to check roots independently of the code under test.
    fn residual(a: &[f64], p: f64) -> f64 {
        a.iter().map(|&x| 1.0 - p * x).product::<f64>() - (1.0 - a[0])
    }

    #[test]
    fn exact_root_solves_the_polynomial() {
        let a = [0.3, 0.5, 0.1, 0.8, 0.05];
        let p = exact_factor::<f64>(&a);
        assert!((0.0..=1.0).contains(&p));
        assert!(residual(&a, p).abs() < 1e-12, "F(p) = {}", residual(&a, p));
    }

    #[test]
    fn polyfit_is_exact_for_two_samples() {
        // F is quadratic at N = 2, so the fit is F itself.
        for a in [[0.3f64, 0.7], [0.9, 0.01], [0.5, 0.5], [1e-4, 0.99]] {
            let fit = polyfit_factor::<f64>(&a);
            let exact = exact_factor::<f64>(&a);
            assert!((fit - exact).abs() < 1e-12, "{a:?}: {fit} vs {exact}");
        }
    }

    #[test]
    fn homogeneous_segment_matches_pow() {
        // Equal opacities: p a = 1 - (1 - a)^(1/N) exactly, the pow correction.
        let a = [0.4f64; 5];
        let p = exact_factor::<f64>(&a);
        assert!((p * 0.4 - pow_correct(0.4, 0.2)).abs() < 1e-12);
    }

    #[test]
    fn extremes_of_the_unit_sample() {
        assert_eq!(polyfit_factor::<f32>(&[0.0, 0.5, 0.9]), 0.0);
        assert_eq!(exact_factor::<f32>(&[0.0, 0.5, 0.9]), 0.0);
        assert_eq!(polyfit_factor::<f32>(&[1.0, 0.5, 0.9]), 1.0);
        assert_eq!(exact_factor::<f32>(&[1.0, 0.5, 0.9]), 1.0);
        // A single sample (N = 1 or a partial last segment) keeps its opacity.
        assert_eq!(polyfit_factor::<f32>(&[0.37]), 1.0);
        assert_eq!(exact_factor::<f32>(&[0.37]), 1.0);
    }
}
