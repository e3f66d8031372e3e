#version 450
// The voxcast ray caster: one invocation per pixel, front-to-back compositing
// of N samples per voxel length with the opacity correction chosen at
// pipeline creation. The CPU port is src/cpu/raycast.rs: the same functions,
// line by line and in the same order of operations, so that lavapipe (which
// does not fuse multiply-adds) and the f32 CPU reference agree to rounding.
//
// The host (src/shader.rs, RaycastVariant::defines) compiles one module per
// variant, defining:
//   VOXEL_FORMAT       r8, r16, r8_snorm, r16_snorm or r32f (with QUADS
//                      rgba8, ...): storage images that are read need a
//                      format qualifier, a compile-time token;
//   QUADS              1: each volume texel holds 4 voxels, its own and the
//                      three after it in x and y (src/gpu/quads.rs);
//   PER_SEGMENT        1: the correction is one factor per voxel segment,
//                      SEGMENT_FACTOR (a function of correction.glsl);
//   PREINTEGRATED      1: pre-integration: the intervals between samples
//                      composite their entries of the interval table
//                      (binding 10, src/preintegration.rs), not the samples;
//   SAMPLE_CORRECTION  where defined: the per-sample correction's function;
//   LIGHTING           1: gradient-based Blinn-Phong shading with a headlight;
//   JITTER             1: a seeded per-pixel offset of the ray start;
//   SKIP_EMPTY         1: empty-space skipping, leaping over voxel segments
//                      whose brick holds no opacity (the empty-space grid at
//                      binding 5) and over single segments whose unit
//                      sample's cell is clear (the clear-cell bits at binding 6);
//   PROBE              1: the probe instead of the ray caster (`probe_march`),
//                      with the other features off;
//   HARDWARE_INTERPOLATION 1: volume samples through the device's trilinear
//                      filter (bindings 7 and 8) instead of 8 loads;
//   COMPACT_SEGMENTS   1 (with PER_SEGMENT): a segment keeps 2 floats a sample,
//                      not 5, and classifies again when it composites
//                      (src/gpu/raycast.rs, Tuning::compact_segments);
//   BRICKED            1: one pass per brick of a partitioned volume
//                      (src/partition.rs, src/gpu/bricked.rs): the volume
//                      image holds the brick's voxels, and the pass composites
//                      the segments the brick owns, continuing from what the
//                      passes before it left in the output image;
//   PROJECTION         where defined: an intensity projection instead of
//                      `march`, the name of its function, with
//   PROJECTION_MODE    1 maximum, 2 minimum, 3 average;
//   CLIP               1: a crop box and clipping planes: a sample outside
//                      is dropped (`kept`), transparent and not read;
//   DEPTH              1: each ray's depth too (binding 9): the distance
//                      along it where the accumulated opacity first reaches
//                      depth_threshold, -1 (the host's +inf) where it never does;
//   ADAPTIVE           1 (with SKIP_EMPTY): adaptive sampling, N per brick
//                      (src/adaptive.rs): OVERSAMPLE is the largest N, and
//                      each segment takes its brick's N = 2^level, the level
//                      held in the empty-space grid's bytes above
//                      ADAPTIVE_LEVEL_SHIFT, and its level's row of the table.
// Only the code a variant uses is compiled in. Numbers that shape no code
// (N, projection, workgroup) are specialization constants.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require

#include "correction.glsl"

#ifdef NAGA_VALIDATION
// naga cannot read the spec-constant gl_WorkGroupSize that local_size_x_id
// produces; src/shader.rs's tests validate a twin of this module with a
// literal size.
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
#else
layout(local_size_x_id = 0, local_size_y_id = 1, local_size_z = 1) in;
#endif

// Specialization constants (SpecId in Rust; the ids are checked by reflection).
layout(constant_id = 2) const int OVERSAMPLE = 1;   // N, samples per voxel length, 1..=MAX_OVERSAMPLE
layout(constant_id = 4) const int PERSPECTIVE = 0;  // 0: orthographic, 1: perspective

// RaycastParams in src/params.rs (std140; the layout is checked by reflection).
struct ParamsData {
    vec3 eye;          float unit_step;     // ray origin (perspective) or view centre (orthographic); d0
    vec3 right;        float sample_step;   // screen x axis scaled to the view's half width; d0 / N
    vec3 up;           float inv_unit_step; // screen y axis scaled likewise; 1 / d0
    vec3 forward;      float termination;   // unit view direction; early-termination opacity
    vec3 box_min;      float tf_scale;      // box corner (world); value -> table coordinate scale
    vec3 box_max;      float tf_offset;     // opposite corner; ... and offset
    vec3 inv_spacing;  float tf_last;       // world -> voxel coordinates; table length - 1
    vec3 background;   float depth_threshold; // DEPTH: the opacity a depth is taken at
    ivec3 dims;        int brick_shift;     // voxels; SKIP_EMPTY: log2 of the brick size in cells
    uvec2 image_size;  vec2 pixel_scale;    // pixels; 2 / image_size
    ivec3 brick_dims;  uint jitter_seed;    // SKIP_EMPTY: bricks along x, y, z; JITTER's seed
    vec4 shading;      // LIGHTING: ambient, diffuse, specular, shininess
    vec3 inv_forward;  int level_table_stride; // 1 / forward (host-computed, shared by orthographic rays); ADAPTIVE: table entries between levels' rows
    ivec3 volume_origin; int pad2;          // BRICKED: the voxel of the volume image's first texel
    ivec3 volume_size;   int pad3;          // voxels of the volume image
    ivec3 owned_lo;      int pad4;          // BRICKED: the cells whose segments the pass composites,
    ivec3 owned_hi;      int pad5;          // [owned_lo, owned_hi) per axis
    vec3 crop_lo;        uint plane_count;  // CLIP: the crop box's first kept voxel coordinates; planes in use
    vec3 crop_hi;        float pad6;        // ... and its last
    vec4 clip_planes[MAX_CLIP_PLANES];      // CLIP: (n, d) in world units, keeping dot(n, p) + d >= 0
    uint gradient_point_count; float gradient_scale; float pad7; float pad8; // GRADIENT_OPACITY: points; gradient -> raw per world unit
    vec4 gradient_points[MAX_GRADIENT_POINTS]; // GRADIENT_OPACITY: (magnitude, factor, 0, 0)
};
layout(std140, set = 0, binding = 3) uniform Params {
    ParamsData data;
} params_block;
// A private copy of the uniform block, made once at the start of main, which
// every function reads: lavapipe loads uniform-block members lane by lane
// through offsets it cannot prove uniform, and from the copy they are
// registers.
ParamsData params;

