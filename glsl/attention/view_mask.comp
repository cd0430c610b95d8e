#version 450
// The view-aware attention mask of the official sketch cross-attention, as bits (true = the
// voxel may not attend to the patch): voxel n = i R^2 + j R + k of an R^3 grid has world centre
// ((2i+1)/R - 1, (2j+1)/R - 1, (2k+1)/R - 1); it projects with the sample's 3x4 matrix P to
// (u, v) = (P X)[0:2] / (P X)[2], rounded half to even and clamped to [0, 223]; its patch
// coordinates are row = (2v + 1)/224 * 8 - 0.5, col = (2(223 - u) + 1)/224 * 8 - 0.5; patch
// p = a * 16 + b is blocked when |(row, col) - (a, b)| > KERNEL - 1e-6. All in f32 (f32 was
// checked to give the official masks for every predefined view).
// Output: bits[(b R^3 + n) * 8 + p / 32], bit p % 32. One invocation per 32 patches.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint B = 1;
layout(constant_id = 2) const uint R = 8;
layout(constant_id = 3) const float THRESHOLD = 3.999999;  // KERNEL - 1e-6, rounded to f32
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Proj { float data[]; } proj;  // (B, 3, 4)
layout(set = 0, binding = 1) writeonly buffer Dst { uint data[]; } dst;

void main() {
    const uint n_voxels = R * R * R;
    const uint i = gl_GlobalInvocationID.x;
    if (i >= B * n_voxels * 8) {
        return;
    }
    const uint word = i % 8, n = (i / 8) % n_voxels, b = i / (8 * n_voxels);
    const vec4 xyz = vec4(vec3(2 * (n / (R * R)) + 1, 2 * ((n / R) % R) + 1, 2 * (n % R) + 1) / float(R) - 1.0, 1.0);
    const uint pb = b * 12;
    const vec3 hom = vec3(dot(vec4(proj.data[pb], proj.data[pb + 1], proj.data[pb + 2], proj.data[pb + 3]), xyz),
                          dot(vec4(proj.data[pb + 4], proj.data[pb + 5], proj.data[pb + 6], proj.data[pb + 7]), xyz),
                          dot(vec4(proj.data[pb + 8], proj.data[pb + 9], proj.data[pb + 10], proj.data[pb + 11]), xyz));
    const vec2 pix = clamp(roundEven(hom.xy / hom.z), 0.0, 223.0);
    const float row = (2.0 * pix.y + 1.0) / 224.0 * 8.0 - 0.5;
    const float col = (2.0 * (223.0 - pix.x) + 1.0) / 224.0 * 8.0 - 0.5;
    uint bits = 0;
    for (uint j = 0; j < 32; ++j) {
        const uint p = word * 32 + j;
        const vec2 d = vec2(row - float(p / 16), col - float(p % 16));
        if (sqrt(dot(d, d)) > THRESHOLD) {
            bits |= 1u << j;
        }
    }
    dst.data[i] = bits;
}
