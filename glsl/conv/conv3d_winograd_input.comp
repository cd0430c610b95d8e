#version 450
// Input transform of the three-stage Winograd F(2x2x2, 3x3x3) conv (conv3d_winograd_gemm.rs):
// for one slab of output tiles (whole z planes of tiles, one batch element) and one input
// channel, each invocation turns its tile's 4x4x4 input patch d (pad 1, zeros outside) into
// V = B^T d B along each axis and stores its 64 values at v[wino_index(ci, p, n)]
// (winograd_layout.glsl): one contiguous run of the tile's block. Tiles n in [NTILES, NP)
// (padding) store zeros.
//   B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1].
// Skip concat: channels [0, CIN1) from x, [CIN1, CIN) from skip (one channel a workgroup row,
// so the choice is uniform).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "winograd_layout.glsl"

layout(local_size_x_id = 0) in; // set by the op

layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer skip1;
layout(set = 0, binding = 2) writeonly buffer Dst { float data[]; } v;

layout(push_constant) uniform Slab {
    uint cin;   // total input channels (x and skip)
    uint cin1;  // channels of x
    uint d, h, w;
    uint batch;  // the batch element of this slab
    uint tz0;    // first z plane of tiles in the slab
    uint ntiles; // tiles in the slab
    uint np;     // tiles as stored (winograd_layout.glsl)
} s;

void main() {
    const uint n = gl_GlobalInvocationID.x;
    const uint ci = gl_WorkGroupID.y;
    if (n >= s.np) return;
    const uint TH = (s.h + 1) / 2, TW = (s.w + 1) / 2;
    float dd[4][4][4];
    const bool tile_ok = n < s.ntiles;
    const int tz = int(s.tz0 + n / (TH * TW)), ty = int((n / TW) % TH), tx = int(n % TW);
    const uint plane = s.d * s.h * s.w;
    const bool from_x = ci < s.cin1;
    const int base = int(from_x ? (s.batch * s.cin1 + ci) * plane : (s.batch * (s.cin - s.cin1) + ci - s.cin1) * plane);
    [[unroll]] for (uint k = 0; k < 4; ++k) {
        const int iz = 2 * tz - 1 + int(k);
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const int iy = 2 * ty - 1 + int(j);
            const bool row_ok = tile_ok && iz >= 0 && iz < int(s.d) && iy >= 0 && iy < int(s.h);
            const int row = (clamp(iz, 0, int(s.d) - 1) * int(s.h) + clamp(iy, 0, int(s.h) - 1)) * int(s.w);
            [[unroll]] for (uint i = 0; i < 4; ++i) {
                const int ix = 2 * tx - 1 + int(i);
                const bool ok = row_ok && ix >= 0 && ix < int(s.w);
                const int at = base + row + clamp(ix, 0, int(s.w) - 1);
                const float val = from_x ? texelFetch(x1, at).x : texelFetch(skip1, at).x;
                dd[k][j][i] = ok ? val : 0.0;
            }
        }
    }
    // B^T along x, then y, then z.
    [[unroll]] for (uint k = 0; k < 4; ++k) {
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const float r0 = dd[k][j][0], r1 = dd[k][j][1], r2 = dd[k][j][2], r3 = dd[k][j][3];
            dd[k][j][0] = r0 - r2; dd[k][j][1] = r1 + r2; dd[k][j][2] = r2 - r1; dd[k][j][3] = r1 - r3;
        }
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const float r0 = dd[k][0][i], r1 = dd[k][1][i], r2 = dd[k][2][i], r3 = dd[k][3][i];
            dd[k][0][i] = r0 - r2; dd[k][1][i] = r1 + r2; dd[k][2][i] = r2 - r1; dd[k][3][i] = r1 - r3;
        }
    }
    [[unroll]] for (uint j = 0; j < 4; ++j) {
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const float r0 = dd[0][j][i], r1 = dd[1][j][i], r2 = dd[2][j][i], r3 = dd[3][j][i];
            dd[0][j][i] = r0 - r2; dd[1][j][i] = r1 + r2; dd[2][j][i] = r2 - r1; dd[3][j][i] = r1 - r3;
        }
    }
    const uint at = wino_index(ci, 0u, n, 64u, s.np), tb = wino_block(s.np);
    [[unroll]] for (uint p = 0; p < 64; ++p)
        v.data[at + p * tb] = dd[p / 16][(p / 4) % 4][p % 4];
}
