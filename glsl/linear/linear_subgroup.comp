#version 450
// nn.Linear as linear.comp computes it (y[m, o] = act_out(sum_i act_in(x[m, i]) w[o, i] + b[o]),
// x (M, IN), w (OUT, IN), y (M, OUT)), for devices with subgroup shuffles. A subgroup owns
// RM rows x SG*OPL outputs (lane l: outputs o0 + l + SG q). Per SG-deep slice of IN, lane l
// loads x[m, i0 + l] of each row once and subgroupShuffle hands it to every lane, and each
// lane reads its own outputs' weights as vec4s (W_VEC4: IN % 8 == 0) through texel buffers.
// One shuffle serves OPL multiply-adds and one weight load 4 * RM: on lavapipe linear.comp's
// per-lane loads of x and w (loops over the lanes) were the cost.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;  // multiple of SG
layout(constant_id = 1) const uint M = 1;
layout(constant_id = 2) const uint IN = 1;
layout(constant_id = 3) const uint OUT = 1;
layout(constant_id = 4) const bool SILU_IN = false;
layout(constant_id = 5) const bool SILU_OUT = false;
layout(constant_id = 6) const bool HAS_BIAS = true;
layout(constant_id = 7) const uint RM = 8;   // rows per subgroup
layout(constant_id = 8) const uint SG = 8;   // the device's subgroup size
layout(constant_id = 9) const uint OPL = 4;  // outputs per lane
layout(constant_id = 10) const bool W_VEC4 = false;  // IN % 8 == 0, weight view 16-byte aligned
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer w1;
layout(set = 0, binding = 4) uniform samplerBuffer w4;
layout(set = 0, binding = 2) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 3) writeonly buffer Dst { float data[]; } dst;

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint sub = gl_LocalInvocationID.x / SG;
    const uint o0 = (gl_WorkGroupID.x * (WG / SG) + sub) * (SG * OPL);
    const uint m0 = gl_WorkGroupID.y * RM;
    float acc[OPL][RM];
    uint wrow[OPL];
    [[unroll]] for (uint q = 0; q < OPL; ++q) {
        wrow[q] = min(o0 + lane + SG * q, OUT - 1) * IN;
        [[unroll]] for (uint r = 0; r < RM; ++r) acc[q][r] = 0.0;
    }
    for (uint i0 = 0; i0 < IN; i0 += SG) {
        // x[m0 + r, i0 + lane], zero past IN (whole subgroups stay active for the shuffles).
        float xv[RM];
        const bool in_range = i0 + lane < IN;
        [[unroll]] for (uint r = 0; r < RM; ++r) {
            const uint row = min(m0 + r, M - 1);
            float v = texelFetch(x1, int(row * IN + min(i0 + lane, IN - 1))).x;
            if (SILU_IN) v = silu(v);
            xv[r] = in_range ? v : 0.0;
        }
        float w[OPL][SG];
        [[unroll]] for (uint q = 0; q < OPL; ++q) {
            if (W_VEC4) {
                [[unroll]] for (uint j = 0; j < SG; j += 4) {
                    const vec4 v = texelFetch(w4, int((wrow[q] + i0 + j) / 4));
                    w[q][j] = v.x; w[q][j + 1] = v.y; w[q][j + 2] = v.z; w[q][j + 3] = v.w;
                }
            } else {
                [[unroll]] for (uint j = 0; j < SG; ++j) w[q][j] = texelFetch(w1, int(wrow[q] + min(i0 + j, IN - 1))).x;
            }
        }
        [[unroll]] for (uint j = 0; j < SG; ++j) {
            [[unroll]] for (uint r = 0; r < RM; ++r) {
                const float xj = subgroupShuffle(xv[r], j);
                [[unroll]] for (uint q = 0; q < OPL; ++q) acc[q][r] = fma(xj, w[q][j], acc[q][r]);
            }
        }
    }
    [[unroll]] for (uint q = 0; q < OPL; ++q) {
        const uint o = o0 + lane + SG * q;
        [[unroll]] for (uint r = 0; r < RM; ++r) {
            if (o < OUT && m0 + r < M) {
                float v = acc[q][r] + (HAS_BIAS ? bias.data[o] : 0.0);
                if (SILU_OUT) v = silu(v);
                dst.data[(m0 + r) * OUT + o] = v;
            }
        }
    }
}
