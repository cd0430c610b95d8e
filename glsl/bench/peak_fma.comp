#version 450
// Roofline microbenchmark: FMA throughput. Each invocation runs ITERS rounds of 8 independent
// vec4 FMA chains (latency hidden by the independent accumulators), 64 FLOP per round.
// The sum is written so the compiler cannot drop the work.
layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint ITERS = 1024;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) writeonly buffer Out { float data[]; } dst;

void main() {
    const float seed = float(gl_GlobalInvocationID.x) * 1e-7;
    vec4 m = vec4(0.9999, 0.9998, 0.9997, 0.9996);
    vec4 add = vec4(seed);
    vec4 r0 = vec4(seed), r1 = r0 + 1.0, r2 = r0 + 2.0, r3 = r0 + 3.0;
    vec4 r4 = r0 + 4.0, r5 = r0 + 5.0, r6 = r0 + 6.0, r7 = r0 + 7.0;
    for (uint i = 0; i < ITERS; ++i) {
        r0 = fma(r0, m, add); r1 = fma(r1, m, add); r2 = fma(r2, m, add); r3 = fma(r3, m, add);
        r4 = fma(r4, m, add); r5 = fma(r5, m, add); r6 = fma(r6, m, add); r7 = fma(r7, m, add);
    }
    vec4 s = (r0 + r1) + (r2 + r3) + (r4 + r5) + (r6 + r7);
    dst.data[gl_GlobalInvocationID.x] = s.x + s.y + s.z + s.w;
}
