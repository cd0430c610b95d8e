#version 450
// Exclusive prefix sum of u32 values, pass 1 of 2: each workgroup scans one block of
// WG * ITEMS values (ITEMS consecutive per invocation, then a shared-memory scan of the
// invocation totals), writes the in-block exclusive prefixes and the block total.
// scan_top.comp then scans the block totals; the consumer adds block_sums[i / (WG * ITEMS)].
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;  // power of two
layout(constant_id = 1) const uint ITEMS = 8;
layout(constant_id = 2) const uint N = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Values { uint data[]; } values;
layout(set = 0, binding = 1) writeonly buffer Prefix { uint data[]; } prefix;
layout(set = 0, binding = 2) writeonly buffer BlockSums { uint data[]; } block_sums;

shared uint partial[WG];

void main() {
    const uint t = gl_LocalInvocationID.x;
    const uint first = (gl_WorkGroupID.x * WG + t) * ITEMS;
    uint v[ITEMS];
    uint total = 0u;
    for (uint i = 0u; i < ITEMS; ++i) {
        v[i] = first + i < N ? values.data[first + i] : 0u;
        total += v[i];
    }
    // Hillis-Steele inclusive scan of the invocation totals.
    partial[t] = total;
    barrier();
    for (uint stride = 1u; stride < WG; stride *= 2u) {
        const uint add = t >= stride ? partial[t - stride] : 0u;
        barrier();
        partial[t] += add;
        barrier();
    }
    uint running = partial[t] - total;
    for (uint i = 0u; i < ITEMS; ++i) {
        if (first + i < N) {
            prefix.data[first + i] = running;
        }
        running += v[i];
    }
    if (t == WG - 1u) {
        block_sums.data[gl_WorkGroupID.x] = partial[t];
    }
}
