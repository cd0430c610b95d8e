// Spec constants, bindings and derived extents shared by conv3d_igemm.comp and
// conv3d_row4.comp. Inputs and weights are uniform texel buffers (texelFetch: vector gathers on
// CPU drivers, where storage-buffer loads of per-lane addresses are per-lane loops); igemm reads
// the 1-channel views x1 / skip1, row4 the 4-channel views x4 / skip4 (its rows are whole
// vec4s), so each kernel keeps only the pair it uses.
#ifndef LASVK_CONV3D_IO_GLSL
#define LASVK_CONV3D_IO_GLSL

layout(constant_id = 0) const uint WG = 64;  // multiple of SG
layout(constant_id = 1) const uint CIN = 1;  // total input channels (x and x2)
layout(constant_id = 2) const uint CIN1 = 1; // channels of x
layout(constant_id = 3) const uint COUT = 1;
layout(constant_id = 4) const uint D = 1;    // logical input extents (after the upsample)
layout(constant_id = 5) const uint H = 1;
layout(constant_id = 6) const uint W = 1;
layout(constant_id = 7) const uint OD = 1;
layout(constant_id = 8) const uint OH = 1;
layout(constant_id = 9) const uint OW = 1;
layout(constant_id = 10) const uint KS = 3;
layout(constant_id = 11) const uint STRIDE = 1;
layout(constant_id = 12) const uint PAD = 1;
layout(constant_id = 13) const bool UPSAMPLE = false;
layout(constant_id = 14) const bool HAS_BIAS = false;
layout(constant_id = 15) const bool HAS_RESIDUAL = false;
layout(constant_id = 16) const uint TM = 16;
layout(constant_id = 17) const uint SG = 8;  // must equal the device's subgroup size
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) uniform samplerBuffer x1;
layout(set = 0, binding = 1) uniform samplerBuffer x4;
layout(set = 0, binding = 2) uniform samplerBuffer skip1;
layout(set = 0, binding = 3) uniform samplerBuffer skip4;
layout(set = 0, binding = 4) uniform samplerBuffer w1;
layout(set = 0, binding = 5) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 6) readonly buffer Residual { float data[]; } residual;
layout(set = 0, binding = 7) writeonly buffer Dst { float data[]; } dst;

const uint TAPS = KS * KS * KS;
const uint SHIFT = UPSAMPLE ? 1 : 0;
// Stored extents of x / x2.
const uint PD = D >> SHIFT, PH = H >> SHIFT, PW = W >> SHIFT;
const uint PS = PD * PH * PW;
const uint OSIZE = OD * OH * OW;

#endif
