#version 450
// Multi-head attention without materialising the NQ x NK score matrix (flash-attention style
// online softmax, f32 throughout): for batch b, head h, query n:
//   out[n] = sum_k softmax_k((SCALE_Q q[n]) . (SCALE_K k[k]) + mask) v[k].
// Layouts are strided views fixed when a graph is built, so one kernel serves
// - the official legacy self-attention: q, k, v are channel rows of qkv (B, 3C, T) with head h at
//   rows [3hD, 3(h+1)D) (q | k | v), out (B, C, T); SCALE_Q = SCALE_K = D^(-1/4);
// - nn.MultiheadAttention after its in-projections: (B, N, C) token-major, head h at channels
//   [hD, (h+1)D); SCALE_Q = D^(-1/2), SCALE_K = 1; optional boolean mask as bits (true = blocked),
//   mask[(b NQ + n) MW + k / 32] bit k % 32.
// Each lane owns QPL queries (n0 + lane + SG i); a subgroup walks the keys SG at a time: lane l
// loads key / value k0 + l and subgroupShuffle hands them to every lane, so one load serves
// SG * QPL multiply-adds and one shuffle QPL (on lavapipe the shuffles, not the FMAs, bound
// this loop: QPL 1 -> 2 was 1.6x).
// Keys and values are read through texel buffers: lavapipe turns a storage-buffer load of
// per-lane addresses into a loop over the lanes and a texelFetch into one vector gather (4.7x
// faster self-attention at 16^3 on an AMD EPYC, docs/PERFORMANCE.md).
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint SG = 8;
layout(constant_id = 2) const uint NQ = 1;
layout(constant_id = 3) const uint NK = 1;
layout(constant_id = 4) const uint D = 1;   // channels per head
layout(constant_id = 5) const float SCALE_Q = 1.0;
layout(constant_id = 6) const float SCALE_K = 1.0;
// Element strides: token, channel, head, batch; Q for q, K for k and v (k and v start at
// K_OFFSET / V_OFFSET of their buffers), O for the output.
layout(constant_id = 7) const uint Q_TOK = 1;
layout(constant_id = 8) const uint Q_CH = 1;
layout(constant_id = 9) const uint Q_HEAD = 1;
layout(constant_id = 10) const uint Q_BATCH = 1;
layout(constant_id = 11) const uint K_TOK = 1;
layout(constant_id = 12) const uint K_CH = 1;
layout(constant_id = 13) const uint K_HEAD = 1;
layout(constant_id = 14) const uint K_BATCH = 1;
layout(constant_id = 15) const uint V_OFFSET = 0;
layout(constant_id = 21) const uint K_OFFSET = 0;
layout(constant_id = 16) const uint O_TOK = 1;
layout(constant_id = 17) const uint O_CH = 1;
layout(constant_id = 18) const uint O_HEAD = 1;
layout(constant_id = 19) const uint O_BATCH = 1;
layout(constant_id = 20) const bool HAS_MASK = false;
layout(constant_id = 22) const uint QPL = 1;  // queries per lane
// Keys / values fetched 4 tokens a texel (token-contiguous layouts, K_TOK == 1, with the
// offsets, strides and NK multiples of 4 and of SG): a fetch covers SG tokens x 4 channels, so
// a block's keys and values take D / 4 fetches each instead of D (each a driver call and, for
// one float a lane, a hardware gather on CPU drivers).
layout(constant_id = 23) const bool TOKEN_VEC = false;
// Keys / values fetched 4 channels a texel (channel-contiguous layouts, K_CH == 1, with D, the
// offsets and the other strides multiples of 4): each lane fetches its own key's D channels
// as D / 4 texels.
layout(constant_id = 24) const bool CHANNEL_VEC = false;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Q { float data[]; } q;
layout(set = 0, binding = 1) uniform samplerBuffer k;
layout(set = 0, binding = 2) uniform samplerBuffer v;
layout(set = 0, binding = 3) readonly buffer Mask { uint data[]; } mask;
layout(set = 0, binding = 4) writeonly buffer Dst { float data[]; } dst;
layout(set = 0, binding = 5) uniform samplerBuffer k4; // k and v as vec4 texels (TOKEN_VEC)
layout(set = 0, binding = 6) uniform samplerBuffer v4;

