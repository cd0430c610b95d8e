#version 450
// conv3d_winograd_output.comp for rows of whole tile quads (W % 8 == 0): each invocation reads
// the 64 transform-domain sums of 4 adjacent tiles along x as vec4s (one tile a component) and
// writes each of its 4 output rows of 8 voxels as two vec4s, bias and residual (vec4 loads)
// added.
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

void main() {
    const uint q = gl_GlobalInvocationID.x;
    const uint co = gl_WorkGroupID.y;
    if (4 * q >= s.ntiles) return;
    const uint TH = (s.h + 1) / 2, TQ = s.w / 8;
    const uint n = 4 * q;
    const uint tz = s.tz0 + n / (TH * 4 * TQ), ty = (q / TQ) % TH, qx = q % TQ;
    vec4 m[4][4][4];
    const uint at4 = wino_index(co, 0u, 4u * q, 64u, s.np) / 4u, tb4 = wino_block(s.np) / 4u;
    [[unroll]] for (uint p = 0; p < 64; ++p)
        m[p / 16][(p / 4) % 4][p % 4] = texelFetch(y4, int(at4 + p * tb4));
    // A^T along x, then y (into the first two entries of each axis), for the 4 tiles at once.
    [[unroll]] for (uint k = 0; k < 4; ++k) {
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const vec4 r0 = m[k][j][0], r1 = m[k][j][1], r2 = m[k][j][2], r3 = m[k][j][3];
            m[k][j][0] = r0 + r1 + r2; m[k][j][1] = r1 - r2 - r3;
        }
        [[unroll]] for (uint i = 0; i < 2; ++i) {
            const vec4 r0 = m[k][0][i], r1 = m[k][1][i], r2 = m[k][2][i], r3 = m[k][3][i];
            m[k][0][i] = r0 + r1 + r2; m[k][1][i] = r1 - r2 - r3;
        }
    }
    const float bv = (s.epilogue & 1u) != 0u ? bias.data[co] : 0.0;
    [[unroll]] for (uint ez = 0; ez < 2; ++ez) {
        [[unroll]] for (uint ey = 0; ey < 2; ++ey) {
            const uint oz = 2 * tz + ez, oy = 2 * ty + ey;
            if (oz < s.d && oy < s.h) {
                // Along z, then the row: tile t's outputs 2t, 2t + 1 are (e0, e1) of component t.
                vec4 e[2];
                [[unroll]] for (uint ex = 0; ex < 2; ++ex) {
                    const vec4 r0 = m[0][ey][ex], r1 = m[1][ey][ex], r2 = m[2][ey][ex], r3 = m[3][ey][ex];
                    e[ex] = (ez == 0 ? r0 + r1 + r2 : r1 - r2 - r3) + bv;
                }
                const uint idx4 = (((s.batch * s.cout + co) * s.d + oz) * s.h * s.w + oy * s.w + 8 * qx) / 4;
                vec4 a = vec4(e[0].x, e[1].x, e[0].y, e[1].y), b = vec4(e[0].z, e[1].z, e[0].w, e[1].w);
                if ((s.epilogue & 2u) != 0u) {
                    a += texelFetch(residual4, int(idx4));
                    b += texelFetch(residual4, int(idx4 + 1));
                }
                dst4.data[idx4] = a;
                dst4.data[idx4 + 1] = b;
            }
        }
    }
}
