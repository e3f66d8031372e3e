// Opacity corrections for oversampled ray casting (Lee & Newman), shared by
// every shader that composites samples. Each function is its namesake in
// src/correction.rs line by line, in the same order of operations; the
// derivations are written there. The constants (MAX_OVERSAMPLE,
// EXACT_TOLERANCE, ...) and the methods' codes come from facts.glsl, which
// src/shader.rs writes from the Rust constants.
//
// Every per-sample correction is `float f(float a, float inv_n)`, every
// per-segment one `float f(float a[MAX_OVERSAMPLE], int count, float inv_n)`,
// so the ray caster calls the one its variant names (SAMPLE_CORRECTION,
// SEGMENT_FACTOR).

#include "facts.glsl"

float pow_correct(float a, float inv_n) {
    return 1.0 - pow(1.0 - a, inv_n);
}

// The per-segment corrections solve F(p) = prod_s (1 - p a[s]) - target = 0
// for p in [0, 1], a[0] the unit sample (src/correction.rs).

float quadratic_root(float f0, float fh, float f1) {
    if (f1 >= 0.0) {
        return 1.0; // p = 1 is an exact root (a sample of opacity 1, or nothing to correct)
    }
    // The discriminant in its cancellation-free form (f0 > 0 > f1).
    float qb = 4.0 * fh - 3.0 * f0 - f1;
    float qc = f0;
    float spread = f0 + f1 - 4.0 * fh;
    float disc = spread * spread - 4.0 * f0 * f1;
    return clamp(2.0 * qc / (sqrt(disc) - qb), 0.0, 1.0);
}

float fitted_root(float a[MAX_OVERSAMPLE], int count, float target, float f0) {
    float half_product = 1.0;
    float full_product = 1.0;
    for (int s = 0; s < count; ++s) {
        half_product *= 1.0 - 0.5 * a[s];
        full_product *= 1.0 - a[s];
    }
    return quadratic_root(f0, half_product - target, full_product - target);
}

// F(p) and F'(p) in one pass, by the product rule.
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

float refine_root(float a[MAX_OVERSAMPLE], int count, float target, float f0, float p) {
    vec2 fd = residual_and_slope(a, count, target, p);
    float f = fd.x;
    float df = fd.y;
    if (abs(f) <= float(count) * FLOAT_EPSILON * (target - df) || !(df < 0.0)) {
        return p; // at the root as far as F can tell, or F flat: nothing to refine
    }
    float c = (f0 - f + df * p) / (p * p);
    float disc = df * df - 4.0 * c * f;
    // A NaN disc (p so small that c overflows) fails the test and takes Newton.
    float h = disc >= 0.0 ? -2.0 * f / (df - sqrt(disc)) : -f / df;
    return clamp(p + h, 0.0, 1.0);
}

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

float polyfit_factor(float a[MAX_OVERSAMPLE], int count, float inv_n) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    return fitted_root(a, count, 1.0 - unit, unit);
}

float exact_factor(float a[MAX_OVERSAMPLE], int count, float inv_n) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    return exact_root(a, count, 1.0 - unit, unit);
}

float polyfit_refined_factor(float a[MAX_OVERSAMPLE], int count, float inv_n) {
    float unit = a[0];
    if (unit <= 0.0) {
        return 0.0;
    }
    float target = 1.0 - unit;
    return refine_root(a, count, target, unit, fitted_root(a, count, target, unit));
}

// pow_target_and_products: the target, and the products the fit needs, in one pass.
float pow_target(float a[MAX_OVERSAMPLE], int count, float inv_n, out float half_product,
                 out float full_product) {
    half_product = 1.0;
    float product = 1.0;
    float exponent = 0.0;
    for (int s = 0; s < count; ++s) {
        half_product *= 1.0 - 0.5 * a[s];
        product *= 1.0 - a[s];
        if (product < POW2_MINUS_RESCALE) {
            product *= POW2_RESCALE;
            exponent -= POW_TARGET_RESCALE;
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

// Front to back, premultiplied: what lies in front hides what comes after.
void composite(inout vec3 color, inout float alpha, vec3 sample_color, float sample_alpha) {
    float weight = (1.0 - alpha) * sample_alpha;
    color += weight * sample_color;
    alpha += weight;
}

// The opacity of the mean optical depth of opacities a and b, 1 - sqrt((1 -
// a)(1 - b)), in a form without cancellation for small opacities.
float mean_depth_opacity(float a, float b) {
    return (a + b - a * b) / (1.0 + sqrt((1.0 - a) * (1.0 - b)));
}

// `composite` of a colour already premultiplied by its opacity (an interval's).
void composite_premultiplied(inout vec3 color, inout float alpha, vec3 premultiplied, float a) {
    float rest = 1.0 - alpha;
    color += rest * premultiplied;
    alpha += rest * a;
}
