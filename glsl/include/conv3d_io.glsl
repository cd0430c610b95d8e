// Spec constants, bindings and derived extents shared by conv3d_igemm.comp and
// conv3d_row4.comp. Inputs and weights are uniform texel buffers (texelFetch: vector gathers on
// CPU drivers, where storage-buffer loads of per-lane addresses are per-lane loops); igemm reads
// the 1-channel views x1 / skip1, row4 the 4-channel views x4 / skip4 (its rows are whole
// vec4s), so each kernel keeps only the pair it uses.
#ifndef LASVK_CONV3D_IO_GLSL
#define LASVK_CONV3D_IO_GLSL

// Shapes are push constants, not specialization constants: CPU drivers compile every
// specialization with LLVM (about a second for conv3d_row4), and shapes only enter index math,
// so one pipeline serves every level of the U-Net with the same channel tiling.
layout(constant_id = 0) const uint WG = 64;  // multiple of SG
layout(constant_id = 1) const uint KS = 3;
layout(constant_id = 2) const uint STRIDE = 1;
layout(constant_id = 3) const uint PAD = 1;
layout(constant_id = 4) const bool UPSAMPLE = false;
layout(constant_id = 7) const uint TM = 16;
layout(constant_id = 8) const uint SG = 8;  // must equal the device's subgroup size
layout(constant_id = 9) const bool HAS_SKIP = false;  // x2 present (CIN > CIN1)
// CIN1 and CIN - CIN1 are multiples of SG: every channel slice is whole.
layout(constant_id = 10) const bool FULL_SLICES = false;
// conv3d_row4: weights spread over lanes by tap, not by input channel (fewer input channels
// than lanes in x and in the skip, e.g. the (x, self_cond) input conv).
layout(constant_id = 12) const bool WEIGHTS_BY_TAP = false;
// Weight rows padded to 4 taps: k3 weights stored (C_out, C_in, 3, 3, 4), kw = 3 zero
// (conv3d::pad_weight_rows), so that conv3d_row4 loads a (kd, kh) row's taps as one vec4 (one
// gather instead of three: a quarter of its time at 32^3 x 64 on lavapipe).
layout(constant_id = 13) const bool ROW4W = false;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer x4;
layout(set = 0, binding = 2) uniform samplerBuffer skip1;
layout(set = 0, binding = 3) uniform samplerBuffer skip4;
layout(set = 0, binding = 4) uniform samplerBuffer w1;
layout(set = 0, binding = 5) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 6) readonly buffer Residual { float data[]; } residual;
layout(set = 0, binding = 7) writeonly buffer Dst { float data[]; } dst;

layout(push_constant) uniform Shape {
    uint cin;   // total input channels (x and x2)
    uint cin1;  // channels of x
    uint cout;
    uint d, h, w;     // logical input extents (after the upsample)
    uint od, oh, ow;  // output extents
    uint epilogue;    // bit 0: add bias, bit 1: add residual
} shape;
#define CIN shape.cin
#define CIN1 shape.cin1
#define COUT shape.cout
#define D shape.d
#define H shape.h
#define W shape.w
#define OD shape.od
#define OH shape.oh
#define OW shape.ow
// The epilogue is a push constant too: a uniform branch after the whole reduction, and one
// pipeline fewer to compile per combination (lavapipe: a second or more each).
#define HAS_BIAS ((shape.epilogue & 1u) != 0u)
#define HAS_RESIDUAL ((shape.epilogue & 2u) != 0u)

// Weight elements per (output, input channel) and per (kd, kh) row.
const uint WSTRIDE = ROW4W ? 4 : KS;
const uint TAPS = KS * KS * WSTRIDE;
const uint SHIFT = UPSAMPLE ? 1 : 0;
// Stored extents of x / x2.
#define PD (D >> SHIFT)
#define PH (H >> SHIFT)
#define PW (W >> SHIFT)
#define PS (PD * PH * PW)
#define OSIZE (OD * OH * OW)

#endif
