#version 450
// Triangle rasteriser, one invocation per triangle: project with the camera matrix, walk the
// triangle's pixel box, test each pixel centre with edge functions (inclusive, so shared edges
// leave no gaps) and interpolate the depth (NDC z, affine in screen space).
// Two passes of the same code (so depths match bit for bit): WRITE_IDS = 0 keeps the nearest
// depth per pixel (atomicMin on the float bits, which order like the values for depths in
// [0, 1]); WRITE_IDS = 1 then takes the lowest triangle id whose depth equals the kept one
// (deterministic on ties).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "raster_common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint TRIANGLES = 1;
layout(constant_id = 2) const uint WIDTH = 1;
layout(constant_id = 3) const uint HEIGHT = 1;
layout(constant_id = 4) const bool WRITE_IDS = false;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Camera { float data[]; } camera;  // see raster_common.glsl
layout(set = 0, binding = 1) readonly buffer Positions { float data[]; } positions;  // xyz per vertex
layout(set = 0, binding = 2) readonly buffer Indices { uint data[]; } indices;  // 3 per triangle
layout(set = 0, binding = 3) buffer Depth { uint data[]; } depth;  // WIDTH * HEIGHT, cleared to ~0
layout(set = 0, binding = 4) buffer Ids { uint data[]; } ids;  // WIDTH * HEIGHT, cleared to ~0

vec3 screen_vertex(uint v) {
    const vec4 p = vec4(positions.data[3u * v], positions.data[3u * v + 1u], positions.data[3u * v + 2u], 1.0);
    return project(CAMERA_MATRIX(camera.data), p, WIDTH, HEIGHT);
}

void main() {
    GRID_STRIDE_LOOP(t, TRIANGLES, WG) {
        const vec3 s0 = screen_vertex(indices.data[3u * t]);
        const vec3 s1 = screen_vertex(indices.data[3u * t + 1u]);
        const vec3 s2 = screen_vertex(indices.data[3u * t + 2u]);
        const float area = edge(s0.xy, s1.xy, s2.xy);
        // Behind the camera (project gives z < 0), degenerate, or not a number: skipped.
        if (!(abs(area) > 1e-12) || min(s0.z, min(s1.z, s2.z)) < 0.0) {
            continue;
        }
        const float sgn = area > 0.0 ? 1.0 : -1.0;
        const vec2 lo = max(ceil(min(s0.xy, min(s1.xy, s2.xy)) - 0.5), vec2(0.0));
        const vec2 hi = min(floor(max(s0.xy, max(s1.xy, s2.xy)) - 0.5), vec2(WIDTH - 1u, HEIGHT - 1u));
        for (float y = lo.y; y <= hi.y; y += 1.0) {
            for (float x = lo.x; x <= hi.x; x += 1.0) {
                const vec2 p = vec2(x + 0.5, y + 0.5);
                const float w0 = sgn * edge(s1.xy, s2.xy, p);
                const float w1 = sgn * edge(s2.xy, s0.xy, p);
                const float w2 = sgn * edge(s0.xy, s1.xy, p);
                if (w0 < 0.0 || w1 < 0.0 || w2 < 0.0) {
                    continue;
                }
                const float z = (w0 * s0.z + w1 * s1.z + w2 * s2.z) / (sgn * area);
                if (!(z >= 0.0 && z <= 1.0)) {
                    continue;
                }
                const uint pixel = uint(y) * WIDTH + uint(x);
                if (WRITE_IDS) {
                    if (depth.data[pixel] == floatBitsToUint(z)) {
                        atomicMin(ids.data[pixel], t);
                    }
                } else {
                    atomicMin(depth.data[pixel], floatBitsToUint(z));
                }
            }
        }
    }
}
