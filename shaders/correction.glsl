// Opacity corrections for oversampled ray casting (Lee & Newman), shared by
// every shader that composites samples. The CPU port is src/correction.rs:
// keep the two in sync, line by line and in the same order of operations.

// Keep in sync with src/correction.rs (Correction::shader_code and the constants).
#define CORRECTION_NONE 0
#define CORRECTION_POW 1
#define CORRECTION_TABLE 2
#define CORRECTION_POLYFIT 3
#define CORRECTION_EXACT 4
#define CORRECTION_POLYFIT_REFINED 5
#define CORRECTION_POW_TARGET 6

// The largest oversampling factor: the per-segment corrections keep one
// segment's samples in a private array of this size.
#define MAX_OVERSAMPLE 64
// `exact` stops when a step moves p by less than this (or after the cap).
#define EXACT_TOLERANCE 1e-6
#define EXACT_MAX_ITERATIONS 64
// Machine epsilon of float (for the rounding error of F in refine_root).
#define FLOAT_EPSILON 1.1920929e-7
// 2^-64 and 2^64, exact in float (pow_target's scaling).
#define POW2_MINUS_64 5.421011e-20
#define POW2_64 1.8446744e19

// Lacroute / Lichtenbelt: the opacity of one of n equal sub-steps of a
// homogeneous voxel length with opacity a. inv_n = 1 / n.
float pow_correct(float a, float inv_n) {
    return 1.0 - pow(1.0 - a, inv_n);
}

// Every per-segment correction solves, for one segment's opacities a[0..count)
// (a[0] the unit sample, the one unit sampling takes), for one factor p in [0, 1]:
//     F(p) = prod_s (1 - p a[s]) - target = 0,
// and composites every sample of the segment with opacity p a[s]. With
// F(0) = 1 - target = f0 > 0 and F(1) <= 0 there is a root in (0, 1]; F is a
// product of positive decreasing linear factors, so it is convex and
// decreasing on [0, 1] and the root is unique.

// The root in [0, 1] of the quadratic through (0, f0), (1/2, fh), (1, f1).
float quadratic_root(float f0, float fh, float f1) {
    if (f1 >= 0.0) {
        return 1.0; // p = 1 is an exact root (a sample of opacity 1, or nothing to correct)
    }
    // Q(p) = qa p^2 + qb p + qc with qa = 2 (f0 - 2 fh + f1), qb = 4 fh - 3 f0 - f1,
    // qc = f0. Its discriminant qb^2 - 4 qa qc, rewritten in f0, fh, f1, is
    //     (f0 + f1 - 4 fh)^2 - 4 f0 f1,
    // a sum of two non-negative terms (f0 > 0 > f1): no cancellation, and it
    // cannot turn negative by rounding, even where the two roots nearly meet.
    float qb = 4.0 * fh - 3.0 * f0 - f1;
    float qc = f0;
    float spread = f0 + f1 - 4.0 * fh;
    float disc = spread * spread - 4.0 * f0 * f1;
    // Q(0) > 0 > Q(1): the root in (0, 1) is the smaller one, 2 qc / (-qb + sqrt(disc)),
    // whose denominator is a sum of positive terms (-qb >= f0 - f1 > 0 as F is convex).
    return clamp(2.0 * qc / (sqrt(disc) - qb), 0.0, 1.0);
}

// The paper's fast approximation of that root: F is sampled at p = 0, 1/2, 1
// and replaced by the quadratic through those points (the inverse Vandermonde
// matrix is constant); its root in [0, 1] is taken with the cancellation-free
// form of the quadratic formula. f0 is passed in because the caller often
// knows it exactly (the paper's target gives f0 = a_u).
float fitted_root(float a[MAX_OVERSAMPLE], int count, float target, float f0) {
    float half_product = 1.0;
    float full_product = 1.0;
    for (int s = 0; s < count; ++s) {
        half_product *= 1.0 - 0.5 * a[s];
        full_product *= 1.0 - a[s];
    }
    return quadratic_root(f0, half_product - target, full_product - target);
}

// F(p) and F'(p) in one pass over the segment, by the product rule.
vec2 residual_and_slope(float a[MAX_OVERSAMPLE], int count, float target, float p) {
    float f = 1.0;
    float df = 0.0;
    for (int s = 0; s < count; ++s) {
        float factor = 1.0 - p * a[s];
        df = df * factor - a[s] * f;
        f *= factor;
    }
    return vec2(f - target, df);
}

// One step from p towards the true root: the root next to p of the quadratic
// with F's value f and slope df at p and its value f0 at 0. F is convex and so
// is that quadratic (its curvature c >= 0 as F lies above its tangents), so
// from the right of the root (f < 0) the step lands in (0, p); from the left
// it moves right (Newton where the quadratic has no root). A plain Newton step
// from the right can land anywhere left, even below 0. Where |F(p)| is within
// F's own rounding error, about count * FLOAT_EPSILON * (target + |F'|) (each
// factor 1 - p a[s] is rounded near 1, an error the other factors scale as
// they scale the slope), the step would follow noise, so p is kept.
float refine_root(float a[MAX_OVERSAMPLE], int count, float target, float f0, float p) {
    vec2 fd = residual_and_slope(a, count, target, p);
    float f = fd.x;
    float df = fd.y;
    if (abs(f) <= float(count) * FLOAT_EPSILON * (target - df) || !(df < 0.0)) {
        return p; // at the root as far as F can tell, or F flat: nothing to refine
    }
    float c = (f0 - f + df * p) / (p * p);
    float disc = df * df - 4.0 * c * f;
    // The root nearest p, in the form without cancellation (df < 0). A NaN
    // disc (p so small that c overflows) fails the test and takes Newton.
    float h = disc >= 0.0 ? -2.0 * f / (df - sqrt(disc)) : -f / df;
    return clamp(p + h, 0.0, 1.0);
}

