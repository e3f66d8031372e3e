#version 450
// A test bench for the corrections: evaluates the very GLSL functions the ray
// caster uses (correction.glsl) for a buffer of test cases, so tests can pin
// the shader's arithmetic itself against the CPU port (src/correction.rs).
// Keep in sync with src/gpu/bench.rs (case and result layouts).
#extension GL_GOOGLE_include_directive : require

#include "correction.glsl"

#ifdef NAGA_VALIDATION
layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;
#else
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
#endif

// N, as in the ray caster: every case has N slots, those past its sample
// count transparent.
layout(constant_id = 1) const int OVERSAMPLE = 2;

// Case i: word 0 the sample count (1..=N), words 1..MAX_OVERSAMPLE the opacities' bits.
#define CASE_WORDS (1 + MAX_OVERSAMPLE)
// Result i: p of polyfit, exact, polyfit-refined, pow-target; then the
// segment's composited opacity under none, pow, polyfit, exact,
// polyfit-refined, pow-target.
#define RESULT_FLOATS 10

layout(std430, set = 0, binding = 0) readonly buffer Cases {
    uint cases[];
};
layout(std430, set = 0, binding = 1) buffer Results {
    float results[];
};
layout(push_constant) uniform Push {
    uint case_count;
} push;

// The opacity a segment composites to when its samples get opacity p a[s].
float segment_opacity(float a[MAX_OVERSAMPLE], int n, float p) {
    vec3 color = vec3(0.0);
    float alpha = 0.0;
    for (int s = 0; s < n; ++s) {
        composite(color, alpha, vec3(0.0), p * a[s]);
    }
    return alpha;
}

void main() {
    // Large runs come as several rows of workgroups (src/gpu/kernel.rs).
    uint i = gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x + gl_GlobalInvocationID.x;
    if (i >= push.case_count) {
        return;
    }
    int n = OVERSAMPLE;
    uint base = i * CASE_WORDS;
    int count = int(cases[base]);
    float a[MAX_OVERSAMPLE];
    for (int s = 0; s < MAX_OVERSAMPLE; ++s) {
        a[s] = s < count ? uintBitsToFloat(cases[base + 1 + s]) : 0.0;
    }
    float inv_n = 1.0 / float(n);
    float p_polyfit = segment_factor(CORRECTION_POLYFIT, a, n, inv_n);
    float p_exact = segment_factor(CORRECTION_EXACT, a, n, inv_n);
    float p_refined = segment_factor(CORRECTION_POLYFIT_REFINED, a, n, inv_n);
    float p_pow_target = segment_factor(CORRECTION_POW_TARGET, a, n, inv_n);
    vec3 color = vec3(0.0);
    float pow_alpha = 0.0;
    for (int s = 0; s < n; ++s) {
        composite(color, pow_alpha, vec3(0.0), pow_correct(a[s], inv_n));
    }
    uint out_base = i * RESULT_FLOATS;
    results[out_base + 0] = p_polyfit;
    results[out_base + 1] = p_exact;
    results[out_base + 2] = p_refined;
    results[out_base + 3] = p_pow_target;
    results[out_base + 4] = segment_opacity(a, n, 1.0);
    results[out_base + 5] = pow_alpha;
    results[out_base + 6] = segment_opacity(a, n, p_polyfit);
    results[out_base + 7] = segment_opacity(a, n, p_exact);
    results[out_base + 8] = segment_opacity(a, n, p_refined);
    results[out_base + 9] = segment_opacity(a, n, p_pow_target);
}