// The tile of the image this dispatch renders (large images are split into
// several submissions): its first pixel (TILE_PUSH_BYTES in Rust).
layout(push_constant) uniform Tile {
    uvec2 pixel_offset;
    uint row_stride;  // the workgroup row permutation's stride (see main)
    uint counts_base; // the pixel index of sample_counts[0]: each tile binds
                      // only its range, since maxStorageBufferRange may not
                      // hold a whole frame's counts
} tile;

layout(set = 0, binding = 0, VOXEL_FORMAT) uniform readonly image3D volume;
layout(set = 0, binding = 1, rgba32f) uniform readonly image1D transfer_table;
// Read too by BRICKED passes, which continue from it.
layout(set = 0, binding = 2, rgba32f) uniform image2D out_image;
// Not `writeonly`: naga rejects write-only storage buffers.
layout(std430, set = 0, binding = 4) buffer SampleCounts {
    uint sample_counts[];
};
#if HARDWARE_INTERPOLATION
// The volume of binding 0 again, sampled, and a trilinear sampler clamped to
// the edge (src/gpu/resources.rs, Sampler::trilinear).
layout(set = 0, binding = 7) uniform texture3D volume_texture;
layout(set = 0, binding = 8) uniform sampler volume_sampler;
#endif
#if SKIP_EMPTY
// The empty-space grid (src/skip/bricks.rs): per brick the chessboard distance in
// bricks to the nearest occupied brick (0: occupied, sample it).
layout(set = 0, binding = 5, r8ui) uniform readonly uimage3D empty_space;
// The clear-cell bits (src/skip/clear_cells.rs): 4x4x2 cells to a word, a bit set
// where a segment whose unit sample lies in the cell composites nothing.
layout(set = 0, binding = 6, r32ui) uniform readonly uimage3D clear_cells;
#endif
#if PREINTEGRATED
// The interval table (src/preintegration.rs): texel (front, back) holds the
// premultiplied colour and the opacity of an interval of one sample step
// along which the table coordinate runs from entry front to entry back.
layout(set = 0, binding = 10, rgba32f) uniform readonly image2D interval_table;
#endif
#if ADAPTIVE && (!SKIP_EMPTY || BRICKED || PREINTEGRATED || defined(PROJECTION))
#error "ADAPTIVE is for unbricked compositing of samples, with the empty-space grid"
#endif
#if ADAPTIVE
// The first entry of the bound table's row for the level of the segment
// being sampled (set per segment in `march`): its N's corrected table.
int table_base = 0;
#endif
#if DEPTH
#if BRICKED || defined(PROJECTION)
#error "DEPTH is for unbricked compositing"
#endif
// Each pixel's depth, indexed as sample_counts.
layout(std430, set = 0, binding = 9) buffer Depths {
    float depths[];
};
// The ray's depth so far: -1 (set in main; the host reads it as +inf, a
// constant naga cannot take) until its opacity reaches depth_threshold,
// then the distance of that sample (>= 0: samples lie ahead of the ray's
// origin).
float depth;

// Takes the depth at ray distance t where `alpha`, the opacity after the
// sample there, is the first to reach the threshold.
void take_depth(float alpha, float t) {
    if (depth < 0.0 && alpha >= params.depth_threshold) {
        depth = t;
    }
}
#endif

// Ray geometry is `precise` (NoContraction): a device may otherwise fuse or
// reorder its multiply-adds, and where a sample's segment is picked by
// truncation an ulp there becomes a sample more or fewer. Additions and
// products are correctly rounded on every Vulkan device, so precise geometry
// built of them alone is bit-identical to the CPU's; that is all of the
// orthographic geometry (its reciprocal direction comes from the host).
// Perspective rays need a square root and a reciprocal per ray, which devices
// approximate: there a rare pixel may take one sample more or fewer than the
// CPU (tests/integration/gpu_matches_cpu.rs bounds their share).
struct Ray {
    vec3 origin;
    vec3 dir;     // unit length, so t is a world distance
    vec3 inv_dir; // 1 / dir, infinite where dir is 0
};

// The ray through the centre of a pixel; image rows go down, screen y goes up.
Ray camera_ray(uvec2 pixel) {
    precise float x = (float(pixel.x) + 0.5) * params.pixel_scale.x - 1.0;
    precise float y = 1.0 - (float(pixel.y) + 0.5) * params.pixel_scale.y;
    int perspective = PERSPECTIVE;
    Ray ray;
    if (perspective != 0) {
        precise vec3 d = params.forward + x * params.right + y * params.up;
        precise vec3 dir = d / sqrt(dot(d, d));
        ray.origin = params.eye;
        ray.dir = dir;
        ray.inv_dir = 1.0 / dir;
    } else {
        precise vec3 origin = params.eye + x * params.right + y * params.up;
        ray.origin = origin;
        ray.dir = params.forward;
        ray.inv_dir = params.inv_forward;
    }
    return ray;
}

// Slab test against the box [box_lo, box_hi]: (t_enter, t_exit), empty when
// t_enter > t_exit. Rays start at their origin (t >= 0). A ray parallel to a
// slab is inside it or misses, without a division by zero, so rays on a face
// give no NaN.
vec2 intersect_slabs(Ray ray, vec3 box_lo, vec3 box_hi) {
    float t_enter = 0.0;
    float t_exit = 3.0e38;
    for (int axis = 0; axis < 3; ++axis) {
        float o = ray.origin[axis];
        float d = ray.dir[axis];
        float lo = box_lo[axis];
        float hi = box_hi[axis];
        if (d == 0.0) {
            if (o < lo || o > hi) {
                return vec2(1.0, 0.0);
            }
        } else {
            precise float t0 = (lo - o) * ray.inv_dir[axis];
            precise float t1 = (hi - o) * ray.inv_dir[axis];
            t_enter = max(t_enter, min(t0, t1));
            t_exit = min(t_exit, max(t0, t1));
        }
    }
    return vec2(t_enter, t_exit);
}

// Slab test against the volume box.
vec2 intersect_box(Ray ray) {
    return intersect_slabs(ray, params.box_min, params.box_max);
}

// The 8 voxels of the cell a ray read last. At N samples per voxel length
// most consecutive samples lie in one cell, and they reuse its voxels: the
// same corners and weights as fresh loads, so the same value. On a GPU whose
// lanes branch (not lavapipe's: it masks, see docs/lavapipe.md) only the
// lanes that leave their cell load.
struct Cell {
    ivec3 index; // its lowest voxel; NO_CELL before the first load
    vec4 z0;     // c000, c100, c010, c110
    vec4 z1;     // c001, c101, c011, c111
};
const ivec3 NO_CELL = ivec3(-1);

