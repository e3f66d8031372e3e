//! Every opacity correction, defined once: the `corrections!` table below
//! gives each method its name, what it does, and how it corrects, with the
//! Rust function the CPU reference calls and the name of the GLSL function in
//! `shaders/correction.glsl` that the shader calls (`src/shader.rs` emits the
//! shader's defines from this table). The GLSL functions are the Rust ones
//! line by line, in the same order of operations; the derivations are
//! written here once.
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
//! - `preintegrated`: Engel, Kraus and Ertl. Not a correction of samples: each
//!   interval between two samples composites its opacity and colour from a
//!   table over its (front, back) values, integrated on the host for
//!   intervals of d0/N (`crate::preintegration`).
//!
//! At N = 1 every correction of samples is the identity: no arithmetic is
//! applied, so all of them give the `none` image bit for bit. `preintegrated`
//! composites intervals, not samples, at every N.
//!
//! A new correction is its Rust function here, its GLSL function in
//! `shaders/correction.glsl` (per sample: `float f(float a, float inv_n)`;
//! per segment: `float f(float a[MAX_OVERSAMPLE], int count, float inv_n)`),
//! one entry in the table, and its tests.

use crate::cpu::real::{Real, V3};

/// The largest oversampling factor of the per-segment corrections, which keep
/// a segment's samples in an array (the shader's MAX_OVERSAMPLE).
pub const MAX_OVERSAMPLE: u32 = 64;

/// The largest oversampling factor of the per-sample corrections (none, pow,
/// table), used for converged references.
pub const MAX_OVERSAMPLE_PER_SAMPLE: u32 = 1024;

/// `exact` gives up after this many steps (the shader's EXACT_MAX_ITERATIONS).
pub const EXACT_MAX_ITERATIONS: usize = 64;

/// `pow_target_and_products` multiplies its product by `2^POW_TARGET_RESCALE`
/// whenever it drops below `2^-POW_TARGET_RESCALE` (exact in f32; the
/// shader's POW_TARGET_RESCALE, POW2_RESCALE and POW2_MINUS_RESCALE).
pub const POW_TARGET_RESCALE: i32 = 64;

/// `2^e` for a normal f32 exponent, exactly.
pub const fn pow2(e: i32) -> f32 {
    f32::from_bits(((127 + e) as u32) << 23)
}

/// How a method corrects, with the functions that do it (`R` is the CPU
/// reference's precision).
#[derive(Clone, Copy)]
pub enum Scheme<R> {
    /// Every sample composites the transfer function's opacity as it is.
    Uncorrected,
    /// The correction is baked into the transfer-function table on the host
    /// (`TransferFunction::corrected_table`); samples composite the table's
    /// opacity as it is.
    Baked,
    /// Each interval between consecutive samples composites the entry of
    /// its (front, back) table coordinates in the pre-integrated table
    /// (`crate::preintegration::IntervalTable`), not the samples themselves.
    Preintegrated,
    /// Each sample's opacity `a` becomes `cpu(a, 1 / N)` (GLSL: `glsl(a, inv_n)`).
    PerSample {
        /// The CPU reference's function.
        cpu: fn(R, R) -> R,
        /// The GLSL function's name.
        glsl: &'static str,
    },
    /// One factor `p = cpu(a, 1 / N)` per voxel segment of opacities `a`
    /// (N slots, those past a partial segment's end 0); every sample of the
    /// segment composites `p * a_s` (GLSL: `glsl(a, count, inv_n)`).
    PerSegment {
        /// The CPU reference's function.
        cpu: fn(&[R], R) -> R,
        /// The GLSL function's name.
        glsl: &'static str,
        /// The root `p` solves for.
        target: Target,
        /// Whether `p` is the true root of the target (else an approximation,
        /// whose error `fit-error` measures against the true root).
        exact: bool,
    },
}

/// The segment transmittance a per-segment method's factor aims at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// The paper's: the unit sample's transmittance `1 - a_u`, so a segment
    /// whose unit sample is transparent composites nothing (p = 0).
    Unit,
    /// The pow correction's segment transmittance `(prod (1 - a_s))^(1/N)`.
    Pow,
}

impl Target {
    /// The true root of this target for a segment's opacities `a` (N slots):
    /// what a fit is measured against. A target of 1 leaves nothing to
    /// correct: p = 0.
    pub fn exact_root<R: Real>(self, a: &[R], inv_n: R) -> R {
        match self {
            Target::Unit => exact_factor(a),
            Target::Pow => {
                let target = pow_target(a, inv_n);
                if target < R::one() {
                    exact_root(a, target, R::one() - target)
                } else {
                    R::zero()
                }
            }
        }
    }
}

