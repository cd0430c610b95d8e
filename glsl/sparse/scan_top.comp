#version 450
// Exclusive prefix sum of u32 values, pass 2 of 2: one workgroup scans the NBLOCKS block
// totals of scan_blocks.comp in place, WG at a time with a running carry, and writes the grand
// total to total[TOTAL_INDEX] (the node count of a level).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;  // power of two
layout(constant_id = 1) const uint NBLOCKS = 1;
layout(constant_id = 2) const uint TOTAL_INDEX = 0;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) buffer BlockSums { uint data[]; } block_sums;
layout(set = 0, binding = 1) buffer Total { uint data[]; } total;

shared uint partial[WG];

void main() {
    const uint t = gl_LocalInvocationID.x;
    uint carry = 0u;
    for (uint base = 0u; base < NBLOCKS; base += WG) {
        const uint i = base + t;
        const uint v = i < NBLOCKS ? block_sums.data[i] : 0u;
        partial[t] = v;
        barrier();
        for (uint stride = 1u; stride < WG; stride *= 2u) {
            const uint add = t >= stride ? partial[t - stride] : 0u;
            barrier();
            partial[t] += add;
            barrier();
        }
        if (i < NBLOCKS) {
            block_sums.data[i] = carry + partial[t] - v;
        }
        carry += partial[WG - 1u];
        barrier();
    }
    if (t == 0u) {
        total.data[TOTAL_INDEX] = carry;
    }
}
