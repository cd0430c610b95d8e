#version 450
// 3D convolution k3 pad 1 (or k1 pad 0) as an implicit GEMM over rows of whole vec4s ("row4"):
// the fast case of conv3d_igemm.comp (same semantics, bindings and spec constants, see
// conv3d_io.glsl). Lane l holds VPL adjacent output voxels of one row and loads their inputs
// as SRC4 vec4s per input channel and (kd, kh): the kw = 1 taps `t1`, and for stride 1 the
// kw = 0 and kw = 2 taps are t1 shifted by one voxel, completed by a shuffle from the
// neighbouring lane (and two edge loads per subgroup). A subgroup owns TM output channels x
// VPL*SG voxels; weights come by subgroupShuffle as in conv3d_igemm, so each weight broadcast
// serves 3 * VPL multiply-adds: VPL = 8 (half the broadcasts and loads per multiply-add of
// VPL = 4) is what makes these kernels fast on lavapipe.
// Variants (the ops pick one, and set KS, STRIDE, PAD and UPSAMPLE of conv3d_io.glsl to match):
// - plain (stride 1, W % 4 == 0): VPL 4, one vec4;
// - plain8 (stride 1, W % 8 == 0): VPL 8, two vec4s;
// - up2 (stride 1, nearest-2x upsampled input, stored W % 4 == 0): VPL 8 from one stored
//   vec4 s, each stored voxel feeding two outputs: t1 = (s0 s0 s1 s1 s2 s2 s3 s3), and its
//   shifts are the kw = 0 and 2 taps of the upsampled row;
// - down2 (stride 2, output W % 8 == 0): VPL 8 from four vec4s v0..v15 of the input row:
//   t1 = even voxels (v0 v2 .. v14), kw = 2 taps t2 = odd ones (v1 v3 .. v15), kw = 0 taps t2
//   shifted right by one with the left neighbour lane's v15;
// - k1 (kernel 1, pad 0, W % 8 == 0: the 1x1 convs): VPL 8 from two vec4s, one tap;
// - fold (k3 of a nearest-2x upsampled input, folded): the upsample and the 3x3x3 conv
//   compose, for each parity phase (pz, py, px) of the output, into a 2x2x2 conv of the stored
//   input with weights summed at load (conv3d::fold_upsample_weights, layout
//   (4 phases pz*2+py, C_out, C_in, 2, 2, 4 = (px, tap))): 8 taps per output instead of 27.
//   Output rows are visited phase-major (all rows of phase (0,0), then (0,1), ...), so a
//   subgroup's rows share their phase and its weights (the op checks that each phase block is
//   whole subgroups). VPL 8 from one stored vec4 s: output 2m reads s[m-1], s[m]; 2m+1 reads
//   s[m], s[m+1].
// @variant plain
// @variant plain8 ROW_VPL8
// @variant up2 ROW_UP2
// @variant down2 ROW_DOWN2
// @variant k1 ROW_K1
// @variant fold ROW_FOLD
#extension GL_GOOGLE_include_directive : require
#extension GL_EXT_control_flow_attributes : require
#extension GL_KHR_shader_subgroup_basic : require
#extension GL_KHR_shader_subgroup_shuffle : require
#include "common.glsl"
#include "conv3d_io.glsl"
layout(local_size_x_id = 0) in;

// The residual and the output as vec4s (output rows are whole vec4s here): a lane's 4 voxels
// of a channel are one gather and one store, not four per-lane loops.
layout(set = 0, binding = 8) uniform samplerBuffer residual4;
layout(set = 0, binding = 9) writeonly buffer Dst4 { vec4 data[]; } dst4;
// The weights as vec4s (rows of 4 taps, ROW4W).
layout(set = 0, binding = 10) uniform samplerBuffer w4;

