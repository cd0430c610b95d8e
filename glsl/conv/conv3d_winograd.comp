#version 450
// 3D convolution k3 s1 p1 in the Winograd domain, F(2x2x2, 3x3x3), PyTorch semantics as
// conv3d_igemm.comp (skip concat: channels [0, CIN1) from x, [CIN1, CIN) from skip; bias and
// residual added to the output). Per output tile of 2x2x2 voxels and input channel the 4x4x4
// input patch d becomes V = B^T d B along each axis, and the tile is A^T (sum_ci U . V) A with
// U = G g G^T the weights transformed at load (conv3d_winograd::transform_weights): 64 products
// per tile and channel pair instead of 216.
//   B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1],  A^T = [1 1 1 0; 0 1 -1 -1].
// Nothing is stored in the transform domain: lane l owns one output tile and TM output
// channels, and visits the transform domain one z slice a (16 of the 64 products) at a time,
// so it holds 16 * TM slice accumulators and 8 * TM outputs. The slice's inputs are the two
// input planes that B^T's row a combines; the slice's weights (layout (4 slices a, 16 = (b, c),
// C_out, C_in), gathered as vec4s over c) are spread over the lanes and handed out by subgroupShuffle, as in
// conv3d_row4's WEIGHTS_BY_TAP. Tiles past the volume's edge read zeros and write nothing,
// so every extent works.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;  // multiple of SG
layout(constant_id = 1) const uint TM = 4;   // output channels a workgroup
layout(constant_id = 2) const uint SG = 8;   // the device's subgroup size
layout(constant_id = 3) const bool HAS_SKIP = false;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer skip1;
layout(set = 0, binding = 2) uniform samplerBuffer w1;
layout(set = 0, binding = 3) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 4) readonly buffer Residual { float data[]; } residual;
layout(set = 0, binding = 5) writeonly buffer Dst { float data[]; } dst;

// Shapes and the epilogue as push constants: one pipeline per tiling serves every layer.
layout(push_constant) uniform Shape {
    uint cin;   // total input channels (x and skip)
    uint cin1;  // channels of x
    uint cout;
    uint d, h, w;  // input = output extents
    uint epilogue; // bit 0: add bias, bit 1: add residual
} shape;
#define CIN shape.cin
#define CIN1 shape.cin1
#define COUT shape.cout
#define D shape.d
#define H shape.h
#define W shape.w
#define PS (D * H * W)
#define HAS_BIAS ((shape.epilogue & 1u) != 0u)
#define HAS_RESIDUAL ((shape.epilogue & 2u) != 0u)

// vec4s of one slice's weights for TM output channels (4 per channel), and how many each
// lane loads.
const uint NQ = 4 * TM;
const uint NWV = (NQ + SG - 1) / SG;

