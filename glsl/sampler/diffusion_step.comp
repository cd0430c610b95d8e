#version 450
// One sampler step on every element (docs/spec-notes.md section 6), after the denoiser forward:
//   x0 = out_c (+ guidance: x0 = out_u + w (out_c - out_u), out_u the second batch half)
//   SDF: x0 = clamp(x0, -1, 1);  occupancy with t < 0.7: x0 = sign(x0)
//   x  = x_coef * x + x0_coef * x0 + noise_std * N(0, 1)     (noise_std 0 on the last step)
// and writes x (and x0 as the next self-condition) into both batch halves of the forward's
// inputs when guided. DDPM and DDIM differ only in the host-computed coefficients. Per-step
// values come from `params` (written before each replay), noise from Philox with counter
// (element, step, stream).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "philox.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;          // elements per batch half
layout(constant_id = 2) const bool GUIDED = false;  // forward batch holds [cond | uncond]
layout(constant_id = 3) const bool CLAMP = false;   // SDF stage
layout(constant_id = 4) const bool WRITE_SELF_COND = false;
// Tests: the step's noise comes from `injected` (N values written before each step) instead of
// Philox, to replay a reference run's noise exactly.
layout(constant_id = 5) const bool INJECTED_NOISE = false;
layout(local_size_x_id = 0) in;

// x_coef, x0_coef, noise_std, guidance, truncate (0/1), seed_lo, seed_hi, step (as float bits)
layout(set = 0, binding = 0) readonly buffer Params { uint data[]; } params;
layout(set = 0, binding = 1) buffer X { float data[]; } x;
layout(set = 0, binding = 2) readonly buffer Out { float data[]; } model_out;
layout(set = 0, binding = 3) writeonly buffer SelfCond { float data[]; } self_cond;
layout(set = 0, binding = 4) readonly buffer Injected { float data[]; } injected;

void main() {
    const float x_coef = uintBitsToFloat(params.data[0]);
    const float x0_coef = uintBitsToFloat(params.data[1]);
    const float noise_std = uintBitsToFloat(params.data[2]);
    const float w = uintBitsToFloat(params.data[3]);
    const bool truncate = params.data[4] != 0u;
    const uvec2 key = uvec2(params.data[5], params.data[6]);
    const uint step = params.data[7];
    GRID_STRIDE_LOOP(i, N, WG) {
        float x0 = model_out.data[i];
        if (GUIDED) {
            const float u = model_out.data[N + i];
            x0 = u + w * (x0 - u);
        }
        if (CLAMP) {
            x0 = clamp(x0, -1.0, 1.0);
        }
        if (truncate) {
            x0 = sign(x0);
        }
        float v = x_coef * x.data[i] + x0_coef * x0;
        if (noise_std > 0.0) {
            if (INJECTED_NOISE) {
                v += noise_std * injected.data[i];
            } else {
                const uvec4 r = philox4x32_10(uvec4(i, step, 0u, 0u), key);
                v += noise_std * normal_from_bits(r.x, r.y);
            }
        }
        x.data[i] = v;
        if (GUIDED) {
            x.data[N + i] = v;
        }
        if (WRITE_SELF_COND) {
            self_cond.data[i] = x0;
            if (GUIDED) {
                self_cond.data[N + i] = x0;
            }
        }
    }
}
