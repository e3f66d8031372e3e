#version 450
// The voxcast ray caster: one invocation per pixel, front-to-back compositing
// of N samples per voxel length with the opacity correction chosen at
// pipeline creation. The CPU port is src/cpu/raycast.rs: keep the two in
// sync, line by line and in the same order of operations, so that lavapipe
// (which does not fuse multiply-adds) and the f32 CPU reference agree to
// rounding.
//
// The host (src/shader.rs) compiles one module per variant, defining:
//   VOXEL_FORMAT  r8, r16, r8_snorm, r16_snorm or r32f: storage images that are
//                 read need a format qualifier, a compile-time token;
//   CORRECTION    the opacity correction (CORRECTION_* in correction.glsl):
//                 only its code is compiled in;
//   LIGHTING      1: gradient-based Blinn-Phong shading with a headlight;
//   JITTER        1: a seeded per-pixel offset of the ray start.
// Numbers that shape no code (N, projection, workgroup) are specialization
// constants.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require

#include "correction.glsl"

#ifdef NAGA_VALIDATION
// naga cannot read the spec-constant gl_WorkGroupSize that local_size_x_id
// produces; build.rs validates a twin of this module with a literal size.
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
#else
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;
#endif

// Specialization constants: each pipeline carries only the code its scene uses.
// Keep in sync with src/gpu/raycast.rs (SpecId).
layout(constant_id = 2) const int OVERSAMPLE = 1;   // N, samples per voxel length, 1..=MAX_OVERSAMPLE
layout(constant_id = 4) const int PERSPECTIVE = 0;  // 0: orthographic, 1: perspective

// Keep in sync with src/gpu/params.rs (RaycastParams); std140.
layout(std140, set = 0, binding = 3) uniform Params {
    vec3 eye;          float unit_step;     // ray origin (perspective) or view centre (orthographic); d0
    vec3 right;        float sample_step;   // screen x axis scaled to the view's half width; d0 / N
    vec3 up;           float inv_unit_step; // screen y axis scaled likewise; 1 / d0
    vec3 forward;      float termination;   // unit view direction; early-termination opacity
    vec3 box_min;      float tf_scale;      // box corner (world); value -> table coordinate scale
    vec3 box_max;      float tf_offset;     // opposite corner; ... and offset
    vec3 inv_spacing;  float tf_last;       // world -> voxel coordinates; table length - 1
    vec3 background;   float pad0;
    ivec3 dims;        int pad1;
    uvec2 image_size;  vec2 pixel_scale;    // pixels; 2 / image_size
    uvec2 pixel_offset; uint jitter_seed; uint pad2; // first pixel of this dispatch; JITTER's seed
    vec4 shading;      // LIGHTING: ambient, diffuse, specular, shininess
} params;

layout(set = 0, binding = 0, VOXEL_FORMAT) uniform readonly image3D volume;
layout(set = 0, binding = 1, rgba32f) uniform readonly image1D transfer_table;
layout(set = 0, binding = 2, rgba32f) uniform writeonly image2D out_image;
// Not `writeonly`: naga rejects write-only storage buffers.
layout(std430, set = 0, binding = 4) buffer SampleCounts {
    uint sample_counts[];
};

struct Ray {
    vec3 origin;
    vec3 dir; // unit length, so t is a world distance
};

// The ray through the centre of a pixel; image rows go down, screen y goes up.
Ray camera_ray(uvec2 pixel) {
    float x = (float(pixel.x) + 0.5) * params.pixel_scale.x - 1.0;
    float y = 1.0 - (float(pixel.y) + 0.5) * params.pixel_scale.y;
    int perspective = PERSPECTIVE;
    Ray ray;
    if (perspective != 0) {
        vec3 d = params.forward + x * params.right + y * params.up;
        ray.origin = params.eye;
        ray.dir = d / sqrt(dot(d, d));
    } else {
        ray.origin = params.eye + x * params.right + y * params.up;
        ray.dir = params.forward;
    }
    return ray;
}

// Slab test against the volume box: (t_enter, t_exit), empty when t_enter > t_exit.
// Rays start at their origin (t >= 0). A ray parallel to a slab is inside it or
// misses, without a division by zero, so rays on a face give no NaN.
vec2 intersect_box(Ray ray) {
    float t_enter = 0.0;
    float t_exit = 3.0e38;
    for (int axis = 0; axis < 3; ++axis) {
        float o = ray.origin[axis];
        float d = ray.dir[axis];
        float lo = params.box_min[axis];
        float hi = params.box_max[axis];
        if (d == 0.0) {
            if (o < lo || o > hi) {
                return vec2(1.0, 0.0);
            }
        } else {
            float t0 = (lo - o) / d;
            float t1 = (hi - o) / d;
            t_enter = max(t_enter, min(t0, t1));
            t_exit = min(t_exit, max(t0, t1));
        }
    }
    return vec2(t_enter, t_exit);
}