// VPL: output voxels per lane; SRC4: stored vec4s a lane loads per channel and (kd, kh);
// CENTRE / ODD: the lane's kw = 1 taps and (down2) its odd voxels from vec4s c, c2, c3, c4.
#if defined(ROW_FOLD)
#define VPL 8u
#define SRC4 1u
#define CENTRE float[4](c.x, c.y, c.z, c.w)
#elif defined(ROW_UP2)
#define VPL 8u
#define SRC4 1u
#define CENTRE float[8](c.x, c.x, c.y, c.y, c.z, c.z, c.w, c.w)
#elif defined(ROW_VPL8)
#define VPL 8u
#define SRC4 2u
#define CENTRE float[8](c.x, c.y, c.z, c.w, c2.x, c2.y, c2.z, c2.w)
#elif defined(ROW_K1)
#define VPL 8u
#define SRC4 2u
#define CENTRE float[8](c.x, c.y, c.z, c.w, c2.x, c2.y, c2.z, c2.w)
#elif defined(ROW_DOWN2)
#define VPL 8u
#define SRC4 4u
#define CENTRE float[8](c.x, c.z, c2.x, c2.z, c3.x, c3.z, c4.x, c4.z)
#define ODD float[8](c.y, c.w, c2.y, c2.w, c3.y, c3.w, c4.y, c4.w)
#else
#define VPL 4u
#define SRC4 1u
#define CENTRE float[4](c.x, c.y, c.z, c.w)
#endif
// KROWS: (kd, kh) rows per input channel; RW: weights per row and output channel; WTAPS:
// weights per (output, input channel).
#ifdef ROW_FOLD
// The folded k3 kernel spans KS - 1 = 2 stored voxels per axis; per row, 2 x-phases x 2 taps.
#define KROWS (KS - 1u)
#define RW (2u * (KS - 1u))
#else
#define KROWS KS
#define RW KS
#endif
// Weight elements per (kd, kh) row as stored: RW, or 4 for rows padded (ROW4W; fold rows are
// 4 by layout), loaded as one vec4 from w4.
#define WROW (ROW4W ? 4u : RW)
#define WTAPS (KROWS * KROWS * WROW)
// Elements of t1: the lane's kw = 1 taps, or (fold) its 4 stored voxels.
#ifdef ROW_FOLD
#define T1N 4u
#else
#define T1N VPL
#endif
// vec4s per stored row and per stored channel.
#define PW4 (PW / 4u)
#define PS4 (PS / 4u)

// kw = 0 and kw = 2 taps of output e (lo / hi: the voxels left and right of the lane's).
#ifdef ROW_DOWN2
#define LEFT(e) ((e) == 0 ? lo : t2[(e) == 0 ? 0 : (e) - 1])
#define RIGHT(e) t2[e]
#else
#define LEFT(e) ((e) == 0 ? lo : t1[(e) == 0 ? 0 : (e) - 1])
#define RIGHT(e) ((e) == VPL - 1 ? hi : t1[(e) == VPL - 1 ? (e) : (e) + 1])
#endif

// Taps kw = 0, 1, 2 (k1: the one tap; fold: two stored voxels for each output parity) of one
// input channel into the lane's VPL outputs.
#if defined(ROW_FOLD)
// Stored voxel k of the lane's row segment: lo (k = -1), the vec4 (0..3), hi (4).
#define STORED(k) ((k) < 0 ? lo : ((k) > 3 ? hi : t1[(k) < 0 ? 0 : ((k) > 3 ? 3 : (k))]))
#define STEP4(kk, WEIGHT) { \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        const float e0 = WEIGHT(i, 0, kk), e1 = WEIGHT(i, 1, kk), o0 = WEIGHT(i, 2, kk), o1 = WEIGHT(i, 3, kk); \
        [[unroll]] for (int m = 0; m < 4; ++m) { \
            acc[i][2 * m] = fma(e0, STORED(m - 1), fma(e1, t1[m], acc[i][2 * m])); \
            acc[i][2 * m + 1] = fma(o0, t1[m], fma(o1, STORED(m + 1), acc[i][2 * m + 1])); \
        } \
    } }
