#version 450
// Test probe for src/gpu (not the renderer): it uses exactly the ray caster's
// interface (keep in sync with shaders/raycast.comp and src/gpu/pipeline.rs)
// and writes values the tests can predict.
// Rebuild: see src/gpu/testdata/README (glslangValidator, -DVOLUME_FORMAT=...).
#ifndef VOLUME_FORMAT
#define VOLUME_FORMAT r8
#endif
layout(local_size_x_id = 0, local_size_y_id = 1) in;

layout(set = 0, binding = 0, VOLUME_FORMAT) uniform readonly image3D volume;
layout(set = 0, binding = 1, rgba32f) uniform readonly image1D table;
layout(set = 0, binding = 2, rgba32f) uniform writeonly image2D result;
layout(set = 0, binding = 3) uniform Params {
    uint width;  // output width, for indexing sample_counts
    uint bias;   // added to every sample count, proves the uniforms arrive
} params;
layout(set = 0, binding = 4, std430) writeonly buffer Samples {
    uint sample_counts[];
};

void main() {
    ivec2 p = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(p, imageSize(result)))) {
        return;
    }
    ivec3 dims = imageSize(volume);
    // z advances every dims.x columns, so all three axes of the layout are checked.
    float v = imageLoad(volume, ivec3(p.x % dims.x, p.y % dims.y, (p.x / dims.x) % dims.z)).r;
    float g = imageLoad(table, p.x % imageSize(table)).g;
    imageStore(result, p, vec4(v, g, float(p.x), float(p.y)));
    sample_counts[uint(p.y) * params.width + uint(p.x)] = uint(p.x) + 1000u * uint(p.y) + params.bias;
}
