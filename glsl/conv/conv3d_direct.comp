#version 450
// Direct 3D convolution, PyTorch semantics: x (B, CIN, D, H, W), weight (COUT, CIN, K, K, K),
// bias (COUT), out (B, COUT, OD, OH, OW), zero padding PAD, stride STRIDE. Each invocation
// computes one output voxel for COT consecutive output channels. The reference-grade kernel
// for every shape and device (no subgroup operations); conv3d_igemm takes over where subgroup
// shuffles exist. Same fused stages as conv3d_igemm: skip concat (channels [CIN1, CIN) from
// x2), nearest-2x UPSAMPLE of the input (D, H, W are the upsampled extents), residual add.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint CIN = 1;
layout(constant_id = 2) const uint COUT = 1;
layout(constant_id = 3) const uint D = 1;
layout(constant_id = 4) const uint H = 1;
layout(constant_id = 5) const uint W = 1;
layout(constant_id = 6) const uint OD = 1;
layout(constant_id = 7) const uint OH = 1;
layout(constant_id = 8) const uint OW = 1;
layout(constant_id = 9) const uint KS = 3;
layout(constant_id = 10) const uint STRIDE = 1;
layout(constant_id = 11) const uint PAD = 1;
layout(constant_id = 12) const uint COT = 4;
layout(constant_id = 13) const bool HAS_BIAS = false;
layout(constant_id = 14) const uint CIN1 = 1;
layout(constant_id = 15) const bool UPSAMPLE = false;
layout(constant_id = 16) const bool HAS_RESIDUAL = false;
// Weight rows padded to 4 taps, (C_out, C_in, 3, 3, 4) (see conv3d_io.glsl).
layout(constant_id = 17) const bool ROW4W = false;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer X { float data[]; } x;
layout(set = 0, binding = 1) readonly buffer X2 { float data[]; } x2;
// A texel buffer, so the weights may be stored as f16 (the fetch returns f32 either way).
layout(set = 0, binding = 2) uniform samplerBuffer weight;
layout(set = 0, binding = 3) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 4) readonly buffer Residual { float data[]; } residual;
layout(set = 0, binding = 5) writeonly buffer Dst { float data[]; } dst;

const uint SHIFT = UPSAMPLE ? 1 : 0;
const uint PD = D >> SHIFT, PH = H >> SHIFT, PW = W >> SHIFT;

void main() {
    const uint osize = OD * OH * OW;
    const uint o = gl_GlobalInvocationID.x;
    const uint batch = gl_WorkGroupID.z;
    const uint co0 = gl_WorkGroupID.y * COT;
    if (o >= osize) {
        return;
    }
    const uint od = o / (OH * OW), oh = (o / OW) % OH, ow = o % OW;
    float acc[COT];
    [[unroll]] for (uint j = 0; j < COT; ++j) {
        acc[j] = 0.0;
    }
    const uint wstride = ROW4W ? 4 : KS, taps = KS * KS * wstride;
    for (uint ci = 0; ci < CIN; ++ci) {
        const bool first = ci < CIN1;
        const uint xbase = first ? (batch * CIN1 + ci) * PD * PH * PW : (batch * (CIN - CIN1) + ci - CIN1) * PD * PH * PW;
        for (uint kd = 0; kd < KS; ++kd) {
            const int id = int(od * STRIDE + kd) - int(PAD);
            if (id < 0 || id >= int(D)) continue;
            for (uint kh = 0; kh < KS; ++kh) {
                const int ih = int(oh * STRIDE + kh) - int(PAD);
                if (ih < 0 || ih >= int(H)) continue;
                for (uint kw = 0; kw < KS; ++kw) {
                    const int iw = int(ow * STRIDE + kw) - int(PAD);
                    if (iw < 0 || iw >= int(W)) continue;
                    const uint src = xbase + ((uint(id) >> SHIFT) * PH + (uint(ih) >> SHIFT)) * PW + (uint(iw) >> SHIFT);
                    const float xv = first ? x.data[src] : x2.data[src];
                    const uint tap = (kd * KS + kh) * wstride + kw;
                    [[unroll]] for (uint j = 0; j < COT; ++j) {
                        const uint co = min(co0 + j, COUT - 1);
                        acc[j] = fma(xv, texelFetch(weight, int((co * CIN + ci) * taps + tap)).x, acc[j]);
                    }
                }
            }
        }
    }
    [[unroll]] for (uint j = 0; j < COT; ++j) {
        const uint co = co0 + j;
        if (co < COUT) {
            const uint idx = (batch * COUT + co) * osize + o;
            float v = acc[j];
            if (HAS_BIAS) v += bias.data[co];
            if (HAS_RESIDUAL) v += residual.data[idx];
            dst.data[idx] = v;
        }
    }
}
