#version 450
// conv3d_winograd_f4_output.comp for rows of whole quads of F(4) tiles (W % 16 == 0): each
// invocation reads the 216 transform-domain sums of 4 adjacent tiles along x as vec4s (one tile
// a component) and writes each of its 16 output rows of 16 voxels as four vec4s, bias and
// residual (vec4 loads) added.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "winograd_layout.glsl"

layout(local_size_x_id = 0) in; // set by the op

layout(set = 0, binding = 0) uniform samplerBuffer y4;
layout(set = 0, binding = 1) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 2) uniform samplerBuffer residual4;
layout(set = 0, binding = 3) writeonly buffer Dst4 { vec4 data[]; } dst4;

layout(push_constant) uniform Slab {
    uint cout;
    uint d, h, w;
    uint batch;
    uint tz0;
    uint ntiles; // a multiple of 4
    uint np;
    uint epilogue; // bit 0: add bias, bit 1: add residual
} s;

// A^T (conv3d_winograd_f4_output.comp) applied to 6 vec4s (4 outputs).
#define AT6(r0, r1, r2, r3, r4, r5, o0, o1, o2, o3) { \
    const vec4 a12 = r1 + r2, s12 = r1 - r2, a34 = r3 + r4, s34 = r3 - r4; \
    o0 = r0 + a12 + a34; \
    o1 = s12 + 2.0 * s34; \
    o2 = a12 + 4.0 * a34; \
    o3 = s12 + 8.0 * s34 + r5; }

void main() {
    const uint q = gl_GlobalInvocationID.x;
    const uint co = gl_WorkGroupID.y;
    if (4 * q >= s.ntiles) return;
    const uint TH = (s.h + 3) / 4, TQ = s.w / 16;
    const uint n = 4 * q;
    const uint tz = s.tz0 + n / (TH * 4 * TQ), ty = (q / TQ) % TH, qx = q % TQ;
    vec4 m[6][6][6];
    const uint at4 = wino_index(co, 0u, 4u * q, 216u, s.np) / 4u, tb4 = wino_block(s.np) / 4u;
    [[unroll]] for (uint p = 0; p < 216; ++p)
        m[p / 36][(p / 6) % 6][p % 6] = texelFetch(y4, int(at4 + p * tb4));
    // A^T along x, then y, then z (into the first four entries of each axis), 4 tiles at once.
    [[unroll]] for (uint k = 0; k < 6; ++k) {
        [[unroll]] for (uint j = 0; j < 6; ++j) {
            const vec4 r0 = m[k][j][0], r1 = m[k][j][1], r2 = m[k][j][2], r3 = m[k][j][3], r4 = m[k][j][4], r5 = m[k][j][5];
            AT6(r0, r1, r2, r3, r4, r5, m[k][j][0], m[k][j][1], m[k][j][2], m[k][j][3])
        }
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const vec4 r0 = m[k][0][i], r1 = m[k][1][i], r2 = m[k][2][i], r3 = m[k][3][i], r4 = m[k][4][i], r5 = m[k][5][i];
            AT6(r0, r1, r2, r3, r4, r5, m[k][0][i], m[k][1][i], m[k][2][i], m[k][3][i])
        }
    }
    [[unroll]] for (uint j = 0; j < 4; ++j) {
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const vec4 r0 = m[0][j][i], r1 = m[1][j][i], r2 = m[2][j][i], r3 = m[3][j][i], r4 = m[4][j][i], r5 = m[5][j][i];
            AT6(r0, r1, r2, r3, r4, r5, m[0][j][i], m[1][j][i], m[2][j][i], m[3][j][i])
        }
    }
    const float bv = (s.epilogue & 1u) != 0u ? bias.data[co] : 0.0;
    [[unroll]] for (uint ez = 0; ez < 4; ++ez) {
        [[unroll]] for (uint ey = 0; ey < 4; ++ey) {
            const uint oz = 4 * tz + ez, oy = 4 * ty + ey;
            if (oz < s.d && oy < s.h) {
                const uint idx4 = (((s.batch * s.cout + co) * s.d + oz) * s.h * s.w + oy * s.w + 16 * qx) / 4;
                // Tile t's 4 outputs along x are component t of m[ez][ey][0..3].
                [[unroll]] for (uint t = 0; t < 4; ++t) {
                    vec4 o = vec4(m[ez][ey][0][t], m[ez][ey][1][t], m[ez][ey][2][t], m[ez][ey][3][t]) + bv;
                    if ((s.epilogue & 2u) != 0u) o += texelFetch(residual4, int(idx4 + t));
                    dst4.data[idx4 + t] = o;
                }
            }
        }
    }
}