// Trilinear reconstruction from the 8 voxels around v (voxel coordinates,
// voxel centres at integers): loaded from the storage image unless `cell`
// holds them, and weighed in f32; with HARDWARE_INTERPOLATION the device's
// filter instead.
float sample_volume(vec3 v, inout Cell cell) {
    vec3 c = clamp(v, vec3(0.0), vec3(params.dims - 1));
#if HARDWARE_INTERPOLATION
    // The filter's texel centres lie at (i + 0.5) / size: the same clamped
    // position, with the device's weights (a few fractional bits).
#if BRICKED
    vec3 u = (c - vec3(params.volume_origin) + 0.5) / vec3(params.volume_size);
#else
    vec3 u = (c + 0.5) / vec3(params.dims);
#endif
    return textureLod(sampler3D(volume_texture, volume_sampler), u, 0.0).r;
#else
    ivec3 i = min(ivec3(c), params.dims - 2);
    vec3 f = c - vec3(i);
    if (any(notEqual(i, cell.index))) {
        cell.index = i;
#if BRICKED
        ivec3 at = i - params.volume_origin; // the brick's own texels
#else
        ivec3 at = i;
#endif
#if QUADS
        // Each texel holds its voxel's quad, the voxel and the three after
        // it in x and y (src/gpu/quads.rs): the cell's 8 corners in 2 loads.
        cell.z0 = imageLoad(volume, at);
        cell.z1 = imageLoad(volume, at + ivec3(0, 0, 1));
#else
        cell.z0 = vec4(imageLoad(volume, at).r,
                       imageLoad(volume, at + ivec3(1, 0, 0)).r,
                       imageLoad(volume, at + ivec3(0, 1, 0)).r,
                       imageLoad(volume, at + ivec3(1, 1, 0)).r);
        cell.z1 = vec4(imageLoad(volume, at + ivec3(0, 0, 1)).r,
                       imageLoad(volume, at + ivec3(1, 0, 1)).r,
                       imageLoad(volume, at + ivec3(0, 1, 1)).r,
                       imageLoad(volume, at + ivec3(1, 1, 1)).r);
#endif
    }
    float c00 = cell.z0.x + f.x * (cell.z0.y - cell.z0.x);
    float c10 = cell.z0.z + f.x * (cell.z0.w - cell.z0.z);
    float c01 = cell.z1.x + f.x * (cell.z1.y - cell.z1.x);
    float c11 = cell.z1.z + f.x * (cell.z1.w - cell.z1.z);
    float c0 = c00 + f.y * (c10 - c00);
    float c1 = c01 + f.y * (c11 - c01);
    return c0 + f.z * (c1 - c0);
#endif
}

// A value's transfer-function table coordinate.
float table_coordinate(float value) {
    return clamp(value * params.tf_scale + params.tf_offset, 0.0, 1.0) * params.tf_last;
}

// The transfer function at table coordinate x in the bound table's row that
// starts at entry `row`, linear between entries.
vec4 classify_in_row(float x, int row) {
    int i = min(int(x), int(params.tf_last) - 1);
    float f = x - float(i);
    int at = row + i;
    vec4 lo = imageLoad(transfer_table, at);
    vec4 hi = imageLoad(transfer_table, at + 1);
    return lo + f * (hi - lo);
}

// The transfer function at table coordinate x (ADAPTIVE: in the row of the
// segment's level), linear between entries.
vec4 classify_at(float x) {
#if ADAPTIVE
    return classify_in_row(x, table_base);
#else
    return classify_in_row(x, 0);
#endif
}

// Transfer function: the value's table coordinate, linear between entries.
vec4 classify(float value) {
    return classify_at(table_coordinate(value));
}

#if LIGHTING || GRADIENT_OPACITY
// The value gradient at voxel coordinates v by central differences one voxel
// apart, per world unit (twice the derivative, in normalised values).
vec3 gradient(vec3 v) {
    Cell around; // the gradient's reads, apart from the ray's cell
    around.index = NO_CELL;
    vec3 g = vec3(
        sample_volume(v + vec3(1.0, 0.0, 0.0), around) - sample_volume(v - vec3(1.0, 0.0, 0.0), around),
        sample_volume(v + vec3(0.0, 1.0, 0.0), around) - sample_volume(v - vec3(0.0, 1.0, 0.0), around),
        sample_volume(v + vec3(0.0, 0.0, 1.0), around) - sample_volume(v - vec3(0.0, 0.0, 1.0), around));
    return g * params.inv_spacing;
}
#endif

#if GRADIENT_OPACITY
// The opacity factor of gradient g (src/gradient_opacity.rs): its magnitude
// in raw values per world unit, linear between the points, flat beyond.
float gradient_factor(vec3 g) {
    float m = sqrt(dot(g, g)) * params.gradient_scale;
    int count = int(params.gradient_point_count);
    if (m <= params.gradient_points[0].x) {
        return params.gradient_points[0].y;
    }
    for (int i = 1; i < count; ++i) {
        vec2 b = params.gradient_points[i].xy;
        if (m <= b.x) {
            vec2 a = params.gradient_points[i - 1].xy;
            return a.y + (m - a.x) / (b.x - a.x) * (b.y - a.y);
        }
    }
    return params.gradient_points[count - 1].y;
}
#endif

