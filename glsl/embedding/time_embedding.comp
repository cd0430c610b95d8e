#version 450
// The official LearnedSinusoidalPosEmb: out[b] = [s, sin(f_0..f_{H-1}), cos(f_0..f_{H-1})] with
// f_j = ((s[b] * w[j]) * 2) * pi evaluated in f32 in PyTorch's order, s = log-SNR per sample,
// w (H = DIM / 2) learned. out is (B, DIM + 1).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint B = 1;
layout(constant_id = 2) const uint HALF = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer LogSnr { float data[]; } log_snr;
layout(set = 0, binding = 1) readonly buffer Freq { float data[]; } freq;
layout(set = 0, binding = 2) writeonly buffer Dst { float data[]; } dst;

void main() {
    const uint width = 2 * HALF + 1;
    const uint i = gl_GlobalInvocationID.x;
    if (i >= B * width) {
        return;
    }
    const uint b = i / width, j = i % width;
    const float s = log_snr.data[b];
    if (j == 0) {
        dst.data[i] = s;
        return;
    }
    const uint f = (j - 1) % HALF;
    precise float arg = s * freq.data[f];
    arg = arg * 2.0;
    arg = arg * 3.14159265358979323846;
    const vec2 sc = precise_sincos(arg);
    dst.data[i] = j <= HALF ? sc.x : sc.y;
}