#elif defined(ROW_K1)
#define STEP4(kk, WEIGHT) { \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        const float a1 = WEIGHT(i, 0, kk); \
        [[unroll]] for (uint e = 0; e < VPL; ++e) acc[i][e] = fma(a1, t1[e], acc[i][e]); \
    } }
#else
#define STEP4(kk, WEIGHT) { \
    [[unroll]] for (uint i = 0; i < TM; ++i) { \
        const float a0 = WEIGHT(i, 0, kk), a1 = WEIGHT(i, 1, kk), a2 = WEIGHT(i, 2, kk); \
        [[unroll]] for (uint e = 0; e < VPL; ++e) \
            acc[i][e] = fma(a0, LEFT(e), fma(a1, t1[e], fma(a2, RIGHT(e), acc[i][e]))); \
    } }
#endif

// One input channel at offset `cbase` (in vec4) of BUF: the lane's vectors, and the voxels
// left of lane 0 and right of the last lane (edge loads), exchanged by shuffles.
#define LOAD4(BUF, cbase) \
    const vec4 c = row_ok ? texelFetch(BUF, int((cbase) + idx4)) : vec4(0.0); \
    const vec4 c2 = (SRC4 >= 2 && row_ok) ? texelFetch(BUF, int((cbase) + idx4 + 1)) : vec4(0.0); \
    const vec4 c3 = (SRC4 >= 4 && row_ok) ? texelFetch(BUF, int((cbase) + idx4 + 2)) : vec4(0.0); \
    const vec4 c4 = (SRC4 >= 4 && row_ok) ? texelFetch(BUF, int((cbase) + idx4 + 3)) : vec4(0.0); \
    const float t1[T1N] = CENTRE; \
    LOAD_NEIGHBOURS(BUF, cbase)

#if defined(ROW_K1)
#define LOAD_NEIGHBOURS(BUF, cbase)
#elif defined(ROW_DOWN2)
// Only the left neighbour: the last kw = 2 tap is the lane's own v15.
#define LOAD_NEIGHBOURS(BUF, cbase) \
    const float t2[VPL] = ODD; \
    const float edge_lo = texelFetch(BUF, int((cbase) + lo4)).w; \
    float lo = subgroupShuffle(t2[VPL - 1], lane == 0 ? 0 : lane - 1); \
    lo = lane == 0 ? edge_lo : lo; \
    lo = lo_ok ? lo : 0.0;
#else
// t1's last element: the stored voxel the right neighbour lane needs (fold: t1 holds the
// lane's 4 stored voxels, the other variants its VPL taps).
#define LOAD_NEIGHBOURS(BUF, cbase) \
    const float edge_lo = texelFetch(BUF, int((cbase) + lo4)).w, edge_hi = texelFetch(BUF, int((cbase) + hi4)).x; \
    float lo = subgroupShuffle(t1[T1N - 1], lane == 0 ? 0 : lane - 1); \
    float hi = subgroupShuffle(t1[0], lane == SG - 1 ? lane : lane + 1); \
    lo = lane == 0 ? edge_lo : lo; \
    hi = lane == SG - 1 ? edge_hi : hi; \
    lo = lo_ok ? lo : 0.0; \
    hi = hi_ok ? hi : 0.0;
#endif

