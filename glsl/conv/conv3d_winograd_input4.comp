#version 450
// conv3d_winograd_input.comp for rows of whole tile quads (W % 8 == 0): each invocation
// transforms 4 adjacent tiles along x, the components of its vec4s. Per input row of the 4x4x10
// patch it loads two aligned vec4s and the voxels left and right of them, and it stores each
// transform-domain value of its 4 tiles as one vec4 (at wino_index(ci, p, 4 q)), a quarter
// of the loads and stores of the scalar kernel.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "winograd_layout.glsl"

layout(local_size_x_id = 0) in; // set by the op

layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer x4;
layout(set = 0, binding = 2) uniform samplerBuffer skip1;
layout(set = 0, binding = 3) uniform samplerBuffer skip4;
layout(set = 0, binding = 4) writeonly buffer Dst4 { vec4 data[]; } v4;

layout(push_constant) uniform Slab {
    uint cin;   // total input channels (x and skip)
    uint cin1;  // channels of x
    uint d, h, w;
    uint batch;  // the batch element of this slab
    uint tz0;    // first z plane of tiles in the slab
    uint ntiles; // tiles in the slab (a multiple of 4)
    uint np;     // tiles as stored (winograd_layout.glsl)
} s;

void main() {
    const uint q = gl_GlobalInvocationID.x;
    const uint ci = gl_WorkGroupID.y;
    if (4 * q >= s.np) return;
    const uint TH = (s.h + 1) / 2, TQ = s.w / 8; // tile rows; quads a tile row
    const uint n = 4 * q;
    const bool quad_ok = n < s.ntiles;
    const int tz = int(s.tz0 + n / (TH * 4 * TQ)), ty = int((q / TQ) % TH), qx = int(q % TQ);
    const uint plane = s.d * s.h * s.w;
    const bool from_x = ci < s.cin1;
    const int base = int(from_x ? (s.batch * s.cin1 + ci) * plane : (s.batch * (s.cin - s.cin1) + ci - s.cin1) * plane);
    const bool lo_in = qx > 0, hi_in = qx + 1 < int(TQ);
    // dd[k][j][i]: patch row (z k, y j), x tap i of each of the 4 tiles (components).
    vec4 dd[4][4][4];
    [[unroll]] for (uint k = 0; k < 4; ++k) {
        const int iz = 2 * tz - 1 + int(k);
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const int iy = 2 * ty - 1 + int(j);
            const bool row_ok = quad_ok && iz >= 0 && iz < int(s.d) && iy >= 0 && iy < int(s.h);
            const int row = base + (clamp(iz, 0, int(s.d) - 1) * int(s.h) + clamp(iy, 0, int(s.h) - 1)) * int(s.w) + 8 * qx;
            vec4 c0 = vec4(0.0), c1 = vec4(0.0);
            float lo = 0.0, hi = 0.0;
            if (row_ok) {
                c0 = from_x ? texelFetch(x4, row / 4) : texelFetch(skip4, row / 4);
                c1 = from_x ? texelFetch(x4, row / 4 + 1) : texelFetch(skip4, row / 4 + 1);
                const int lo_at = lo_in ? row - 1 : row, hi_at = hi_in ? row + 8 : row;
                lo = lo_in ? (from_x ? texelFetch(x1, lo_at).x : texelFetch(skip1, lo_at).x) : 0.0;
                hi = hi_in ? (from_x ? texelFetch(x1, hi_at).x : texelFetch(skip1, hi_at).x) : 0.0;
            }
            // Tile t reads voxels 2t - 1 .. 2t + 2 of the quad's 8.
            dd[k][j][0] = vec4(lo, c0.y, c0.w, c1.y);
            dd[k][j][1] = vec4(c0.x, c0.z, c1.x, c1.z);
            dd[k][j][2] = vec4(c0.y, c0.w, c1.y, c1.w);
            dd[k][j][3] = vec4(c0.z, c1.x, c1.z, hi);
        }
    }
    // B^T along x, then y, then z, for the 4 tiles at once.
    [[unroll]] for (uint k = 0; k < 4; ++k) {
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const vec4 r0 = dd[k][j][0], r1 = dd[k][j][1], r2 = dd[k][j][2], r3 = dd[k][j][3];
            dd[k][j][0] = r0 - r2; dd[k][j][1] = r1 + r2; dd[k][j][2] = r2 - r1; dd[k][j][3] = r1 - r3;
        }
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const vec4 r0 = dd[k][0][i], r1 = dd[k][1][i], r2 = dd[k][2][i], r3 = dd[k][3][i];
            dd[k][0][i] = r0 - r2; dd[k][1][i] = r1 + r2; dd[k][2][i] = r2 - r1; dd[k][3][i] = r1 - r3;
        }
    }
    [[unroll]] for (uint j = 0; j < 4; ++j) {
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const vec4 r0 = dd[0][j][i], r1 = dd[1][j][i], r2 = dd[2][j][i], r3 = dd[3][j][i];
            dd[0][j][i] = r0 - r2; dd[1][j][i] = r1 + r2; dd[2][j][i] = r2 - r1; dd[3][j][i] = r1 - r3;
        }
    }
    // Quads never straddle a block (blocks hold a multiple of 8 tiles).
    const uint at4 = wino_index(ci, 0u, 4u * q, 64u, s.np) / 4u, tb4 = wino_block(s.np) / 4u;
    [[unroll]] for (uint p = 0; p < 64; ++p)
        v4.data[at4 + p * tb4] = dd[p / 16][(p / 4) % 4][p % 4];
}
