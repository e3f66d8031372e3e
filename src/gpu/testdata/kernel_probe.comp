#version 450
// Test probe for Gpu::kernel / run_kernel (src/gpu/kernel.rs), not the renderer:
// results[i] = values[i] * SCALE + push.offset for i < push.count.
// Rebuild: see src/gpu/testdata/README.
layout(local_size_x_id = 0) in;

// Any id but 0 (the workgroup size): proves other constants arrive.
layout(constant_id = 1) const float SCALE = 2.0;

layout(set = 0, binding = 0, std430) readonly buffer Values {
    float values[];
};
layout(set = 0, binding = 1, std430) writeonly buffer Results {
    float results[];
};
layout(push_constant, std430) uniform Push {
    float offset;
    uint count;
} push;

void main() {
    // The flat index over run_kernel's grid (2-D when one row of groups is not enough).
    uint i = gl_GlobalInvocationID.y * gl_NumWorkGroups.x * gl_WorkGroupSize.x
           + gl_GlobalInvocationID.x;
    if (i >= push.count) {
        return;
    }
    results[i] = values[i] * SCALE + push.offset;
}