// Weights, two ways (spec constant WEIGHTS_BY_TAP in conv3d_io.glsl):
// - by input channel: lane l loads wt[kw][i] of input channel c0 + l for output channel
//   co0 + i, handed to every lane by shuffles (SG channels share TM * 3 loads);
// - by tap, for fewer input channels than lanes: one input channel's TM * 3 weights spread
//   over the lanes as f = m * SG + lane -> (output channel f / KS, kw f % KS), NWV loads a
//   channel.
const uint NWV = (RW * TM + SG - 1) / SG;
#define WEIGHT_BY_CHANNEL(i, j, kk) subgroupShuffle(wt[j][i], (kk))
#define WEIGHT_BY_TAP(i, j, kk) subgroupShuffle(wv[(RW * (i) + (j)) / SG], (RW * (i) + (j)) % SG)
// By tap with rows of 4 weights as stored (WROW == 4): lane l loads the row of output channel
// co0 + m * SG + l as one vec4, (TM + SG - 1) / SG fetches a channel instead of NWV one-float
// fetches (hardware gathers on CPU drivers).
const uint NWR = (TM + SG - 1) / SG;
#define WEIGHT_BY_ROW(i, j, kk) subgroupShuffle(wr[(i) / SG][j], (i) % SG)
#define ACCUMULATE4(BUF, NCH, WOFF) \
    if (WEIGHTS_BY_TAP && WROW == 4u) { \
        for (uint ch = 0; ch < (NCH); ++ch) { \
            vec4 wr[NWR]; \
            [[unroll]] for (uint m = 0; m < NWR; ++m) { \
                const uint co = min(co0 + m * SG + lane, COUT - 1); \
                wr[m] = texelFetch(w4, int((((wphase + co) * CIN + (WOFF) + ch) * WTAPS + tap0) / 4)); \
            } \
            LOAD4(BUF, (batch * (NCH) + ch) * PS4) STEP4(0, WEIGHT_BY_ROW) \
        } \
    } else if (WEIGHTS_BY_TAP) { \
        for (uint ch = 0; ch < (NCH); ++ch) { \
            float wv[NWV]; \
            [[unroll]] for (uint m = 0; m < NWV; ++m) { \
                const uint f = m * SG + lane, co = min(co0 + min(f / RW, TM - 1), COUT - 1); \
                wv[m] = texelFetch(w1, int(((wphase + co) * CIN + (WOFF) + ch) * WTAPS + tap0 + f % RW)).x; \
            } \
            LOAD4(BUF, (batch * (NCH) + ch) * PS4) STEP4(0, WEIGHT_BY_TAP) \
        } \
    } else { \
        for (uint c0 = 0; c0 < (NCH); c0 += SG) { \
            float wt[RW][TM]; \
            const uint wci = min((WOFF) + c0 + lane, CIN - 1); \
            [[unroll]] for (uint i = 0; i < TM; ++i) { \
                const uint wb = (wrow[i] + wci) * WTAPS + tap0; \
                if (ROW4W) { \
                    const vec4 q = texelFetch(w4, int(wb / 4)); \
                    [[unroll]] for (uint j = 0; j < RW; ++j) wt[j][i] = q[j]; \
                } else { \
                    [[unroll]] for (uint j = 0; j < RW; ++j) wt[j][i] = texelFetch(w1, int(wb + j)).x; \
                } \
            } \
            const uint xb = (batch * (NCH) + c0) * PS4; \
            if (FULL_SLICES || c0 + SG <= (NCH)) { \
                [[dont_unroll]] for (uint kk = 0; kk < SG; ++kk) { LOAD4(BUF, xb + kk * PS4) STEP4(kk, WEIGHT_BY_CHANNEL) } \
            } else { \
                for (uint kk = 0; kk < (NCH) - c0; ++kk) { LOAD4(BUF, xb + kk * PS4) STEP4(kk, WEIGHT_BY_CHANNEL) } \
            } \
        } \
    }

