// Philox4x32-10 (Salmon et al., "Parallel random numbers: as easy as 1, 2, 3", SC 2011): a
// counter-based generator, so every noise value is a pure function of (seed, step, index) and
// the same seed gives the same samples on the same device whatever the dispatch order.
#ifndef LASVK_PHILOX_GLSL
#define LASVK_PHILOX_GLSL

uvec4 philox4x32_10(uvec4 ctr, uvec2 key) {
    for (int round = 0; round < 10; ++round) {
        uint hi0, lo0, hi1, lo1;
        umulExtended(0xD2511F53u, ctr.x, hi0, lo0);
        umulExtended(0xCD9E8D57u, ctr.z, hi1, lo1);
        ctr = uvec4(hi1 ^ ctr.y ^ key.x, lo1, hi0 ^ ctr.w ^ key.y, lo0);
        key += uvec2(0x9E3779B9u, 0xBB67AE85u);
    }
    return ctr;
}

// A standard normal from two 32-bit words (Box-Muller; u1 in (0, 1], so log is finite).
float normal_from_bits(uint a, uint b) {
    const float u1 = (float(a >> 8) + 1.0) * (1.0 / 16777216.0);
    const float u2 = float(b >> 8) * (1.0 / 16777216.0);
    return sqrt(-2.0 * log(u1)) * cos(6.2831853071795865 * u2);
}

#endif