// Trilinear reconstruction from the 8 voxels around v (voxel coordinates,
// voxel centres at integers). Storage images have no sampler.
float sample_volume(vec3 v) {
    vec3 c = clamp(v, vec3(0.0), vec3(params.dims - 1));
    ivec3 i = min(ivec3(c), params.dims - 2);
    vec3 f = c - vec3(i);
    float c000 = imageLoad(volume, i).r;
    float c100 = imageLoad(volume, i + ivec3(1, 0, 0)).r;
    float c010 = imageLoad(volume, i + ivec3(0, 1, 0)).r;
    float c110 = imageLoad(volume, i + ivec3(1, 1, 0)).r;
    float c001 = imageLoad(volume, i + ivec3(0, 0, 1)).r;
    float c101 = imageLoad(volume, i + ivec3(1, 0, 1)).r;
    float c011 = imageLoad(volume, i + ivec3(0, 1, 1)).r;
    float c111 = imageLoad(volume, i + ivec3(1, 1, 1)).r;
    float c00 = c000 + f.x * (c100 - c000);
    float c10 = c010 + f.x * (c110 - c010);
    float c01 = c001 + f.x * (c101 - c001);
    float c11 = c011 + f.x * (c111 - c011);
    float c0 = c00 + f.y * (c10 - c00);
    float c1 = c01 + f.y * (c11 - c01);
    return c0 + f.z * (c1 - c0);
}

// Transfer function: the value's table coordinate, linear between entries.
vec4 classify(float value) {
    float x = clamp(value * params.tf_scale + params.tf_offset, 0.0, 1.0) * params.tf_last;
    int i = min(int(x), int(params.tf_last) - 1);
    float f = x - float(i);
    vec4 lo = imageLoad(transfer_table, i);
    vec4 hi = imageLoad(transfer_table, i + 1);
    return lo + f * (hi - lo);
}

#if LIGHTING
// Blinn-Phong with a headlight (light and eye along -dir, so the half vector
// is the light): the normal is the value gradient by central differences one
// voxel apart, in world units; both sides of a surface are lit alike. Where
// the gradient vanishes the sample keeps its colour, unshaded.
vec3 shade(vec3 rgb, vec3 v, vec3 dir) {
    vec3 g = vec3(
        sample_volume(v + vec3(1.0, 0.0, 0.0)) - sample_volume(v - vec3(1.0, 0.0, 0.0)),
        sample_volume(v + vec3(0.0, 1.0, 0.0)) - sample_volume(v - vec3(0.0, 1.0, 0.0)),
        sample_volume(v + vec3(0.0, 0.0, 1.0)) - sample_volume(v - vec3(0.0, 0.0, 1.0)));
    g = g * params.inv_spacing;
    float length2 = dot(g, g);
    if (length2 == 0.0) {
        return rgb;
    }
    float facing = abs(dot(g, dir)) / sqrt(length2);
    float diffuse = params.shading.x + params.shading.y * facing;
    float specular = params.shading.z * pow(facing, params.shading.w);
    return min(rgb * diffuse + vec3(specular), vec3(1.0));
}
#endif

// The classified (and, with LIGHTING, shaded) sample number j (counted from
// the ray's start) along the ray.
vec4 sample_ray(Ray ray, float t_start, int j) {
    vec3 p = ray.origin + (t_start + float(j) * params.sample_step) * ray.dir;
    vec3 v = (p - params.box_min) * params.inv_spacing;
    vec4 rgba = classify(sample_volume(v));
#if LIGHTING
    if (rgba.a > 0.0) { // transparent samples composite nothing: skip their gradient
        rgba.rgb = shade(rgba.rgb, v, ray.dir);
    }
#endif
    return rgba;
}