void main() {
    const uint lane = gl_SubgroupInvocationID;
    const uint sub = gl_LocalInvocationID.x / SG;
    const uint v0 = (gl_WorkGroupID.x * (WG / SG) + sub) * (VPL * SG);
    const uint co0 = gl_WorkGroupID.y * TM;
    const uint batch = gl_WorkGroupID.z;
    const uint o = min(v0 + VPL * lane, OSIZE - VPL);
#ifdef ROW_FOLD
    // Logical row r (phase-major) -> phase q = (pz, py) and the stored row (zl, yl) it sits on.
    const uint r = o / OW, qrows = (OD / 2) * (OH / 2), q = r / qrows, rq = r % qrows;
    const int zl = int(rq / (OH / 2)), yl = int(rq % (OH / 2)), pz = int(q >> 1), py = int(q & 1u);
    const int od = 2 * zl + pz, oh = 2 * yl + py, ow0 = int(o % OW);
    // This phase's weights, (C_out, C_in, 2, 2, 4) each.
    const uint wphase = q * COUT;
#else
    const int od = int(o / (OH * OW)), oh = int((o / OW) % OH), ow0 = int(o % OW);
    const uint wphase = 0;
#endif
    float acc[TM][VPL];
    uint wrow[TM];
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        wrow[i] = (wphase + min(co0 + i, COUT - 1)) * CIN;
        [[unroll]] for (uint e = 0; e < VPL; ++e) acc[i][e] = 0.0;
    }
    // The neighbour voxels exist unless this lane's vector starts / ends its row.
    const bool first_in_row = ow0 == 0, last_in_row = ow0 + int(VPL) == int(OW);
    for (uint kd = 0; kd < KROWS; ++kd) {
        for (uint kh = 0; kh < KROWS; ++kh) {
            const uint tap0 = (kd * KROWS + kh) * WROW;
#ifdef ROW_FOLD
            // Stored rows: phase 0 reads o/2 - 1 and o/2, phase 1 o/2 and o/2 + 1 (PAD = 1).
            const int sd = zl + pz + int(kd) - int(PAD), sh = yl + py + int(kh) - int(PAD);
            const bool row_ok = sd >= 0 && sd < int(PD) && sh >= 0 && sh < int(PH);
            const uint idx4 = row_ok ? (uint(sd) * PH + uint(sh)) * PW4 + ((uint(ow0) * STRIDE) >> 1) / 4 : 0;
#else
            const int id = od * int(STRIDE) + int(kd) - int(PAD), ih = oh * int(STRIDE) + int(kh) - int(PAD);
            const bool row_ok = id >= 0 && id < int(D) && ih >= 0 && ih < int(H);
            // The stored row (rows of the upsampled input repeat stored ones) and the lane's
            // first vec4 in it.
            const uint idx4 = row_ok ? ((uint(id) >> SHIFT) * PH + (uint(ih) >> SHIFT)) * PW4 + ((uint(ow0) * STRIDE) >> SHIFT) / 4 : 0;
#endif
            // Lane 0's left and the last lane's right neighbour vectors (any lane's row works:
            // the value is only used where it is in the same row and inside).
            const uint lo4 = subgroupShuffle(idx4, 0) - (subgroupShuffle(idx4, 0) > 0 ? 1 : 0);
            const uint hi4 = min(subgroupShuffle(idx4, SG - 1) + SRC4, PS4 - 1);
            const bool lo_ok = row_ok && !first_in_row;
            const bool hi_ok = row_ok && !last_in_row;
            ACCUMULATE4(x4, CIN1, 0)
            if (HAS_SKIP) {
                ACCUMULATE4(skip4, CIN - CIN1, CIN1)
            }
        }
    }
    // Where the lane's first output sits in the output (fold: rows were visited phase-major).
    const uint out0 = (uint(od) * OH + uint(oh)) * OW + uint(ow0);
    [[unroll]] for (uint i = 0; i < TM; ++i) {
        const uint co = co0 + i;
        [[unroll]] for (uint e = 0; e < VPL; e += 4) {
            const uint ov = v0 + VPL * lane + e;
            if (co < COUT && ov < OSIZE) {
                const uint idx4 = ((batch * COUT + co) * OSIZE + out0 + e) / 4;
                vec4 v = vec4(acc[i][e], acc[i][e + 1], acc[i][e + 2], acc[i][e + 3]);
                if (HAS_BIAS) v += bias.data[co];
                if (HAS_RESIDUAL) v += texelFetch(residual4, int(idx4));
                dst4.data[idx4] = v;
            }
        }
    }
}