const uint MW = (NK + 31) / 32;
// Register block of the scores, queries x keys (2 x 4, 4 x 2 and 8 x 1 within noise of each
// other on lavapipe; 4 x 4 spills).
const uint SCORE_QB = QPL < 2u ? QPL : 2u;
const uint SCORE_KB = SG < 4u ? SG : 4u;
const float NEG_INF = -1.0 / 0.0;
// TOKEN_VEC: lanes a channel (each holds 4 of the block's SG tokens) and texels a lane.
const uint LPC = SG / 4u;
const uint D4 = (D + 3u) / 4u;
// TOKEN_VEC: lane of token j's value of channel c, in component j % 4 of texel c / 4.
#define TOKEN_LANE(c, j) (((c) % 4u) * LPC + (j) / 4u)

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint sub = gl_LocalInvocationID.x / SG;
    // The lane's queries; whole subgroups stay active for the shuffles (clamped duplicates).
    const uint n0 = (gl_WorkGroupID.x * (WG / SG) + sub) * (SG * QPL) + lane;
    const uint h = gl_WorkGroupID.y, b = gl_WorkGroupID.z;
    const uint kb = b * K_BATCH + h * K_HEAD;  // k and v share strides
    float qr[QPL][D], acc[QPL][D], m[QPL], l[QPL];
    [[unroll]] for (uint i = 0; i < QPL; ++i) {
        const uint qb = b * Q_BATCH + h * Q_HEAD + min(n0 + SG * i, NQ - 1) * Q_TOK;
        [[unroll]] for (uint c = 0; c < D; ++c) {
            qr[i][c] = q.data[qb + c * Q_CH] * SCALE_Q;
            acc[i][c] = 0.0;
        }
        m[i] = NEG_INF;
        l[i] = 0.0;
    }
    for (uint k0 = 0; k0 < NK; k0 += SG) {
        const uint key = min(k0 + lane, NK - 1);
        // The scores in register blocks of SCORE_QB queries x SCORE_KB keys with the channels
        // innermost: the block's accumulators stay in registers for all D channels, where all
        // QPL * SG at once are spilled on CPU drivers (a load and a store per multiply-add;
        // T = 4096, C = 128 on lavapipe: 212 -> 189-195 ms). The lane's key channels stay in
        // registers and are shuffled per block (precomputing all D * SG broadcasts was no
        // faster and costs D * SG registers a lane on GPUs).
        float kc[D];
        vec4 kq[D4];
        if (TOKEN_VEC) {
            [[unroll]] for (uint c4 = 0; c4 < D4; ++c4) {
                const uint c = min(4u * c4 + lane / LPC, D - 1u);
                kq[c4] = texelFetch(k4, int((K_OFFSET + kb + c * K_CH + k0) / 4u + lane % LPC)) * SCALE_K;
            }
        } else if (CHANNEL_VEC) {
            [[unroll]] for (uint c4 = 0; c4 < D4; ++c4) {
                const vec4 t = texelFetch(k4, int((K_OFFSET + kb + key * K_TOK) / 4u + c4)) * SCALE_K;
                [[unroll]] for (uint e = 0; e < 4u; ++e) {
                    if (4u * c4 + e < D) kc[4u * c4 + e] = t[e];
                }
            }
        } else {
            [[unroll]] for (uint c = 0; c < D; ++c) kc[c] = texelFetch(k, int(K_OFFSET + kb + key * K_TOK + c * K_CH)).x * SCALE_K;
        }
        float s[QPL][SG];
        [[unroll]] for (uint i0 = 0; i0 < QPL; i0 += SCORE_QB) {
            [[unroll]] for (uint j0 = 0; j0 < SG; j0 += SCORE_KB) {
                float a[SCORE_QB][SCORE_KB];
                [[unroll]] for (uint ii = 0; ii < SCORE_QB; ++ii) [[unroll]] for (uint jj = 0; jj < SCORE_KB; ++jj) a[ii][jj] = 0.0;
                [[unroll]] for (uint c = 0; c < D; ++c) {
                    float kj[SCORE_KB];
                    [[unroll]] for (uint jj = 0; jj < SCORE_KB; ++jj) {
                        const uint j = min(j0 + jj, SG - 1);
                        kj[jj] = TOKEN_VEC ? subgroupShuffle(kq[c / 4u][j % 4u], TOKEN_LANE(c, j)) : subgroupShuffle(kc[c], j);
                    }
                    [[unroll]] for (uint ii = 0; ii < SCORE_QB; ++ii) {
                        [[unroll]] for (uint jj = 0; jj < SCORE_KB; ++jj)
                            a[ii][jj] = fma(qr[min(i0 + ii, QPL - 1)][c], kj[jj], a[ii][jj]);
                    }
                }
                [[unroll]] for (uint ii = 0; ii < SCORE_QB; ++ii) {
                    [[unroll]] for (uint jj = 0; jj < SCORE_KB; ++jj) {
                        if (i0 + ii < QPL && j0 + jj < SG) s[i0 + ii][j0 + jj] = a[ii][jj];
                    }
                }
            }
        }
        float corr[QPL];
        [[unroll]] for (uint i = 0; i < QPL; ++i) {
            // The SG (<= 64, k0 a multiple of SG) keys of this block lie in at most two mask
            // words.
            uint lo = 0, hi = 0;
            const uint sh = k0 % 32;
            if (HAS_MASK) {
                const uint row = (b * NQ + min(n0 + SG * i, NQ - 1)) * MW;
                lo = mask.data[row + k0 / 32];
                hi = mask.data[row + min((k0 + SG - 1) / 32, MW - 1)];
            }
            float mb = m[i];
            [[unroll]] for (uint j = 0; j < SG; ++j) {
                const uint bit = j + sh < 32 ? (lo >> (j + sh)) : (hi >> (j + sh - 32));
                const bool blocked = k0 + j >= NK || (HAS_MASK && (bit & 1u) != 0);
                s[i][j] = blocked ? NEG_INF : s[i][j];
                mb = max(mb, s[i][j]);
            }
            // mb stays -inf while every key so far is blocked: keep exp() away from inf - inf.
            const float base = mb == NEG_INF ? 0.0 : mb;
            corr[i] = exp(m[i] - base);
            l[i] *= corr[i];
            [[unroll]] for (uint j = 0; j < SG; ++j) {
                s[i][j] = exp(s[i][j] - base);
                l[i] += s[i][j];
            }
            m[i] = mb;
        }
        vec4 vq[D4];
        if (TOKEN_VEC) {
            [[unroll]] for (uint c4 = 0; c4 < D4; ++c4) {
                const uint c = min(4u * c4 + lane / LPC, D - 1u);
                vq[c4] = texelFetch(v4, int((V_OFFSET + kb + c * K_CH + k0) / 4u + lane % LPC));
            }
        } else if (CHANNEL_VEC) {
            [[unroll]] for (uint c4 = 0; c4 < D4; ++c4) vq[c4] = texelFetch(v4, int((V_OFFSET + kb + key * K_TOK) / 4u + c4));
        }
        [[unroll]] for (uint c = 0; c < D; ++c) {
            const float vc = TOKEN_VEC ? 0.0
                : CHANNEL_VEC ? vq[c / 4u][c % 4u] : texelFetch(v, int(V_OFFSET + kb + key * K_TOK + c * K_CH)).x;
            float a[QPL];
            [[unroll]] for (uint i = 0; i < QPL; ++i) a[i] = acc[i][c] * corr[i];
            [[unroll]] for (uint j = 0; j < SG; ++j) {
                const float vj = TOKEN_VEC ? subgroupShuffle(vq[c / 4u][j % 4u], TOKEN_LANE(c, j)) : subgroupShuffle(vc, j);
                [[unroll]] for (uint i = 0; i < QPL; ++i) a[i] = fma(s[i][j], vj, a[i]);
            }
            [[unroll]] for (uint i = 0; i < QPL; ++i) acc[i][c] = a[i];
        }
    }
    [[unroll]] for (uint i = 0; i < QPL; ++i) {
        const uint n = n0 + SG * i;
        if (n < NQ) {
            const float inv = 1.0 / l[i];
            const uint ob = b * O_BATCH + h * O_HEAD + n * O_TOK;
            [[unroll]] for (uint c = 0; c < D; ++c) dst.data[ob + c * O_CH] = acc[i][c] * inv;
        }
    }
}
