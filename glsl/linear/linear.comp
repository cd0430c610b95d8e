#version 450
// nn.Linear: y[m, o] = act_out(sum_i act_in(x[m, i]) * w[o, i] + bias[o]), x (M, IN), w (OUT, IN)
// (PyTorch layout), y (M, OUT); act = SiLU where SILU_IN / SILU_OUT. Each invocation owns one
// output feature for RM consecutive rows, so a weight load serves RM multiply-adds. Sized for
// the embedding MLPs (M = batch) and the cross-attention projections (M = voxels or patches).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint M = 1;
layout(constant_id = 2) const uint IN = 1;
layout(constant_id = 3) const uint OUT = 1;
layout(constant_id = 4) const bool SILU_IN = false;
layout(constant_id = 5) const bool SILU_OUT = false;
layout(constant_id = 6) const bool HAS_BIAS = true;
layout(constant_id = 7) const uint RM = 4;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer Wt { float data[]; } weight;
layout(set = 0, binding = 2) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 3) writeonly buffer Dst { float data[]; } dst;

void main() {
    const uint o = gl_GlobalInvocationID.x;
    const uint m0 = gl_WorkGroupID.y * RM;
    if (o >= OUT) {
        return;
    }
    float acc[RM];
    uint row[RM];
    [[unroll]] for (uint r = 0; r < RM; ++r) {
        acc[r] = 0.0;
        row[r] = min(m0 + r, M - 1) * IN;
    }
    for (uint i = 0; i < IN; ++i) {
        const float w = weight.data[o * IN + i];
        [[unroll]] for (uint r = 0; r < RM; ++r) {
            float v = x.data[row[r] + i];
            if (SILU_IN) v = silu(v);
            acc[r] = fma(v, w, acc[r]);
        }
    }
    [[unroll]] for (uint r = 0; r < RM; ++r) {
        if (m0 + r < M) {
            float v = acc[r] + (HAS_BIAS ? bias.data[o] : 0.0);
            if (SILU_OUT) v = silu(v);
            dst.data[(m0 + r) * OUT + o] = v;
        }
    }
}
