#version 450
// 3D convolution as an implicit GEMM (no im2col in memory), PyTorch semantics:
// out[b, co, o] = bias[co] + residual[b, co, o] + sum_{ci, tap} w[co, ci, tap] * in[b, ci, o + tap].
// Fused input stages, fixed when a graph is built: channels [0, CIN1) come from x and
// [CIN1, CIN) from x2 (the U-Net skip concat, no copy); UPSAMPLE reads a nearest-2x upsampled
// input (D, H, W are the upsampled extents, x holds D/2 x H/2 x W/2).
//
// Work split as in gemm_subgroup: a subgroup owns TM output channels x SG*TJ output voxels;
// lane l holds voxels v0 + l + SG*j. Per tap and SG-deep slice of input channels, lane l
// loads the weights of channel ci0 + l once and subgroupShuffle hands them to every lane, so
// weights cost TM/SG loads per channel step; the input loads are contiguous across lanes
// (coalesced on GPUs). Outside the volume a load reads a clamped in-range address and the
// value is replaced by 0 with a select (no branch in the inner loop).
// conv3d_row4.comp is the faster special case for k3 s1 p1 rows of whole vec4s.
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"

#include "conv3d_io.glsl"
layout(constant_id = 11) const uint TJ = 2;
layout(local_size_x_id = 0) in;

// One input channel (at offset `cbase` of BUF) times the TM weights in lane `kk` of areg.
#define STEP(BUF, cbase, kk) { \
    float bv[TJ]; \
    [[unroll]] for (uint j = 0; j < TJ; ++j) { \
        const float v = texelFetch(BUF, int((cbase) + off[j])).x; \
        bv[j] = inside[j] ? v : 0.0; \
    } \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        const float av = subgroupShuffle(areg[i], (kk)); \
        [[unroll]] for (uint j = 0; j < TJ; ++j) acc[i][j] = fma(av, bv[j], acc[i][j]); \
    } }

// All NCH channels of BUF at the current tap; BUF's channel c is weight input channel WOFF + c.
#define ACCUMULATE(BUF, NCH, WOFF) \
    for (uint c0 = 0; c0 < (NCH); c0 += SG) { \
        float areg[TM]; \
        const uint wci = min((WOFF) + c0 + lane, CIN - 1); \
        [[unroll]] for (uint i = 0; i < TM; ++i) areg[i] = texelFetch(w1, int((wrow[i] + wci) * TAPS + tap)).x; \
        const uint xb = (batch * (NCH) + c0) * PS; \
        if (FULL_SLICES || c0 + SG <= (NCH)) { \
            [[unroll]] for (uint kk = 0; kk < SG; ++kk) STEP(BUF, xb + kk * PS, kk) \
        } else { \
            for (uint kk = 0; kk < (NCH) - c0; ++kk) STEP(BUF, xb + kk * PS, kk) \
        } \
    }

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint sub = gl_LocalInvocationID.x / SG;
    const uint v0 = (gl_WorkGroupID.x * (WG / SG) + sub) * (SG * TJ);
    const uint co0 = gl_WorkGroupID.y * TM;
    const uint batch = gl_WorkGroupID.z;
    // Whole subgroups stay active (no early return): shuffles need every lane.
    float acc[TM][TJ];
    uint wrow[TM];
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        wrow[i] = min(co0 + i, COUT - 1) * CIN;
        [[unroll]] for (uint j = 0; j < TJ; ++j) acc[i][j] = 0.0;
    }
    int od[TJ], oh[TJ], ow[TJ];
    [[unroll]] for (uint j = 0; j < TJ; ++j) {
        const uint o = min(v0 + lane + SG * j, OSIZE - 1);
        od[j] = int(o / (OH * OW)) * int(STRIDE) - int(PAD);
        oh[j] = int((o / OW) % OH) * int(STRIDE) - int(PAD);
        ow[j] = int(o % OW) * int(STRIDE) - int(PAD);
    }
    for (uint kd = 0; kd < KS; ++kd) {
        for (uint kh = 0; kh < KS; ++kh) {
            for (uint kw = 0; kw < KS; ++kw) {
                const uint tap = (kd * KS + kh) * WSTRIDE + kw;
                uint off[TJ];
                bool inside[TJ];
                [[unroll]] for (uint j = 0; j < TJ; ++j) {
                    const int id = od[j] + int(kd), ih = oh[j] + int(kh), iw = ow[j] + int(kw);
                    inside[j] = id >= 0 && id < int(D) && ih >= 0 && ih < int(H) && iw >= 0 && iw < int(W);
                    off[j] = inside[j] ? ((uint(id) >> SHIFT) * PH + (uint(ih) >> SHIFT)) * PW + (uint(iw) >> SHIFT) : 0;
                }
                ACCUMULATE(x1, CIN1, 0)
                if (HAS_SKIP) {
                    ACCUMULATE(skip1, CIN - CIN1, CIN1)
                }
            }
        }
    }
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        const uint co = co0 + i;
        [[unroll]] for (uint j = 0; j < TJ; ++j) {
            const uint o = v0 + lane + SG * j;
            if (co < COUT && o < OSIZE) {
                const uint idx = (batch * COUT + co) * OSIZE + o;
                float v = acc[i][j];
                if (HAS_BIAS) v += bias.data[co];
                if (HAS_RESIDUAL) v += residual.data[idx];
                dst.data[idx] = v;
            }
        }
    }
}
