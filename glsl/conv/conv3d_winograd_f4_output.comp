#version 450
// Output transform of the three-stage Winograd F(4x4x4, 3x3x3) conv (conv3d_winograd_gemm.rs):
// for one slab of output tiles and one output channel, each invocation reads its tile's 216
// transform-domain sums m[p] = y[wino_index(co, p, n)] (the products' output), and writes
// the 4x4x4 outputs A^T m A along each axis, plus bias and residual; outputs past the volume's
// edge (extents not a multiple of 4) are not written.
//   A^T = [1 1 1 1 1 0; 0 1 -1 2 -2 0; 0 1 1 4 4 0; 0 1 -1 8 -8 1].
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"
#include "winograd_layout.glsl"

layout(local_size_x_id = 0) in; // set by the op

layout(set = 0, binding = 0) uniform samplerBuffer y1;
layout(set = 0, binding = 1) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 2) readonly buffer Residual { float data[]; } residual;
layout(set = 0, binding = 3) writeonly buffer Dst { float data[]; } dst;

layout(push_constant) uniform Slab {
    uint cout;
    uint d, h, w;
    uint batch;
    uint tz0;
    uint ntiles;
    uint np;
    uint epilogue; // bit 0: add bias, bit 1: add residual
} s;

// A^T applied to one 6-vector (4 outputs).
#define AT6(r0, r1, r2, r3, r4, r5, o0, o1, o2, o3) { \
    const float a12 = r1 + r2, s12 = r1 - r2, a34 = r3 + r4, s34 = r3 - r4; \
    o0 = r0 + a12 + a34; \
    o1 = s12 + 2.0 * s34; \
    o2 = a12 + 4.0 * a34; \
    o3 = s12 + 8.0 * s34 + r5; }

void main() {
    const uint n = gl_GlobalInvocationID.x;
    const uint co = gl_WorkGroupID.y;
    if (n >= s.ntiles) return;
    const uint TH = (s.h + 3) / 4, TW = (s.w + 3) / 4;
    const uint tz = s.tz0 + n / (TH * TW), ty = (n / TW) % TH, tx = n % TW;
    float m[6][6][6];
    const uint at = wino_index(co, 0u, n, 216u, s.np), tb = wino_block(s.np);
    [[unroll]] for (uint p = 0; p < 216; ++p)
        m[p / 36][(p / 6) % 6][p % 6] = texelFetch(y1, int(at + p * tb)).x;
    // A^T along x, then y, then z (into the first four entries of each axis).
    [[unroll]] for (uint k = 0; k < 6; ++k) {
        [[unroll]] for (uint j = 0; j < 6; ++j) {
            const float r0 = m[k][j][0], r1 = m[k][j][1], r2 = m[k][j][2], r3 = m[k][j][3], r4 = m[k][j][4], r5 = m[k][j][5];
            AT6(r0, r1, r2, r3, r4, r5, m[k][j][0], m[k][j][1], m[k][j][2], m[k][j][3])
        }
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const float r0 = m[k][0][i], r1 = m[k][1][i], r2 = m[k][2][i], r3 = m[k][3][i], r4 = m[k][4][i], r5 = m[k][5][i];
            AT6(r0, r1, r2, r3, r4, r5, m[k][0][i], m[k][1][i], m[k][2][i], m[k][3][i])
        }
    }
    [[unroll]] for (uint j = 0; j < 4; ++j) {
        [[unroll]] for (uint i = 0; i < 4; ++i) {
            const float r0 = m[0][j][i], r1 = m[1][j][i], r2 = m[2][j][i], r3 = m[3][j][i], r4 = m[4][j][i], r5 = m[5][j][i];
            AT6(r0, r1, r2, r3, r4, r5, m[0][j][i], m[1][j][i], m[2][j][i], m[3][j][i])
        }
    }
    const float bv = (s.epilogue & 1u) != 0u ? bias.data[co] : 0.0;
    [[unroll]] for (uint ez = 0; ez < 4; ++ez) {
        const uint oz = 4 * tz + ez;
        [[unroll]] for (uint ey = 0; ey < 4; ++ey) {
            const uint oy = 4 * ty + ey;
            [[unroll]] for (uint ex = 0; ex < 4; ++ex) {
                const uint ox = 4 * tx + ex;
                if (oz < s.d && oy < s.h && ox < s.w) {
                    float val = m[ez][ey][ex] + bv;
                    const uint idx = ((s.batch * s.cout + co) * s.d + oz) * s.h * s.w + oy * s.w + ox;
                    if ((s.epilogue & 2u) != 0u) val += residual.data[idx];
                    dst.data[idx] = val;
                }
            }
        }
    }
}