#if LIGHTING
// Blinn-Phong with a headlight (light and eye along -dir, so the half vector
// is the light): the normal is the gradient g; both sides of a surface are
// lit alike. Where the gradient vanishes the sample keeps its colour, unshaded.
vec3 shade(vec3 rgb, vec3 g, vec3 dir) {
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

// The world position of sample number j (counted from the ray's start).
vec3 sample_point(Ray ray, float t_start, int j) {
    precise vec3 p = ray.origin + (t_start + float(j) * params.sample_step) * ray.dir;
    return p;
}

// The voxel coordinates of world position p.
vec3 voxel_of(vec3 p) {
    precise vec3 v = (p - params.box_min) * params.inv_spacing;
    return v;
}

// The voxel coordinates of sample number j (counted from the ray's start).
vec3 sample_position(Ray ray, float t_start, int j) {
    return voxel_of(sample_point(ray, t_start, j));
}

#if CLIP
// Whether the sample at world position p, voxel coordinates v = voxel_of(p),
// is kept (the Cutaway in src/scene.rs): within the crop box give or take
// CROP_MARGIN of a voxel (so the samples on its faces stay, whatever their
// rounding), and on the kept side of every clipping plane.
bool kept(vec3 p, vec3 v) {
    if (any(lessThan(v, params.crop_lo - CROP_MARGIN)) || any(greaterThan(v, params.crop_hi + CROP_MARGIN))) {
        return false;
    }
    for (uint i = 0u; i < params.plane_count; ++i) {
        vec4 plane = params.clip_planes[i];
        precise float side = plane.x * p.x + plane.y * p.y + plane.z * p.z + plane.w;
        if (side < 0.0) {
            return false;
        }
    }
    return true;
}
#endif

#if CLIP
// The run [first, end) of the ray's segments (from t_start, `segments` in
// all) that can hold a kept sample: those that reach the crop box (widened
// by CROP_MARGIN) and the kept side of every plane, with one segment to
// spare at either end for rounding (`kept` decides within the run). The
// others hold only dropped samples, and are leapt over, uncounted.
ivec2 kept_segments(Ray ray, float t_start, int segments) {
    precise vec3 lo = params.box_min + (params.crop_lo - CROP_MARGIN) / params.inv_spacing;
    precise vec3 hi = params.box_min + (params.crop_hi + CROP_MARGIN) / params.inv_spacing;
    vec2 span = intersect_slabs(ray, lo, hi);
    for (uint i = 0u; i < params.plane_count; ++i) {
        vec4 plane = params.clip_planes[i];
        precise float along = plane.x * ray.dir.x + plane.y * ray.dir.y + plane.z * ray.dir.z;
        precise float at = plane.x * ray.origin.x + plane.y * ray.origin.y + plane.z * ray.origin.z + plane.w;
        if (along == 0.0) {
            if (at < 0.0) {
                return ivec2(0, 0);
            }
        } else {
            precise float t = -at / along;
            if (along > 0.0) {
                span.x = max(span.x, t);
            } else {
                span.y = min(span.y, t);
            }
        }
    }
    if (span.x > span.y) {
        return ivec2(0, 0);
    }
    float last = float(segments);
    precise float first = clamp(floor((span.x - t_start) * params.inv_unit_step) - 1.0, 0.0, last);
    precise float end = clamp(floor((span.y - t_start) * params.inv_unit_step) + 2.0, 0.0, last);
    return ivec2(int(first), int(end));
}
#endif

// A sample classified at v, its opacity times its gradient's factor with
// GRADIENT_OPACITY and its colour shaded with LIGHTING: one gradient for both.
vec4 lit(vec4 rgba, vec3 v, vec3 dir) {
#if LIGHTING || GRADIENT_OPACITY
    if (rgba.a > 0.0) { // transparent samples composite nothing: skip their gradient
        vec3 g = gradient(v);
#if GRADIENT_OPACITY
        rgba.a *= gradient_factor(g);
#endif
#if LIGHTING
        rgba.rgb = shade(rgba.rgb, g, dir);
#endif
    }
#endif
    return rgba;
}

// The opacity of table coordinate x at v: the table's, times the gradient's
// factor with GRADIENT_OPACITY (what `lit` leaves in alpha).
float opacity_at(float x, vec3 v) {
    float a = classify_at(x).a;
#if GRADIENT_OPACITY
    if (a > 0.0) {
        a *= gradient_factor(gradient(v));
    }
#endif
    return a;
}

// The colour of table coordinate x at v, shaded with LIGHTING: the compact
// segments' compositing pass, whose opacity `opacity_at` gave (so the
// gradient is taken again only to shade, never for the factor).
vec3 colour_at(float x, vec3 v, vec3 dir) {
    vec4 rgba = classify_at(x);
#if LIGHTING
    if (rgba.a > 0.0) {
        rgba.rgb = shade(rgba.rgb, gradient(v), dir);
    }
#endif
    return rgba.rgb;
}

// The classified (and, with LIGHTING, shaded) sample number j along the ray,
// which last read `cell`.
vec4 sample_ray(Ray ray, float t_start, int j, inout Cell cell) {
    vec3 p = sample_point(ray, t_start, j);
    vec3 v = voxel_of(p);
#if CLIP
    if (!kept(p, v)) {
        return vec4(0.0); // dropped: transparent, and no read
    }
#endif
    return lit(classify(sample_volume(v, cell)), v, ray.dir);
}

// Composites sample number j along the ray, classified (and lit) as `rgba`,
// for a weight of inv_n voxel lengths (1 / N, or ADAPTIVE's weight at a
// seam): corrected per sample (where SAMPLE_CORRECTION is defined; a weight
// of 1, N = 1, is the identity and takes no arithmetic) or as the table
// holds it (a baked correction's table holds corrected opacities).
void composite_weighted(inout vec3 color, inout float alpha, vec4 rgba, float inv_n, float t_start, int j) {
    float a = rgba.a;
#ifdef SAMPLE_CORRECTION
    if (inv_n < 1.0) {
        a = SAMPLE_CORRECTION(a, inv_n);
    }
#endif
    composite(color, alpha, rgba.rgb, a);
#if DEPTH
    take_depth(alpha, t_start + float(j) * params.sample_step);
#endif
}

// Composites sample number j along the ray, which last read `cell`, in a
// segment of 1 / inv_n samples.
void composite_sample(inout vec3 color, inout float alpha, Ray ray, float t_start, int j, float inv_n,
                      inout Cell cell) {
    composite_weighted(color, alpha, sample_ray(ray, t_start, j, cell), inv_n, t_start, j);
}

#if ADAPTIVE
// Sample j, a segment's first, classified and lit as `sample_ray` does. It
// takes the trapezoid rule's weight, (1 / N_before + 1 / N) / 2, at a seam,
// where the segment before was sampled at another N (docs/adaptive.md says
// why): a correction baked into the table takes the opacity of that weight
// from the two levels' rows, the row of the segment's level and the one at
// `other_row` (the same row but at a seam).
vec4 first_sample(Ray ray, float t_start, int j, int other_row, inout Cell cell) {
    vec3 p = sample_point(ray, t_start, j);
    vec3 v = voxel_of(p);
    vec4 rgba = vec4(0.0); // dropped by CLIP: transparent, and no read
#if CLIP
    if (kept(p, v))
#endif
    {
        float x = table_coordinate(sample_volume(v, cell));
        rgba = classify_at(x);
        if (other_row != table_base) {
            rgba.a = mean_depth_opacity(rgba.a, classify_in_row(x, other_row).a);
        }
        rgba = lit(rgba, v, ray.dir);
    }
    return rgba;
}
#endif

#if PREINTEGRATED
// The interval from table coordinate `front` to `back`, bilinear between the
// table's entries: premultiplied colour and opacity for one sample step.
vec4 interval_at(float front, float back) {
    int last = int(params.tf_last) - 1;
    int i = min(int(front), last);
    int j = min(int(back), last);
    float fi = front - float(i);
    float fj = back - float(j);
    vec4 c00 = imageLoad(interval_table, ivec2(i, j));
    vec4 c10 = imageLoad(interval_table, ivec2(i + 1, j));
    vec4 c01 = imageLoad(interval_table, ivec2(i, j + 1));
    vec4 c11 = imageLoad(interval_table, ivec2(i + 1, j + 1));
    vec4 lo = c00 + fi * (c10 - c00);
    vec4 hi = c01 + fi * (c11 - c01);
    return lo + fj * (hi - lo);
}

// Composites, times `weight` (1, or 0 for an interval that composites
// nothing: a multiplication, not a branch, which lavapipe would run anyway),
// the interval from table coordinate `front` to `back` that starts at sample
// j_front and is `length` sample steps long (1 but for the ray's last). A
// shorter interval keeps its entry's extinction per length (exact for the
// linear run of values the table assumes) and its mean colour. With
// LIGHTING and GRADIENT_OPACITY the gradient at its midpoint shades it and
// scales its opacity per voxel length, as `pow` scales a sample's: exact
// where the opacity is constant along the interval.
void composite_interval(inout vec3 color, inout float alpha, Ray ray, float t_start, int j_front,
                        float front, float back, float length, float weight) {
    vec4 interval = interval_at(front, back);
    vec3 rgb = interval.rgb; // premultiplied
    float a = interval.a;
#if LIGHTING || GRADIENT_OPACITY
    if (a > 0.0) { // transparent intervals composite nothing: skip their gradient
        precise vec3 mid = ray.origin + (t_start + (float(j_front) + 0.5 * length) * params.sample_step) * ray.dir;
        vec3 g = gradient(voxel_of(mid));
        float b = a;
#if GRADIENT_OPACITY
        float unit = 1.0 - pow(1.0 - a, float(OVERSAMPLE));
        b = 1.0 - pow(1.0 - gradient_factor(g) * unit, length * (1.0 / float(OVERSAMPLE)));
#else
        if (length < 1.0) {
            b = 1.0 - pow(1.0 - a, length);
        }
#endif
#if LIGHTING
        rgb = shade(rgb / a, g, ray.dir) * b;
#else
        rgb *= b / a;
#endif
        a = b;
    }
#else
    if (length < 1.0 && a > 0.0) { // the ray's last interval (folded away for the others)
        float b = 1.0 - pow(1.0 - a, length);
        rgb *= b / a;
        a = b;
    }
#endif
    composite_premultiplied(color, alpha, weight * rgb, weight * a);
}
#endif

// The cell (its lowest voxel) of the sample at voxel coordinates v: the
// 2x2x2 voxels sample_volume reads. The leap tests the brick grid and the
// clear-cell bits at the cell of each segment's unit sample, and a segment
// belongs to the brick that holds that cell.
ivec3 cell_of(vec3 v) {
    return min(ivec3(clamp(v, vec3(0.0), vec3(params.dims - 1))), params.dims - 2);
}

#if SKIP_EMPTY

// How many voxel segments from segment k on composite nothing: 0 when the
// brick of `cell`, the cell of segment k's unit sample (at voxel coordinates
// v), is occupied. A segment's samples stay within one cell of its unit
// sample's on every axis, and the bricks' value ranges cover one cell around
// their own (src/skip/bricks.rs), so every sample of a segment whose unit
// sample lies in an empty brick has opacity 0 exactly. A brick at distance d
// has only empty bricks within d - 1 of it, so the leap runs on to the last
// segment whose unit sample is sure (by LEAP_MARGIN) to stay in that cube,
// stepping `segment_voxels` (voxels per segment along the ray) at a time;
// `segment_rate` is its reciprocal (per ray: a multiplication here, not a
// division). The leap only saves tests: it passes no segment the test would
// sample, so devices that round differently still sample the same segments.
// `brick` is the grid's byte for the brick (with ADAPTIVE its level too).
int empty_segments(ivec3 cell, vec3 v, vec3 segment_voxels, vec3 segment_rate, out uint brick) {
    ivec3 b = cell >> params.brick_shift;
    brick = imageLoad(empty_space, b).r;
#if ADAPTIVE
    int d = int(brick & ADAPTIVE_DISTANCE_MASK);
#else
    int d = int(brick);
#endif
    if (d == 0) {
        return 0;
    }
    // The cube's cells span [lo, hi) of clamped coordinates; where it reaches
    // the volume's faces it reaches past them (positions there clamp into it).
    float size = float(1 << params.brick_shift);
    float steps = 1.0e6;
    for (int axis = 0; axis < 3; ++axis) {
        int first = b[axis] - (d - 1);
        int last = b[axis] + (d - 1);
        float lo = first <= 0 ? -1.0e30 : float(first) * size;
        float hi = last >= params.brick_dims[axis] - 1 ? 1.0e30 : float(last + 1) * size;
        float step = segment_voxels[axis];
        if (step > 0.0) {
            steps = min(steps, (hi - v[axis] - LEAP_MARGIN) * segment_rate[axis]);
        } else if (step < 0.0) {
            steps = min(steps, (v[axis] - lo - LEAP_MARGIN) * -segment_rate[axis]);
        }
    }
    return 1 + int(max(steps, 0.0));
}

// Whether `cell`, the cell of a segment's unit sample, is clear: the segment
// composites nothing (src/skip/clear_cells.rs: under the paper's target every
// sample in the cell has opacity 0, so p = 0; otherwise every sample in it
// and in the cells next to it).
bool clear_cell(ivec3 i) {
    uint word = imageLoad(clear_cells, i >> ivec3(2, 2, 1)).r;
    return ((word >> uint((i.x & 3) | (i.y & 3) << 2 | (i.z & 1) << 4)) & 1u) != 0u;
}
#endif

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

// The samples (1..=n) of the last of the `segments` voxel segments of the
// ray from span.x to span.y at n samples per voxel length.
int last_segment_samples(vec2 span, int segments, int n) {
    precise float unit_length = (span.y - span.x) * params.inv_unit_step;
    precise float last_samples = (unit_length - float(segments - 1)) * float(n);
    return min(n, int(last_samples) + 1);
}

// How the ray from span.x to span.y (span.x <= span.y) is cut into voxel
// segments of N samples (see `march`): the segments, and the samples of the
// last one (1..=N).
ivec2 segment_layout(vec2 span) {
    precise float unit_length = (span.y - span.x) * params.inv_unit_step;
    int segments = int(unit_length) + 1;
    return ivec2(segments, last_segment_samples(span, segments, OVERSAMPLE));
}

#if PREINTEGRATED
// The length in sample steps, in [0, 1], of the interval from the ray's last
// sample to its exit (see `segment_layout`).
float exit_length(vec2 span, int segments, int last_count) {
    precise float unit_length = (span.y - span.x) * params.inv_unit_step;
    precise float past_last = (unit_length - float(segments - 1)) * float(OVERSAMPLE) - float(last_count - 1);
    return clamp(past_last, 0.0, 1.0);
}
#endif

#if BRICKED
// Whether the unit sample of segment k has passed `plane` along `axis`: its
// cell is at or above the plane on a ray going up the axis, below it on one
// going down.
bool past_plane(Ray ray, float t_start, int k, int axis, int plane) {
    int c = cell_of(sample_position(ray, t_start, k * OVERSAMPLE))[axis];
    return ray.dir[axis] > 0.0 ? c >= plane : c < plane;
}

// The first segment (0..=segments) whose unit sample has passed `plane`
// along `axis` (ray.dir[axis] != 0). Every step of sample_position rounds
// monotonically, so along a ray the cells of the unit samples are monotone
// in k and `past_plane` holds from one segment on: an estimate from the
// plane's distance along the ray, then exact steps to that segment.
int first_past(Ray ray, float t_start, int segments, int axis, int plane) {
    float world = params.box_min[axis] + float(plane) / params.inv_spacing[axis];
    float t = (world - ray.origin[axis]) * ray.inv_dir[axis];
    float estimate = floor((t - t_start) * params.inv_unit_step);
    int k = int(clamp(estimate, 0.0, float(segments)));
    while (k > 0 && past_plane(ray, t_start, k - 1, axis, plane)) {
        --k;
    }
    while (k < segments && !past_plane(ray, t_start, k, axis, plane)) {
        ++k;
    }
    return k;
}

// The segments [first, end) of the ray that this pass's brick owns: those
// whose unit sample's cell lies in [owned_lo, owned_hi). A brick is a box of
// cells, so they are one run of k; the bricks before it in visibility order
// own the segments before (src/partition.rs).
ivec2 owned_segments(Ray ray, float t_start, int segments) {
    int first = 0;
    int end = segments;
    for (int axis = 0; axis < 3; ++axis) {
        int lo = params.owned_lo[axis];
        int hi = params.owned_hi[axis];
        float d = ray.dir[axis];
        if (d == 0.0) {
            // The ray keeps one cell along the axis.
            int c = cell_of(sample_position(ray, t_start, 0))[axis];
            if (c < lo || c >= hi) {
                return ivec2(0, 0);
            }
        } else {
            first = max(first, first_past(ray, t_start, segments, axis, d > 0.0 ? lo : hi));
            end = min(end, first_past(ray, t_start, segments, axis, d > 0.0 ? hi : lo));
        }
    }
    return ivec2(first, max(first, end));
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
// With SKIP_EMPTY whole segments whose brick is empty are leapt over (k
// advances, so every other sample keeps its position; skipped segments take
// and count no samples), in a loop of their own: on SIMD devices (lavapipe
// runs both sides of a divergent branch) lanes in empty space leap ahead
// cheaply while the others wait, and every pass of the outer loop samples.
// The leap also passes over each segment whose unit sample's cell is clear
// (src/skip/clear_cells.rs): one bit read instead of N samples. A segment in
// a cell that is not clear is sampled whole: the leap takes no sample, since
// an `if` there runs for all lanes of a SIMD vector whenever one takes it.
// With BRICKED the pass takes only the segments its brick owns, from the
// colour, opacity and samples `before` the bricks in front of it left (a ray
// they ended stays ended), and leaves the background to the host.
#ifndef PROJECTION
vec4 march(Ray ray, uvec2 pixel, vec4 before, inout uint samples) {
    int n = OVERSAMPLE;
    precise vec2 span = intersect_box(ray);
#if JITTER
    span.x += jitter_offset(pixel) * params.unit_step;
#endif
    vec3 color = before.rgb;
    float alpha = before.a;
#if BRICKED
    if (alpha >= params.termination) {
        return before;
    }
#endif
    if (span.x <= span.y) {
        ivec2 cut = segment_layout(span);
        int segments = cut.x;
        int last_count = cut.y;
        int k = 0;
        int end = segments;
#if BRICKED
        ivec2 owned = owned_segments(ray, span.x, segments);
        k = owned.x;
        end = owned.y;
#endif
#if CLIP
        ivec2 run = kept_segments(ray, span.x, segments);
        k = max(k, run.x);
        end = min(end, run.y);
#endif
        float inv_n = 1.0 / float(n);
#if SKIP_EMPTY
        vec3 segment_voxels = ray.dir * (float(n) * params.sample_step) * params.inv_spacing;
        vec3 segment_rate = 1.0 / segment_voxels; // used only where segment_voxels != 0
#endif
        Cell cell; // the cell the ray's samples last read
        cell.index = NO_CELL;
#if PREINTEGRATED
        // The last sample taken (-1: none yet) and its table coordinate: the
        // front of the next interval; for a pass or a clipped run that starts
        // past the ray's first segment, the sample before it.
        int front_sample = -1;
        float front_x = 0.0;
        int first = k; // this pass's (or clipped run's) first segment
        if (k > 0 && k < end) {
            front_sample = k * n - 1;
            front_x = table_coordinate(sample_volume(sample_position(ray, span.x, front_sample), cell));
        }
#endif
        uint unit_brick = 0u; // the grid's byte for segment k's brick (ADAPTIVE: its N's level)
#if ADAPTIVE
        int sampled_segment = -1; // the last segment sampled (-1: none yet) and its level
        int sampled_level = 0;
#endif
        while (k < end) {
#if SKIP_EMPTY
            while (k < end) {
                // Segment k's unit sample's position, where the leap tests.
                vec3 v = sample_position(ray, span.x, k * n);
#if BRICKED
                // The brick's own grid and bits, over its voxels (positions
                // and cells from volume_origin on: exact differences).
                vec3 at = v - vec3(params.volume_origin);
                ivec3 at_cell = cell_of(v) - params.volume_origin;
#else
                vec3 at = v;
                ivec3 at_cell = cell_of(v);
#endif
                int leap = empty_segments(at_cell, at, segment_voxels, segment_rate, unit_brick);
                if (leap == 0 && clear_cell(at_cell)) {
                    leap = 1; // the segment composites nothing
                }
                if (leap == 0) {
                    break;
                }
                k += leap;
            }
            if (k >= end) {
                break;
            }
#endif
            // The segment's N (with ADAPTIVE its brick's, 2^level), the steps
            // of the sample index j (in units of d0 / OVERSAMPLE) between its
            // samples, 1 / its N, and its samples.
#if ADAPTIVE
            int level = int(unit_brick >> ADAPTIVE_LEVEL_SHIFT);
            int segment_n = 1 << level;
            int stride = n >> level;
            float segment_inv_n = ldexp(1.0, -level); // exact, as 1 / N on the CPU
            table_base = level * params.level_table_stride;
            int count = k == segments - 1 ? last_segment_samples(span, segments, segment_n) : segment_n;
#else
            int segment_n = n;
            int stride = 1;
            float segment_inv_n = inv_n;
            int count = k == segments - 1 ? last_count : n;
#endif
#if PER_SEGMENT
            {
                // All N slots are used; those past a partial segment's end are
                // transparent, a factor 1 in F and nothing when composited, so the
                // loops have the constant trip count N and unroll into registers.
                float segment_alpha[MAX_OVERSAMPLE];
#if COMPACT_SEGMENTS
                // A slot keeps only what the factor and the compositing need, its
                // opacity and its table coordinate (2N live floats, not 5N: a
                // GPU's occupancy at large N); the compositing pass classifies
                // (and shades) again from the same coordinate, the same colour.
                float segment_x[MAX_OVERSAMPLE];
                [[unroll]] for (int s = 0; s < n; ++s) {
                    segment_x[s] = 0.0;
                    segment_alpha[s] = 0.0;
                    if (s < count) {
                        vec3 p = sample_point(ray, span.x, k * n + s * stride);
                        vec3 v = voxel_of(p);
#if CLIP
                        if (kept(p, v))
#endif
                        {
                            segment_x[s] = table_coordinate(sample_volume(v, cell));
                            segment_alpha[s] = opacity_at(segment_x[s], v);
                        }
                    }
                }
#else
                vec4 segment[MAX_OVERSAMPLE];
                [[unroll]] for (int s = 0; s < n; ++s) {
                    segment[s] = s < count ? sample_ray(ray, span.x, k * n + s * stride, cell) : vec4(0.0);
                    segment_alpha[s] = segment[s].a;
                }
#endif
                float p = 1.0; // N = 1: the unit sample alone, uncorrected
                if (segment_n > 1) {
                    p = SEGMENT_FACTOR(segment_alpha, segment_n, segment_inv_n);
                }
                [[unroll]] for (int s = 0; s < n; ++s) {
#if COMPACT_SEGMENTS
                    vec3 rgb = vec3(0.0);
                    if (s < count) {
                        vec3 v = sample_position(ray, span.x, k * n + s * stride);
                        rgb = colour_at(segment_x[s], v, ray.dir);
                    }
#else
                    vec3 rgb = segment[s].rgb;
#endif
                    composite(color, alpha, rgb, p * segment_alpha[s]);
#if DEPTH
                    take_depth(alpha, span.x + float(k * n + s * stride) * params.sample_step);
#endif
                }
            }
#elif PREINTEGRATED
            {
                // Segment k composites the intervals that end at its samples:
                // from the sample before its first (the last of segment k - 1:
                // carried over, or read again after a leap) and on between its
                // own. The ray's first sample ends none. With CLIP an interval
                // composites where its back end is kept (as a sample stands
                // for the step after it in the other methods, an interval for
                // the step before).
                int j = k * n;
#if SKIP_EMPTY
                if (front_sample != j - 1) { // after a leap
                    front_x = table_coordinate(sample_volume(sample_position(ray, span.x, j - 1), cell));
                }
#endif
                [[unroll]] for (int s = 0; s < n; ++s) {
                    if (s < count) {
                        vec3 p = sample_point(ray, span.x, j + s);
                        vec3 v = voxel_of(p);
                        float back_x = table_coordinate(sample_volume(v, cell));
                        float weight = j + s > 0 ? 1.0 : 0.0;
#if CLIP
                        weight = kept(p, v) ? weight : 0.0;
#endif
                        composite_interval(color, alpha, ray, span.x, j + s - 1, front_x, back_x, 1.0, weight);
#if DEPTH
                        take_depth(alpha, span.x + float(j + s) * params.sample_step);
#endif
                        front_x = back_x;
                    }
                }
                front_sample = j + count - 1;
            }
#elif ADAPTIVE
            // The first sample takes the trapezoid rule's weight where the
            // segment before it was sampled at another N. After a leap it
            // takes its own: the leapt segment's brick (or clear cell) holds
            // this sample's value too, so it composites nothing either way.
            bool seam = sampled_segment >= 0 && sampled_segment == k - 1 && sampled_level != level;
            float first_inv_n = seam ? 0.5 * (segment_inv_n + ldexp(1.0, -sampled_level)) : segment_inv_n;
            int other_row = seam ? sampled_level * params.level_table_stride : table_base;
            composite_weighted(color, alpha, first_sample(ray, span.x, k * n, other_row, cell), first_inv_n, span.x, k * n);
            // The rest in a loop of the segment's own count: it runs until
            // its last lane is done, where the unrolled loop below would run
            // OVERSAMPLE times on lavapipe, which executes both sides of an `if`.
            for (int s = 1; s < count; ++s) {
                composite_sample(color, alpha, ray, span.x, k * n + s * stride, segment_inv_n, cell);
            }
            sampled_segment = k;
            sampled_level = level;
#else
            // The constant trip count N (with the samples past a partial
            // segment's end skipped) lets the driver unroll this loop as it
            // does the per-segment ones, so the methods are timed alike.
            [[unroll]] for (int s = 0; s < n; ++s) {
                if (s < count) {
                    composite_sample(color, alpha, ray, span.x, k * n + s, inv_n, cell);
                }
            }
#endif
            samples += uint(count);
            ++k;
            if (alpha >= params.termination) {
                break;
            }
        }
#if PREINTEGRATED
        // The ray's last interval, from its last sample to the exit over its
        // true length, where this pass owns the ray's last segment (its run
        // of segments is not empty and ends there) and took or leapt over it
        // (once a ray, after its segments, since lavapipe
        // runs an `if` inside the loop on every pass). After a leap the last
        // sample is read again: the interval is then transparent but for
        // rounding (the exit lies less than a voxel from the segment's unit
        // sample), and taken whole the image does not depend on it.
        int last_sample = (segments - 1) * n + last_count - 1;
        if (first < end && end == segments && k >= segments) {
            if (front_sample != last_sample) {
                front_x = table_coordinate(sample_volume(sample_position(ray, span.x, last_sample), cell));
            }
            float tail = exit_length(span, segments, last_count);
            precise vec3 p = ray.origin + span.y * ray.dir;
            vec3 v = voxel_of(p);
            float back_x = table_coordinate(sample_volume(v, cell));
            // An exit at the last sample composites nothing (and takes no pow of length 0).
            float weight = tail > 0.0 ? 1.0 : 0.0;
            float length = tail > 0.0 ? tail : 1.0;
#if CLIP
            weight = kept(p, v) ? weight : 0.0;
#endif
            composite_interval(color, alpha, ray, span.x, last_sample, front_x, back_x, length, weight);
#if DEPTH
            take_depth(alpha, span.y);
#endif
        }
#endif
    }
#if BRICKED
    return vec4(color, alpha); // premultiplied: the host adds the background once
#else
    return vec4(color + (1.0 - alpha) * params.background, alpha);
#endif
}
#endif

#ifdef PROJECTION
// An intensity projection, VTK's MaximumIntensity (PROJECTION_MODE 1),
// MinimumIntensity (2) or AverageIntensity (3) blend mode, named
// maximum_intensity, minimum_intensity or average_intensity: the same rays
// and samples as `march` (jitter too), the largest, smallest or mean window
// coordinate u = value * tf_scale + tf_offset (unclamped) of all of them,
// and the transfer function at u (clamped to the table) over the
// background. Nothing is composited, so no correction applies. The ray
// stops early only where that is exact: a maximum at the table's top, a
// minimum at its bottom, where the clamp makes further samples change
// nothing; an average takes every sample.
vec4 PROJECTION(Ray ray, uvec2 pixel, out uint samples) {
    int n = OVERSAMPLE;
    precise vec2 span = intersect_box(ray);
#if JITTER
    span.x += jitter_offset(pixel) * params.unit_step;
#endif
    samples = 0u;
    if (span.x > span.y) {
        return vec4(params.background, 0.0);
    }
    ivec2 cut = segment_layout(span);
    int total = (cut.x - 1) * n + cut.y;
#if PROJECTION_MODE == 1
    float u = -3.0e38;
#elif PROJECTION_MODE == 2
    float u = 3.0e38;
#else
    float u = 0.0;
#endif
    Cell cell; // the cell the ray's samples last read
    cell.index = NO_CELL;
    int j_first = 0;
#if CLIP
    ivec2 run = kept_segments(ray, span.x, cut.x);
    j_first = run.x * n;
    total = min(total, run.y * n);
#endif
    for (int j = j_first; j < total; ++j) {
        vec3 p = sample_point(ray, span.x, j);
        vec3 v = voxel_of(p);
#if CLIP
        if (!kept(p, v)) {
            continue; // dropped: not a sample of the projection
        }
#endif
        float w = sample_volume(v, cell) * params.tf_scale + params.tf_offset;
        ++samples;
#if PROJECTION_MODE == 1
        u = max(u, w);
        if (u >= 1.0) {
            break;
        }
#elif PROJECTION_MODE == 2
        u = min(u, w);
        if (u <= 0.0) {
            break;
        }
#else
        u += w;
#endif
    }
#if CLIP
    if (samples == 0u) {
        return vec4(params.background, 0.0); // every sample dropped
    }
#endif
#if PROJECTION_MODE == 3
    u /= float(samples);
#endif
    vec4 rgba = classify_at(clamp(u, 0.0, 1.0) * params.tf_last);
    return vec4(rgba.a * rgba.rgb + (1.0 - rgba.a) * params.background, rgba.a);
}
#endif

#if PROBE
// The probe, a limit to measure `march` against (src/gpu/raycast.rs,
// PreparedScene::probe): the same rays and sample positions, every sample
// from the box entry to the exit, each with the 8 loads of a fresh cell, and
// their maximum where `march` classifies and composites: in grey, opaque; a
// ray that takes no sample leaves the background with opacity 0, as the
// pixels outside the rendered rectangle.
vec4 probe_march(Ray ray, out uint samples) {
    int n = OVERSAMPLE;
    precise vec2 span = intersect_box(ray);
    float m = 0.0;
    samples = 0u;
    if (span.x <= span.y) {
        ivec2 cut = segment_layout(span);
        int total = (cut.x - 1) * n + cut.y;
        for (int j = 0; j < total; ++j) {
            Cell fresh;
            fresh.index = NO_CELL;
            m = max(m, sample_volume(sample_position(ray, span.x, j), fresh));
        }
        samples = uint(total);
        return vec4(vec3(m), 1.0);
    }
    return vec4(params.background, 0.0);
}
#endif

void main() {
    params = params_block.data; // see `params`
    // Within a workgroup, every 8 consecutive invocations along x (one SIMD
    // vector on lavapipe) take a 4x2 block of pixels rather than a row of 8:
    // closer rays, which take more alike numbers of samples. A permutation of
    // the workgroup's pixels (where its width is a multiple of 8 and its
    // height even; otherwise the identity), so the image is the same.
    uvec2 l = gl_LocalInvocationID.xy;
    if (gl_WorkGroupSize.x % 8u == 0u && gl_WorkGroupSize.y % 2u == 0u) {
        l = uvec2((l.x & ~7u) | (l.x & 3u) | ((l.y & 1u) << 2), (l.y & ~1u) | ((l.x >> 2) & 1u));
    }
    // Workgroup rows are permuted (row_stride is coprime to their number):
    // lavapipe gives each thread one contiguous run of workgroup ids, and the
    // permutation spreads every run over the whole tile, so that the threads
    // get alike shares of the busy part of the image.
    uvec2 group = uvec2(gl_WorkGroupID.x, (gl_WorkGroupID.y * tile.row_stride) % gl_NumWorkGroups.y);
    uvec2 pixel = group * gl_WorkGroupSize.xy + l + tile.pixel_offset;
    if (pixel.x >= params.image_size.x || pixel.y >= params.image_size.y) {
        return;
    }
    Ray ray = camera_ray(pixel);
    uint index = pixel.y * params.image_size.x + pixel.x - tile.counts_base;
    uint samples = 0u;
#if DEPTH
    depth = -1.0;
#endif
#if PROBE
    vec4 result = probe_march(ray, samples);
#elif defined(PROJECTION)
    vec4 result = PROJECTION(ray, pixel, samples);
#elif BRICKED
    samples = sample_counts[index];
    vec4 result = march(ray, pixel, imageLoad(out_image, ivec2(pixel)), samples);
#else
    vec4 result = march(ray, pixel, vec4(0.0), samples);
#endif
    imageStore(out_image, ivec2(pixel), result);
    sample_counts[index] = samples;
#if DEPTH
    depths[index] = depth;
#endif
}