/// One correction method: the table entry of `corrections!`.
#[derive(Clone, Copy)]
pub struct Method<R> {
    /// The name on the command line, in scene files and in reports.
    pub name: &'static str,
    /// One line for `--help`.
    pub summary: &'static str,
    /// How it corrects.
    pub scheme: Scheme<R>,
}

/// Defines `Correction` (one variant per entry, in report order), its `ALL`
/// and `method`: the table is the one place a method is described.
macro_rules! corrections {
    ($($(#[$doc:meta])* $variant:ident => $method:expr,)+) => {
        /// An opacity correction method.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum Correction {
            $($(#[$doc])* $variant,)+
        }

        impl Correction {
            /// Every method, in the order reports list them.
            pub const ALL: [Correction; [$(stringify!($variant)),+].len()] =
                [$(Correction::$variant,)+];

            /// The method's table entry, with its functions in precision `R`.
            pub fn method<R: Real>(self) -> Method<R> {
                match self {
                    $(Correction::$variant => $method,)+
                }
            }
        }
    };
}

corrections! {
    /// The transfer function's opacity at every sample.
    None => Method {
        name: "none",
        summary: "no correction: the table's opacity at every sample",
        scheme: Scheme::Uncorrected,
    },
    /// `1 - (1 - a)^(1/N)` per sample, in the shader.
    Pow => Method {
        name: "pow",
        summary: "1 - (1 - a)^(1/N) per sample, in the shader",
        scheme: Scheme::PerSample { cpu: pow_correct, glsl: "pow_correct" },
    },
    /// `1 - (1 - a)^(1/N)` baked into the transfer-function table on the host.
    Table => Method {
        name: "table",
        summary: "1 - (1 - a)^(1/N) baked into the transfer-function table",
        scheme: Scheme::Baked,
    },
    /// Lee & Newman: one factor per voxel segment from a quadratic fit.
    Polyfit => Method {
        name: "polyfit",
        summary: "Lee & Newman: one factor per voxel segment from a quadratic fit",
        scheme: Scheme::PerSegment {
            cpu: |a, _| polyfit_factor(a),
            glsl: "polyfit_factor",
            target: Target::Unit,
            exact: false,
        },
    },
    /// One factor per voxel segment, the true root (Newton + bisection).
    Exact => Method {
        name: "exact",
        summary: "one factor per voxel segment, the true root (Newton + bisection)",
        scheme: Scheme::PerSegment {
            cpu: |a, _| exact_factor(a),
            glsl: "exact_factor",
            target: Target::Unit,
            exact: true,
        },
    },
    /// The paper's target and fit, refined by one step on the true polynomial.
    PolyfitRefined => Method {
        name: "polyfit-refined",
        summary: "the paper's target and fit, refined by one step on the true polynomial",
        scheme: Scheme::PerSegment {
            cpu: |a, _| polyfit_refined_factor(a),
            glsl: "polyfit_refined_factor",
            target: Target::Unit,
            exact: false,
        },
    },
    /// The pow correction's segment transmittance as the target (one pow per
    /// segment), the fit and one refining step.
    PowTarget => Method {
        name: "pow-target",
        summary: "the pow correction's segment transmittance as the target, fitted and refined",
        scheme: Scheme::PerSegment {
            cpu: pow_target_factor,
            glsl: "pow_target_factor",
            target: Target::Pow,
            exact: false,
        },
    },
    /// Engel, Kraus and Ertl: each interval between samples from a table
    /// pre-integrated over its front and back values.
    Preintegrated => Method {
        name: "preintegrated",
        summary: "each interval between samples from a table pre-integrated over its front and back values",
        scheme: Scheme::Preintegrated,
    },
}

impl Correction {
    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        self.method::<f32>().name
    }

    /// The value of the shaders' CORRECTION_<NAME> (the correction bench
    /// chooses a method at run time by it): the method's place in `ALL`.
    pub fn shader_code(self) -> u32 {
        self as u32
    }

    /// The target of a per-segment method's factor; None for the others.
    pub fn target(self) -> Option<Target> {
        match self.method::<f32>().scheme {
            Scheme::PerSegment { target, .. } => Some(target),
            Scheme::Uncorrected
            | Scheme::Baked
            | Scheme::Preintegrated
            | Scheme::PerSample { .. } => None,
        }
    }

    /// Whether the method solves for the paper's target `1 - a_u`, under which
    /// a segment whose unit sample is transparent composites nothing (p = 0).
    pub fn has_unit_target(self) -> bool {
        self.target() == Some(Target::Unit)
    }

    /// Whether the method corrects per voxel segment (needs a segment's samples first).
    pub fn is_per_segment(self) -> bool {
        self.target().is_some()
    }

    /// Whether the method's opacities are baked into the transfer-function table.
    pub fn is_baked(self) -> bool {
        matches!(self.method::<f32>().scheme, Scheme::Baked)
    }

    /// Whether the method composites pre-integrated intervals between
    /// samples (`crate::preintegration`) rather than the samples.
    pub fn is_preintegrated(self) -> bool {
        matches!(self.method::<f32>().scheme, Scheme::Preintegrated)
    }

    /// Whether N = 1 gives the `none` image bit for bit (every correction of
    /// samples; not pre-integration, which composites intervals).
    pub fn is_identity_at_unit_sampling(self) -> bool {
        !self.is_preintegrated()
    }

    /// The per-segment methods, in `ALL`'s order.
    pub fn per_segment() -> impl Iterator<Item = Correction> {
        Correction::ALL.into_iter().filter(|c| c.is_per_segment())
    }
}

impl std::fmt::Display for Correction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl clap::ValueEnum for Correction {
    fn value_variants<'a>() -> &'a [Self] {
        &Correction::ALL
    }

    fn to_possible_value(&self) -> Option<clap::builder::PossibleValue> {
        let method = self.method::<f32>();
        Some(clap::builder::PossibleValue::new(method.name).help(method.summary))
    }
}

impl serde::Serialize for Correction {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// The factor of a per-segment method for one segment's opacities (N slots,
/// N > 1, `inv_n = 1 / N`); 1 (composite as sampled) for the other methods.
pub fn segment_factor<R: Real>(correction: Correction, a: &[R], inv_n: R) -> R {
    match correction.method::<R>().scheme {
        Scheme::PerSegment { cpu, .. } => cpu(a, inv_n),
        Scheme::Uncorrected | Scheme::Baked | Scheme::Preintegrated | Scheme::PerSample { .. } => {
            R::one()
        }
    }
}

/// Lacroute / Lichtenbelt: one of n equal sub-steps of a homogeneous voxel
/// length with opacity `a`; `inv_n = 1 / n`.
pub fn pow_correct<R: Real>(a: R, inv_n: R) -> R {
    R::one() - (R::one() - a).powf(inv_n)
}

// Every per-segment correction solves, for one segment's opacities `a`
// (`a[0]` the unit sample, the one unit sampling takes), for one factor p in
// [0, 1]:
//     F(p) = prod_s (1 - p a[s]) - target = 0,
// and composites every sample of the segment with opacity p a[s]. With
// F(0) = 1 - target = f0 > 0 and F(1) <= 0 there is a root in (0, 1]; F is a
// product of positive decreasing linear factors, so it is convex and
// decreasing on [0, 1] and the root is unique.

/// The paper's fast approximation of the root: F is sampled at p = 0, 1/2, 1
/// and replaced by the quadratic through those points (the inverse
/// Vandermonde matrix is constant); its root in [0, 1] is taken with the
/// cancellation-free form of the quadratic formula. `f0` is passed in because
/// the caller often knows it exactly (the paper's target gives f0 = a_u).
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
    // Q(p) = qa p^2 + qb p + qc with qa = 2 (f0 - 2 fh + f1), qb = 4 fh - 3 f0 - f1,
    // qc = f0. Its discriminant qb^2 - 4 qa qc, rewritten in f0, fh, f1, is
    //     (f0 + f1 - 4 fh)^2 - 4 f0 f1,
    // a sum of two non-negative terms (f0 > 0 > f1): no cancellation, and it
    // cannot turn negative by rounding, even where the two roots nearly meet.
    let qb = four * fh - three * f0 - f1;
    let qc = f0;
    let spread = f0 + f1 - four * fh;
    let disc = spread * spread - four * f0 * f1;
    // Q(0) > 0 > Q(1): the root in (0, 1) is the smaller one, 2 qc / (-qb + sqrt(disc)),
    // whose denominator is a sum of positive terms (-qb >= f0 - f1 > 0 as F is convex).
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
/// with F's value f and slope df at p and its value `f0` at 0. F is convex and
/// so is that quadratic (its curvature c >= 0 as F lies above its tangents),
/// so from the right of the root (f < 0) the step lands in (0, p); from the
/// left it moves right (Newton where the quadratic has no root). A plain
/// Newton step from the right can land anywhere left, even below 0. Where
/// |F(p)| is within F's own rounding error, about
/// `a.len() * eps * (target + |F'|)` (each factor 1 - p a[s] is rounded near
/// 1, an error the other factors scale as they scale the slope), the step
/// would follow noise, so p is kept.
// `!(df < 0)` as in the shader: a NaN slope must take the early return too.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn refine_root<R: Real>(a: &[R], target: R, f0: R, p: R) -> R {
    let (f, df) = residual_and_slope(a, target, p);
    if f.abs() <= R::of_int(a.len() as i64) * R::epsilon() * (target - df) || !(df < R::zero()) {
        return p; // at the root as far as F can tell, or F flat: nothing to refine
    }
    let c = (f0 - f + df * p) / (p * p);
    let disc = df * df - R::of(4.0) * c * f;
    // The root nearest p, in the form without cancellation (df < 0). A NaN
    // disc (p so small that c overflows) fails the test and takes Newton.
    let h = if disc >= R::zero() {
        -R::of(2.0) * f / (df - disc.sqrt())
    } else {
        -f / df
    };
    clamp01(p + h)
}

/// The true root: Newton's method from the fitted root, kept inside a
/// bisection bracket [lo, hi] with F(lo) > 0 > F(hi); it bisects when a
/// Newton step leaves the bracket or does not halve the step before it (as
/// Numerical Recipes' rtsafe), and stops when a step moves p by less than
/// `R::EXACT_TOLERANCE` (or after `EXACT_MAX_ITERATIONS` steps).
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
/// correction, `prod_s (1 - a[s])^(1/N) = (prod_s (1 - a[s]))^(1/N)`, one pow
/// per segment instead of N, so a segment whose unit sample is transparent
/// still shows what its other samples hold.
pub fn pow_target<R: Real>(a: &[R], inv_n: R) -> R {
    pow_target_and_products(a, inv_n).0
}

/// The pow target and the segment's products `prod (1 - a[s] / 2)` and
/// `prod (1 - a[s])` that the fit needs, in one pass. The product underflows
/// f32 where many samples are nearly opaque (1e-3^13 already does), and its
/// N-th root would then read 0 instead of a fair opacity: it is kept scaled
/// by exact powers of 2. Every factor is 0 or at least 2^-24, so the scaled
/// product never drops below 2^-88 (no denormals).
pub fn pow_target_and_products<R: Real>(a: &[R], inv_n: R) -> (R, R, R) {
    let (one, half) = (R::one(), R::of(0.5));
    let low = R::of(pow2(-POW_TARGET_RESCALE));
    let scale = R::of(pow2(POW_TARGET_RESCALE));
    let mut half_product = one;
    let mut product = one;
    let mut exponent = R::zero();
    for &a_s in a {
        half_product = half_product * (one - half * a_s);
        product = product * (one - a_s);
        if product < low {
            product = product * scale;
            exponent = exponent - R::of_int(POW_TARGET_RESCALE as i64);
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

/// Front to back, premultiplied: what lies in front hides what comes after.
pub fn composite<R: Real>(color: &mut V3<R>, alpha: &mut R, sample_color: V3<R>, sample_alpha: R) {
    let weight = (R::one() - *alpha) * sample_alpha;
    *color = *color + sample_color * weight;
    *alpha = *alpha + weight;
}

/// The opacity of the mean optical depth of opacities a and b,
/// `1 - sqrt((1 - a)(1 - b))`, in a form without cancellation for small
/// opacities (adaptive sampling's weight at a seam, from two levels' baked
/// rows).
pub fn mean_depth_opacity<R: Real>(a: R, b: R) -> R {
    (a + b - a * b) / (R::one() + ((R::one() - a) * (R::one() - b)).sqrt())
}

/// `composite` of a colour already premultiplied by its opacity (an interval's).
pub fn composite_premultiplied<R: Real>(
    color: &mut V3<R>,
    alpha: &mut R,
    premultiplied: V3<R>,
    a: R,
) {
    let rest = R::one() - *alpha;
    *color = *color + premultiplied * rest;
    *alpha = *alpha + rest * a;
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
    fn the_table_names_and_codes_every_method_once() {
        use clap::ValueEnum;
        for (code, correction) in Correction::ALL.into_iter().enumerate() {
            assert_eq!(correction.shader_code(), code as u32);
            let parsed = Correction::from_str(correction.name(), false).unwrap();
            assert_eq!(parsed, correction, "{correction}");
            let json = serde_json::to_string(&correction).unwrap();
            assert_eq!(json, format!("\"{}\"", correction.name()));
        }
        let mut names: Vec<_> = Correction::ALL.iter().map(|c| c.name()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), Correction::ALL.len());
    }

    #[test]
    fn methods_dispatch_to_their_functions() {
        let a = [0.3f64, 0.5, 0.1, 0.8, 0.05];
        let inv_n = 1.0 / a.len() as f64;
        let expected = [
            (Correction::Polyfit, polyfit_factor(&a)),
            (Correction::Exact, exact_factor(&a)),
            (Correction::PolyfitRefined, polyfit_refined_factor(&a)),
            (Correction::PowTarget, pow_target_factor(&a, inv_n)),
        ];
        let per_segment: Vec<_> = Correction::per_segment().collect();
        assert_eq!(per_segment, expected.map(|(c, _)| c));
        for (correction, p) in expected {
            assert_eq!(segment_factor(correction, &a, inv_n), p, "{correction}");
        }
        // The other methods composite the segment as sampled.
        for correction in [Correction::None, Correction::Pow, Correction::Table] {
            assert_eq!(segment_factor(correction, &a, inv_n), 1.0);
        }
        match Correction::Pow.method::<f64>().scheme {
            Scheme::PerSample { cpu, glsl } => {
                assert_eq!(cpu(0.4, 0.2), pow_correct(0.4, 0.2));
                assert_eq!(glsl, "pow_correct");
            }
            _ => panic!("pow corrects per sample"),
        }
        assert!(Correction::Table.is_baked() && !Correction::Pow.is_baked());
        let unit: Vec<_> = Correction::ALL
            .into_iter()
            .filter(|c| c.has_unit_target())
            .collect();
        let paper = [
            Correction::Polyfit,
            Correction::Exact,
            Correction::PolyfitRefined,
        ];
        assert_eq!(unit, paper);
    }

    #[test]
    fn the_rescale_powers_are_exact() {
        assert_eq!(pow2(-POW_TARGET_RESCALE), 5.421011e-20);
        assert_eq!(pow2(POW_TARGET_RESCALE), 1.8446744e19);
        assert_eq!(pow2(-POW_TARGET_RESCALE) * pow2(POW_TARGET_RESCALE), 1.0);
        assert_eq!(pow2(0), 1.0);
    }

    #[test]
    fn targets_exact_roots_solve_their_targets() {
        let a = [0.3f64, 0.5, 0.1, 0.8, 0.05];
        let inv_n = 0.2;
        assert_eq!(Target::Unit.exact_root(&a, inv_n), exact_factor(&a));
        let p = Target::Pow.exact_root(&a, inv_n);
        let target = pow_target(&a, inv_n);
        let product: f64 = a.iter().map(|&x| 1.0 - p * x).product();
        assert!((product - target).abs() < 1e-12, "{product} vs {target}");
        // A transparent segment leaves nothing to correct.
        assert_eq!(Target::Pow.exact_root(&[0.0f64; 5], inv_n), 0.0);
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

    /// The opacity of the mean optical depth: pow at the mean exponent, to
    /// a few f32 ulps relative even for tiny opacities (where 1 - sqrt
    /// would keep none of their digits), and 1 where either is opaque.
    #[test]
    fn mean_depth_opacity_is_pow_at_the_mean_exponent() {
        for (n_a, n_b) in [(1.0f64, 2.0), (8.0, 1.0), (2.0, 4.0)] {
            for a in [1e-7f64, 1e-4, 0.01, 0.3, 0.99] {
                let (alpha_a, alpha_b) = (
                    1.0 - (1.0 - a).powf(1.0 / n_a),
                    1.0 - (1.0 - a).powf(1.0 / n_b),
                );
                let expected = 1.0 - (1.0 - a).powf(0.5 / n_a + 0.5 / n_b);
                let got = mean_depth_opacity(alpha_a as f32, alpha_b as f32) as f64;
                assert!(
                    (got - expected).abs() <= 4.0 * f32::EPSILON as f64 * expected,
                    "{a} {n_a} {n_b}: {got} against {expected}"
                );
            }
        }
        assert_eq!(mean_depth_opacity(1.0f32, 0.2), 1.0);
    }
}
