// Shared helpers for las-vk kernels. Included with `#include "common.glsl"`.
#ifndef LASVK_COMMON_GLSL
#define LASVK_COMMON_GLSL

#extension GL_GOOGLE_include_directive : require

// Ceiling division for workgroup arithmetic.
uint div_up(uint a, uint b) { return (a + b - 1u) / b; }

// SiLU in f32: x * sigmoid(x). exp overflow for very negative x gives x / inf = -0, the limit.
float silu(float x) { return x / (1.0 + exp(-x)); }

// Linear index of this invocation across a 1D grid-stride loop, and its stride. Dispatches are
// capped at 65535 groups per dimension, so large tensors loop.
#define GRID_STRIDE_LOOP(i, n, wg) \
    for (uint i = gl_GlobalInvocationID.x; i < (n); i += gl_NumWorkGroups.x * (wg))

#endif
