// Opacity corrections for oversampled ray casting (Lee & Newman), shared by
// every shader that composites samples. The CPU port is src/correction.rs:
// keep the two in sync, line by line and in the same order of operations.

// Keep in sync with src/correction.rs (Correction::shader_code and the constants).
#define CORRECTION_NONE 0
#define CORRECTION_POW 1
#define CORRECTION_TABLE 2
#define CORRECTION_POLYFIT 3
#define CORRECTION_EXACT 4

// The largest oversampling factor: the per-segment corrections keep one
// segment's samples in a private array of this size.
#define MAX_OVERSAMPLE 64
// `exact` stops when a step moves p by less than this (or after the cap).
#define EXACT_TOLERANCE 1e-6
#define EXACT_MAX_ITERATIONS 64

// Lacroute / Lichtenbelt: the opacity of one of n equal sub-steps of a
// homogeneous voxel length with opacity a. inv_n = 1 / n.
float pow_correct(float a, float inv_n) {
    return 1.0 - pow(1.0 - a, inv_n);
}

// The paper's fast correction. With a[0] the unit sample (the one unit
// sampling takes), the factor p solves
//     F(p) = prod_s (1 - p a[s]) - (1 - a[0]) = 0   on [0, 1].
// F is sampled at p = 0, 1/2, 1 and replaced by the quadratic through those
// points (the inverse Vandermonde matrix is constant); its root in [0, 1] is
// taken with the cancellation-free form of the quadratic formula.
float polyfit_factor(float a[MAX_OVERSAMPLE], int count) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0; // the target 1 - a_u = 1 is met by p = 0 alone
    }
    float target = 1.0 - unit;
    float half_product = 1.0;
    float full_product = 1.0;
    for (int s = 0; s < count; ++s) {
        half_product *= 1.0 - 0.5 * a[s];
        full_product *= 1.0 - a[s];
    }
    float f0 = unit; // F(0) = 1 - (1 - a_u), exactly a_u
    float fh = half_product - target;
    float f1 = full_product - target;
    if (f1 >= 0.0) {
        return 1.0; // p = 1 is an exact root (a_u = 1, or the other samples are transparent)
    }
    // Q(p) = qa p^2 + qb p + qc through (0, f0), (1/2, fh), (1, f1).
    float qa = 2.0 * (f0 - 2.0 * fh + f1);
    float qb = 4.0 * fh - 3.0 * f0 - f1;
    float qc = f0;
    // Q(0) > 0 > Q(1): the root in (0, 1) is the smaller one, 2 qc / (-qb + sqrt(disc)),
    // whose denominator is a sum of positive terms (qb < 0 whenever qa >= 0).
    float disc = max(qb * qb - 4.0 * qa * qc, 0.0);
    return clamp(2.0 * qc / (sqrt(disc) - qb), 0.0, 1.0);
}

// The true root of the same F, to measure what the fit costs: Newton's method
// from the fitted root, kept inside a bisection bracket [lo, hi] with
// F(lo) > 0 > F(hi); it bisects when a Newton step leaves the bracket or does
// not halve the step before it (as Numerical Recipes' rtsafe).
float exact_factor(float a[MAX_OVERSAMPLE], int count) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    float target = 1.0 - unit;
    float full_product = 1.0;
    for (int s = 0; s < count; ++s) {
        full_product *= 1.0 - a[s];
    }
    if (full_product - target >= 0.0) {
        return 1.0;
    }
    float lo = 0.0;
    float hi = 1.0;
    float p = polyfit_factor(a, count);
    float last_step = 1.0;
    for (int i = 0; i < EXACT_MAX_ITERATIONS; ++i) {
        // F(p) and F'(p) in one pass, by the product rule.
        float f = 1.0;
        float df = 0.0;
        for (int s = 0; s < count; ++s) {
            float factor = 1.0 - p * a[s];
            df = df * factor - a[s] * f;
            f *= factor;
        }
        f -= target;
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
