#version 450
// Layout changes around the sketch cross-attention, with the sinusoidal position encoding
// added on the way in:
// MODE 0: out[b, n, c] = x[b, c, n] + pe[n, c]   (voxel grid (B, C, N) -> query tokens)
// MODE 1: out[b, n, c] = x[b, n, c] + pe[n, c]   (projected patch features + patch PE)
// MODE 2: out[b, c, n] = x[b, n, c]              (attention output -> voxel grid)
// One invocation per output element, grid-stride.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 256;
layout(constant_id = 1) const uint MODE = 0;
layout(constant_id = 2) const uint B = 1;
layout(constant_id = 3) const uint NTOK = 1;  // tokens per sample
layout(constant_id = 4) const uint C = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer Pe { float data[]; } pe;
layout(set = 0, binding = 2) writeonly buffer Dst { float data[]; } dst;

void main() {
    GRID_STRIDE_LOOP(i, B * NTOK * C, WG) {
        if (MODE == 2u) {
            // i = (b * C + c) * NTOK + n
            const uint n = i % NTOK, c = (i / NTOK) % C, b = i / (NTOK * C);
            dst.data[i] = x.data[(b * NTOK + n) * C + c];
        } else {
            // i = (b * NTOK + n) * C + c
            const uint c = i % C, n = (i / C) % NTOK, b = i / (NTOK * C);
            const float v = MODE == 0u ? x.data[(b * C + c) * NTOK + n] : x.data[i];
            dst.data[i] = v + pe.data[n * C + c];
        }
    }
}
