// Layout of the three-stage Winograd conv's two scratch matrices (transformed input V and
// transformed output Y; conv3d_winograd_gemm.rs): channel-major, then blocks of WINO_BLOCK
// tiles, then transform-domain point, then tile within the block:
//   index(c, p, n) = c * (P * NP + WINO_CHANNEL_PAD) + ((n / TB) * P + p) * TB + n % TB,
//   TB = min(WINO_BLOCK, NP).
// A transform lane's P values of one channel then lie in one contiguous run (P * TB floats),
// which is what makes its P stores cheap on CPU drivers (one stream instead of P streams a
// whole matrix apart: 2x faster transforms on lavapipe), while a GEMM subgroup still reads the
// TB tiles of one (channel, point) as one contiguous run. NP is a multiple of 8 up to
// WINO_BLOCK and a multiple of WINO_BLOCK above it.
#ifndef LASVK_WINOGRAD_LAYOUT_GLSL
#define LASVK_WINOGRAD_LAYOUT_GLSL

#define WINO_BLOCK 64u

// Floats between one channel's matrix and the next beyond its points * NP: a power-of-two
// channel stride would map a GEMM subgroup's runs of all channels (of one point) onto the same
// few cache sets.
#define WINO_CHANNEL_PAD 16u

// Distance between consecutive channels of the same point and tile.
uint wino_channel_stride(uint points, uint np) { return points * np + WINO_CHANNEL_PAD; }

// Tiles a block holds for a slab of `np` stored tiles.
uint wino_block(uint np) { return min(WINO_BLOCK, np); }

// Index of tile n, point p, channel c in a slab of `np` stored tiles and `points` points.
uint wino_index(uint c, uint p, uint n, uint points, uint np) {
    const uint tb = wino_block(np);
    return c * wino_channel_stride(points, np) + ((n / tb) * points + p) * tb + n % tb;
}

#endif