#if JITTER
// PCG hash (Jarzynski & Olano 2020): integer-exact on every device and on the CPU.
uint pcg_hash(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

// The pixel's offset of the ray start in [0, 1) unit steps: 24 random bits,
// exact in float.
float jitter_offset(uvec2 pixel) {
    uint h = pcg_hash((pixel.y * params.image_size.x + pixel.x) ^ pcg_hash(params.jitter_seed));
    return float(h >> 8u) * (1.0 / 16777216.0);
}
#endif

#if CORRECTION >= CORRECTION_POLYFIT
// The per-segment correction's factor, chosen at compile time so the module
// holds only that method's code.
float correction_factor(float a[MAX_OVERSAMPLE], int count, float inv_n) {
#if CORRECTION == CORRECTION_POLYFIT
    return polyfit_factor(a, count);
#elif CORRECTION == CORRECTION_EXACT
    return exact_factor(a, count);
#elif CORRECTION == CORRECTION_POLYFIT_REFINED
    return polyfit_refined_factor(a, count);
#else
    return pow_target_factor(a, count, inv_n);
#endif
}
#endif

// Segments: the ray from its box entry is cut into voxel-length segments;
// segment k holds samples j = kN .. kN + N - 1, and its first sample (j = kN) is
// the unit sample, at the very position unit sampling (N = 1) takes. The last
// segment may be partial: where the ray leaves mid-voxel it holds only the
// samples before the exit (at least its unit sample, as unit sampling takes
// it), and the per-segment corrections then solve for those samples against
// the same unit target (the missing samples count as transparent). Early
// termination is tested after whole segments, for every method alike.
// With JITTER the segments start at a per-pixel offset of [0, 1) unit steps
// past the box entry (a ray shorter than its offset takes no sample).
vec4 march(Ray ray, uvec2 pixel, out uint samples) {
    int n = OVERSAMPLE;
    vec2 span = intersect_box(ray);
#if JITTER
    span.x += jitter_offset(pixel) * params.unit_step;
#endif
    vec3 color = vec3(0.0);
    float alpha = 0.0;
    samples = 0u;
    if (span.x <= span.y) {
        float unit_length = (span.y - span.x) * params.inv_unit_step;
        int segments = int(unit_length) + 1;
        int last_count = min(n, int((unit_length - float(segments - 1)) * float(n)) + 1);
        float inv_n = 1.0 / float(n);
        for (int k = 0; k < segments; ++k) {
            int count = k == segments - 1 ? last_count : n;
#if CORRECTION >= CORRECTION_POLYFIT // the per-segment corrections
            {
                // All N slots are used; those past a partial segment's end are
                // transparent, a factor 1 in F and nothing when composited, so the
                // loops have the constant trip count N and unroll into registers.
                vec4 segment[MAX_OVERSAMPLE];
                float segment_alpha[MAX_OVERSAMPLE];
                [[unroll]] for (int s = 0; s < n; ++s) {
                    segment[s] = s < count ? sample_ray(ray, span.x, k * n + s) : vec4(0.0);
                    segment_alpha[s] = segment[s].a;
                }
                float p = 1.0; // N = 1: the unit sample alone, uncorrected
                if (n > 1) {
                    p = correction_factor(segment_alpha, n, inv_n);
                }
                [[unroll]] for (int s = 0; s < n; ++s) {
                    composite(color, alpha, segment[s].rgb, p * segment[s].a);
                }
            }
#else
            {
                // The constant trip count N (with the samples past a partial
                // segment's end skipped) lets the driver unroll this loop as it
                // does the per-segment ones: the methods are timed alike.
                [[unroll]] for (int s = 0; s < n; ++s) {
                    if (s < count) {
                        vec4 rgba = sample_ray(ray, span.x, k * n + s);
                        float a = rgba.a;
#if CORRECTION == CORRECTION_POW
                        if (n > 1) {
                            a = pow_correct(a, inv_n);
                        }
#endif
                        // CORRECTION_TABLE: the table itself holds corrected opacities.
                        composite(color, alpha, rgba.rgb, a);
                    }
                }
            }
#endif
            samples += uint(count);
            if (alpha >= params.termination) {
                break;
            }
        }
    }
    return vec4(color + (1.0 - alpha) * params.background, alpha);
}

void main() {
    uvec2 pixel = gl_GlobalInvocationID.xy + params.pixel_offset;
    if (pixel.x >= params.image_size.x || pixel.y >= params.image_size.y) {
        return;
    }
    Ray ray = camera_ray(pixel);
    uint samples;
    vec4 result = march(ray, pixel, samples);
    imageStore(out_image, ivec2(pixel), result);
    sample_counts[pixel.y * params.image_size.x + pixel.x] = samples;
}
