#version 450
// ViT token embedding (timm VisionTransformer, class token first, pos_embed added after the
// concat): out[b, 0, c] = cls[c] + pos[0, c]; out[b, 1 + p, c] = bias[c] + pos[1 + p, c]
// + sum_{ci, ky, kx} w[c, ci, ky, kx] * img[b, ci, py * P + ky, px * P + kx], with patch
// p = py * G + px in row-major order (the Conv2d(3, C, P, stride P) patch projection).
// One invocation per (token, channel); the image is (B, 3, IMG, IMG) normalised floats.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint C = 1;     // embed width
layout(constant_id = 2) const uint P = 14;    // patch size
layout(constant_id = 3) const uint G = 16;    // patches per side (IMG / P)
layout(constant_id = 4) const bool HAS_BIAS = false;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Img { float data[]; } img;
layout(set = 0, binding = 1) readonly buffer Wt { float data[]; } weight;  // (C, 3, P, P)
layout(set = 0, binding = 2) readonly buffer Bias { float data[]; } bias;
layout(set = 0, binding = 3) readonly buffer Cls { float data[]; } cls;     // (C)
layout(set = 0, binding = 4) readonly buffer Pos { float data[]; } pos;     // (1 + G*G, C)
layout(set = 0, binding = 5) writeonly buffer Dst { float data[]; } dst;    // (B, 1 + G*G, C)

void main() {
    const uint c = gl_GlobalInvocationID.x;
    const uint token = gl_WorkGroupID.y;
    const uint b = gl_WorkGroupID.z;
    if (c >= C) {
        return;
    }
    const uint tokens = 1 + G * G;
    const uint side = G * P;
    float v;
    if (token == 0) {
        v = cls.data[c];
    } else {
        const uint p = token - 1, py = p / G, px = p % G;
        v = HAS_BIAS ? bias.data[c] : 0.0;
        for (uint ci = 0; ci < 3; ++ci) {
            for (uint ky = 0; ky < P; ++ky) {
                const uint row = ((b * 3 + ci) * side + py * P + ky) * side + px * P;
                const uint wrow = ((c * 3 + ci) * P + ky) * P;
                for (uint kx = 0; kx < P; ++kx) v = fma(weight.data[wrow + kx], img.data[row + kx], v);
            }
        }
    }
    dst.data[(b * tokens + token) * C + c] = v + pos.data[token * C + c];
}