// One input channel `ch` of BUF (weight input channel WCI) into the slice accumulators m.
#define ACCUMULATE(BUF, ch, WCI) { \
    const int base = int((batch * NCH + (ch)) * PS); \
    float v[16]; \
    [[unroll]] for (uint j = 0; j < 4; ++j) { \
        [[unroll]] for (uint i = 0; i < 4; ++i) { \
            const float a0 = texelFetch(BUF, base + int(rowA[j] + xo[i])).x; \
            const float b0 = texelFetch(BUF, base + int(rowB[j] + xo[i])).x; \
            v[j * 4 + i] = (okA[j] && xok[i] ? sA * a0 : 0.0) + (okB[j] && xok[i] ? sB * b0 : 0.0); \
        } \
        const float r0 = v[j * 4], r1 = v[j * 4 + 1], r2 = v[j * 4 + 2], r3 = v[j * 4 + 3]; \
        v[j * 4] = r0 - r2; v[j * 4 + 1] = r1 + r2; v[j * 4 + 2] = r2 - r1; v[j * 4 + 3] = r1 - r3; \
    } \
    [[unroll]] for (uint i = 0; i < 4; ++i) { \
        const float c0 = v[i], c1 = v[4 + i], c2 = v[8 + i], c3 = v[12 + i]; \
        v[i] = c0 - c2; v[4 + i] = c1 + c2; v[8 + i] = c2 - c1; v[12 + i] = c1 - c3; \
    } \
    vec4 wv[NWV]; \
    [[unroll]] for (uint q = 0; q < NWV; ++q) { \
        const uint f = min(q * SG + lane, NQ - 1), co = min(co0 + f / 4, COUT - 1); \
        const int wb = int(((a * 16 + (f % 4) * 4) * COUT + co) * CIN + (WCI)), ws = int(COUT * CIN); \
        wv[q] = vec4(texelFetch(w1, wb).x, texelFetch(w1, wb + ws).x, texelFetch(w1, wb + 2 * ws).x, texelFetch(w1, wb + 3 * ws).x); \
    } \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        [[unroll]] for (uint b = 0; b < 4; ++b) { \
            const uint f = i * 4 + b; \
            [[unroll]] for (uint c = 0; c < 4; ++c) \
                m[i][b * 4 + c] = fma(subgroupShuffle(wv[f / SG][c], f % SG), v[b * 4 + c], m[i][b * 4 + c]); \
        } \
    } }

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint co0 = gl_WorkGroupID.y * TM;
    const uint batch = gl_WorkGroupID.z;
    const uint TD = (D + 1) / 2, TH = (H + 1) / 2, TW = (W + 1) / 2;
    const uint tile = gl_WorkGroupID.x * WG + gl_LocalInvocationID.x;
    // Lanes past the last tile compute a clamped duplicate (shuffles need every lane).
    const uint t = min(tile, TD * TH * TW - 1);
    const int tz = int(t / (TH * TW)), ty = int((t / TW) % TH), tx = int(t % TW);
    // The patch starts one voxel before the tile (pad 1).
    uint xo[4];
    bool xok[4];
    [[unroll]] for (uint i = 0; i < 4; ++i) {
        const int ix = 2 * tx - 1 + int(i);
        xok[i] = ix >= 0 && ix < int(W);
        xo[i] = uint(clamp(ix, 0, int(W) - 1));
    }
    float y[TM][8];
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        [[unroll]] for (uint e = 0; e < 8; ++e) y[i][e] = 0.0;
    }
    for (uint a = 0; a < 4; ++a) {
        // Row a of B^T: sA * d[zA] + sB * d[zB].
        const uint zA = a == 0 ? 0 : 1, zB = a == 3 ? 3 : 2;
        const float sA = a == 2 ? -1.0 : 1.0, sB = (a == 0 || a == 3) ? -1.0 : 1.0;
        const int izA = 2 * tz - 1 + int(zA), izB = 2 * tz - 1 + int(zB);
        uint rowA[4], rowB[4];
        bool okA[4], okB[4];
        [[unroll]] for (uint j = 0; j < 4; ++j) {
            const int iy = 2 * ty - 1 + int(j);
            const bool yok = iy >= 0 && iy < int(H);
            const uint cy = uint(clamp(iy, 0, int(H) - 1));
            okA[j] = yok && izA >= 0 && izA < int(D);
            okB[j] = yok && izB >= 0 && izB < int(D);
            rowA[j] = (uint(clamp(izA, 0, int(D) - 1)) * H + cy) * W;
            rowB[j] = (uint(clamp(izB, 0, int(D) - 1)) * H + cy) * W;
        }
        float m[TM][16];
        [[unroll]] for (uint i = 0; i < TM; ++i) {
            [[unroll]] for (uint p = 0; p < 16; ++p) m[i][p] = 0.0;
        }
        {
            const uint NCH = CIN1;
            for (uint ch = 0; ch < NCH; ++ch) ACCUMULATE(x1, ch, ch)
        }
        if (HAS_SKIP) {
            const uint NCH = CIN - CIN1;
            for (uint ch = 0; ch < NCH; ++ch) ACCUMULATE(skip1, ch, CIN1 + ch)
        }
        // Output transform of the slice (A^T m A over (b, c)) into the outputs, weighted by
        // column a of A^T for the two output planes.
        const float az0 = a < 3 ? 1.0 : 0.0, az1 = a == 0 ? 0.0 : (a == 1 ? 1.0 : -1.0);
        [[unroll]] for (uint i = 0; i < TM; ++i) {
            float q[4][2];
            [[unroll]] for (uint b = 0; b < 4; ++b) {
                q[b][0] = m[i][b * 4] + m[i][b * 4 + 1] + m[i][b * 4 + 2];
                q[b][1] = m[i][b * 4 + 1] - m[i][b * 4 + 2] - m[i][b * 4 + 3];
            }
            [[unroll]] for (uint ox = 0; ox < 2; ++ox) {
                const float t0 = q[0][ox] + q[1][ox] + q[2][ox];
                const float t1 = q[1][ox] - q[2][ox] - q[3][ox];
                y[i][ox] = fma(az0, t0, y[i][ox]);
                y[i][2 + ox] = fma(az0, t1, y[i][2 + ox]);
                y[i][4 + ox] = fma(az1, t0, y[i][4 + ox]);
                y[i][6 + ox] = fma(az1, t1, y[i][6 + ox]);
            }
        }
    }
    if (tile >= TD * TH * TW) return;
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        const uint co = co0 + i;
        if (co >= COUT) break;
        const float bv = HAS_BIAS ? bias.data[co] : 0.0;
        [[unroll]] for (uint e = 0; e < 8; ++e) {
            const uint oz = uint(2 * tz) + (e >> 2), oy = uint(2 * ty) + ((e >> 1) & 1u), ox = uint(2 * tx) + (e & 1u);
            if (oz < D && oy < H && ox < W) {
                const uint idx = ((batch * COUT + co) * D + oz) * H * W + oy * W + ox;
                float v = y[i][e] + bv;
                if (HAS_RESIDUAL) v += residual.data[idx];
                dst.data[idx] = v;
            }
        }
    }
}
