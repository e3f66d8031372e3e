#version 450
// A test bench for the corrections: evaluates the very GLSL functions the ray
// caster uses (correction.glsl) for a buffer of test cases, so tests can pin
// the shader's arithmetic itself against the CPU port (src/correction.rs).
// The case and result layouts are src/correction_bench.rs's.
#extension GL_GOOGLE_include_directive : require

#include "correction.glsl"
#include "segment_methods.glsl"

#ifdef NAGA_VALIDATION
layout(local_size_x = 64, local_size_y = 1, local_size_z = 1) in;
#else
layout(local_size_x_id = 0, local_size_y = 1, local_size_z = 1) in;
#endif

// N, as in the ray caster: every case has N slots, those past its sample
// count transparent.
layout(constant_id = 1) const int OVERSAMPLE = 2;

// Case i: word 0 the sample count (1..=N), words 1..MAX_OVERSAMPLE the
// opacities' bits (src/correction_bench.rs writes them).
#define CASE_WORDS (1 + MAX_OVERSAMPLE)
// Result i: p of each of SEGMENT_METHODS; then the segment's composited
// opacity without correction, with pow, and with each of SEGMENT_METHODS.
#define RESULT_FLOATS (2 + 2 * SEGMENT_METHOD_COUNT)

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
    uint out_base = i * RESULT_FLOATS;
    vec3 color = vec3(0.0);
    float pow_alpha = 0.0;
    for (int s = 0; s < n; ++s) {
        composite(color, pow_alpha, vec3(0.0), pow_correct(a[s], inv_n));
    }
    results[out_base + SEGMENT_METHOD_COUNT] = segment_opacity(a, n, 1.0);
    results[out_base + SEGMENT_METHOD_COUNT + 1] = pow_alpha;
    for (int m = 0; m < SEGMENT_METHOD_COUNT; ++m) {
        float p = segment_factor(SEGMENT_METHODS[m], a, n, inv_n);
        results[out_base + m] = p;
        results[out_base + SEGMENT_METHOD_COUNT + 2 + m] = segment_opacity(a, n, p);
    }
}