// The true root: Newton's method from the fitted root, kept inside a bisection
// bracket [lo, hi] with F(lo) > 0 > F(hi); it bisects when a Newton step
// leaves the bracket or does not halve the step before it (as Numerical
// Recipes' rtsafe), and stops when a step moves p by less than EXACT_TOLERANCE.
float exact_root(float a[MAX_OVERSAMPLE], int count, float target, float f0) {
    float full_product = 1.0;
    for (int s = 0; s < count; ++s) {
        full_product *= 1.0 - a[s];
    }
    if (full_product - target >= 0.0) {
        return 1.0;
    }
    float lo = 0.0;
    float hi = 1.0;
    float p = fitted_root(a, count, target, f0);
    float last_step = 1.0;
    for (int i = 0; i < EXACT_MAX_ITERATIONS; ++i) {
        vec2 fd = residual_and_slope(a, count, target, p);
        float f = fd.x;
        float df = fd.y;
        if (f == 0.0) {
            break;
        }
        if (f > 0.0) {
            lo = p;
        } else {
            hi = p;
        }
        float next = p - f / df;
        if (!(next > lo && next < hi) || abs(next - p) > 0.5 * last_step) {
            next = 0.5 * (lo + hi);
        }
        last_step = abs(next - p);
        p = next;
        if (last_step < EXACT_TOLERANCE) {
            break;
        }
    }
    return p;
}

// polyfit (Lee & Newman): the paper's target, the unit sample's transmittance
// 1 - a_u, and the fitted root. a_u = 0 gives p = 0: the target is met with
// nothing composited, whatever the segment's other samples hold.
float polyfit_factor(float a[MAX_OVERSAMPLE], int count) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    return fitted_root(a, count, 1.0 - unit, unit);
}

// exact: the paper's target, the true root (what the fit costs in accuracy).
float exact_factor(float a[MAX_OVERSAMPLE], int count) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    return exact_root(a, count, 1.0 - unit, unit);
}

// polyfit-refined: the paper's target, the fitted root refined by one step on
// the true F (refine_root: one more pass over the segment, one sqrt; no pow/exp/log).
float polyfit_refined_factor(float a[MAX_OVERSAMPLE], int count) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    float target = 1.0 - unit;
    return refine_root(a, count, target, unit, fitted_root(a, count, target, unit));
}

// pow-target: the segment's transmittance under the pow correction,
// prod_s (1 - a[s])^(1/N) = (prod_s (1 - a[s]))^(1/N), one pow per segment
// instead of N, so a segment whose unit sample is transparent still shows
// what its other samples hold; then the fitted root and one refining step.
// Also gives the segment's products prod (1 - a[s] / 2) and prod (1 - a[s]),
// which the fit needs: one pass over the segment for both.
float pow_target(float a[MAX_OVERSAMPLE], int count, float inv_n, out float half_product,
                 out float full_product) {
    // The product underflows float where many samples are nearly opaque (1e-3^13
    // already does), and its N-th root would then read 0 instead of a fair
    // opacity: keep it scaled by exact powers of 2. Every factor is 0 or at
    // least 2^-24, so the scaled product never drops below 2^-88 (no denormals).
    half_product = 1.0;
    float product = 1.0;
    float exponent = 0.0;
    for (int s = 0; s < count; ++s) {
        half_product *= 1.0 - 0.5 * a[s];
        product *= 1.0 - a[s];
        if (product < POW2_MINUS_64) {
            product *= POW2_64;
            exponent -= 64.0;
        }
    }
    full_product = ldexp(product, int(exponent));
    return pow(product, inv_n) * exp2(exponent * inv_n);
}

float pow_target_factor(float a[MAX_OVERSAMPLE], int count, float inv_n) {
    float half_product;
    float full_product;
    float target = pow_target(a, count, inv_n, half_product, full_product);
    float f0 = 1.0 - target;
    if (f0 <= 0.0) {
        return 0.0; // a transparent segment
    }
    float p = quadratic_root(f0, half_product - target, full_product - target);
    return refine_root(a, count, target, f0, p);
}

// The factor p of a per-segment correction (the caller's N > 1).
float segment_factor(int correction, float a[MAX_OVERSAMPLE], int count, float inv_n) {
    if (correction == CORRECTION_POLYFIT) {
        return polyfit_factor(a, count);
    } else if (correction == CORRECTION_EXACT) {
        return exact_factor(a, count);
    } else if (correction == CORRECTION_POLYFIT_REFINED) {
        return polyfit_refined_factor(a, count);
    }
    return pow_target_factor(a, count, inv_n);
}

// Front to back, premultiplied: what lies in front hides what comes after.
void composite(inout vec3 color, inout float alpha, vec3 sample_color, float sample_alpha) {
    float weight = (1.0 - alpha) * sample_alpha;
    color += weight * sample_color;
    alpha += weight;
}
