#version 450
// Output transform of the three-stage Winograd F(2x2x2, 3x3x3) conv (conv3d_winograd_gemm.rs):
// for one slab of output tiles and one output channel, each invocation reads its tile's 64
// transform-domain sums m[p] = y[wino_index(co, p, n)] (the products' output), and writes
// the 2x2x2 outputs A^T m A along each axis, plus bias and residual; outputs past the volume's
// edge (odd extents) are not written.
//   A^T = [1 1 1 0; 0 1 -1 -1].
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

void main() {
    const uint n = gl_GlobalInvocationID.x;
    const uint co = gl_WorkGroupID.y;
    if (n >= s.ntiles) return;
    const uint TH = (s.h + 1) / 2, TW = (s.w + 1) / 2;
    const uint tz = s.tz0 + n / (TH * TW), ty = (n / TW) % TH, tx = n % TW;
    float m[4][4][4];
    const uint at = wino_index(co, 0u, n, 64u, s.np), tb = wino_block(s.np);
    [[unroll]] for (uint p = 0; p < 64; ++p)
        m[p / 16][(p / 4) % 4][p % 4] = texelFetch(y1, int(at + p * tb)).x;
    // A^T along x, then y, then z (into the first two entries of each axis).
    [[unroll]] for (uint k = 0; k < 4; ++k) {
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const float r0 = m[k][j][0], r1 = m[k][j][1], r2 = m[k][j][2], r3 = m[k][j][3];
            m[k][j][0] = r0 + r1 + r2; m[k][j][1] = r1 - r2 - r3;
        }
        [[unroll]] for (uint i = 0; i < 2; ++i) {
            const float r0 = m[k][0][i], r1 = m[k][1][i], r2 = m[k][2][i], r3 = m[k][3][i];
            m[k][0][i] = r0 + r1 + r2; m[k][1][i] = r1 - r2 - r3;
        }
    }
    const float bv = (s.epilogue & 1u) != 0u ? bias.data[co] : 0.0;
    [[unroll]] for (uint e = 0; e < 8; ++e) {
        const uint ez = e >> 2, ey = (e >> 1) & 1u, ex = e & 1u;
        const uint oz = 2 * tz + ez, oy = 2 * ty + ey, ox = 2 * tx + ex;
        if (oz < s.d && oy < s.h && ox < s.w) {
            const float r0 = m[0][ey][ex], r1 = m[1][ey][ex], r2 = m[2][ey][ex], r3 = m[3][ey][ex];
            float val = (ez == 0 ? r0 + r1 + r2 : r1 - r2 - r3) + bv;
            const uint idx = ((s.batch * s.cout + co) * s.d + oz) * s.h * s.w + oy * s.w + ox;
            if ((s.epilogue & 2u) != 0u) val += residual.data[idx];
            dst.data[idx] = val;
        }
    }
}
