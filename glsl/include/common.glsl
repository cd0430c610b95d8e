// Shared helpers for las-vk kernels. Included with `#include "common.glsl"`.
#ifndef LASVK_COMMON_GLSL
#define LASVK_COMMON_GLSL

#extension GL_GOOGLE_include_directive : require

// Ceiling division for workgroup arithmetic.
uint div_up(uint a, uint b) { return (a + b - 1u) / b; }

// SiLU in f32: x * sigmoid(x). exp overflow for very negative x gives x / inf = -0, the limit.
float silu(float x) { return x / (1.0 + exp(-x)); }

// erfc(x) with a relative error below 1.2e-7 for all x (the Chebyshev fit of Numerical
// Recipes, 6.2): GLSL has no erf.
float erfc_approx(float x) {
    const float z = abs(x);
    const float t = 1.0 / (1.0 + 0.5 * z);
    const float r = t * exp(-z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 +
        t * (-0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 +
        t * (-0.82215223 + t * 0.17087277)))))))));
    return x >= 0.0 ? r : 2.0 - r;
}

// GELU with the exact erf (PyTorch's GELU(approximate='none')): x * Phi(x), written as
// 0.5 x erfc(-x / sqrt 2) so the negative tail keeps its relative precision.
float gelu_erf(float x) { return 0.5 * x * erfc_approx(-0.7071067811865476 * x); }

// Linear index of this invocation across a 1D grid-stride loop, and its stride. Dispatches are
// capped at 65535 groups per dimension, so large tensors loop.
#define GRID_STRIDE_LOOP(i, n, wg) \
    for (uint i = gl_GlobalInvocationID.x; i < (n); i += gl_NumWorkGroups.x * (wg))

// sin and cos of an f32 argument to about 1 ulp for |x| < 8192: Cody-Waite reduction by pi/2
// in three parts (the first two exact in f32 products), Cephes minimax polynomials on
// [-pi/4, pi/4]. Built-ins are only required to be accurate near 0 on GPUs; PyTorch evaluates
// the same f32 argument exactly, and the embeddings reach |x| of a few hundred.
vec2 precise_sincos(float x) {
    const float k = roundEven(x * 0.636619772367581343);
    float r = x - k * 1.5703125;
    r = r - k * 4.837512969970703125e-4;
    r = fma(-k, 7.549789948768648e-8, r);
    const float z = r * r;
    const float s = fma(fma(fma(-1.9515295891e-4, z, 8.3321608736e-3), z, -1.6666654611e-1) * z, r, r);
    const float c = fma(fma(fma(2.443315711809948e-5, z, -1.388731625493765e-3), z, 4.166664568298827e-2) * z, z,
                        fma(-0.5, z, 1.0));
    const int q = int(k) & 3;  // x = r + q * pi/2 (mod 2 pi)
    return q == 0 ? vec2(s, c) : q == 1 ? vec2(c, -s) : q == 2 ? vec2(-s, -c) : vec2(-c, s);
}

// exp in f32 to about 1 ulp over the normal range: reduction by ln 2 in two parts, Cephes
// polynomial (GPU built-ins may be off by 3 + 2|x| ulp).
float precise_exp(float x) {
    const float k = roundEven(x * 1.44269504088896341);
    const float r = fma(-k, -2.12194440e-4, x - k * 0.693359375);
    float p = fma(fma(fma(fma(fma(1.9875691500e-4, r, 1.3981999507e-3), r, 8.3334519073e-3), r, 4.1665795894e-2), r,
                      1.6666665459e-1), r, 5.0000001201e-1);
    p = fma(p, r * r, r) + 1.0;
    return ldexp(p, int(k));
}

#endif
