// Open-addressing hash tables of the sparse structure (one per depth): packed node keys in
// `keys` (EMPTY_KEY marks a free slot), linear probing from a multiplicative hash. A table
// has 2^HASH_BITS slots, at least twice the level's capacity, so probes stay short.
#ifndef LASVK_SPARSE_HASH_GLSL
#define LASVK_SPARSE_HASH_GLSL

const uint EMPTY_KEY = 0xFFFFFFFFu;
const int NO_NODE = -1;

// Key of node (b, x, y, z) at depth d: b | x | y | z with d bits per axis (z lowest). The host
// checks that (B << 3d) fits below EMPTY_KEY.
uint pack_key(uint b, uvec3 c, uint d) {
    return (((b << d | c.x) << d | c.y) << d) | c.z;
}

uvec4 unpack_key(uint key, uint d) {
    const uint m = (1u << d) - 1u;
    return uvec4(key >> (3u * d), (key >> (2u * d)) & m, (key >> d) & m, key & m);
}

uint first_slot(uint key, uint bits) {
    // Knuth's multiplicative hash keeps the high bits, which mix all key bits.
    return bits == 0u ? 0u : (key * 2654435761u) >> (32u - bits);
}

// Slot of `key` in table KEYS (a buffer block name), or NO_NODE; VALS holds the rows.
#define HASH_LOOKUP(result, KEYS, VALS, key, bits) { \
    const uint hl_mask = (1u << (bits)) - 1u; \
    uint hl_slot = first_slot((key), (bits)); \
    (result) = NO_NODE; \
    for (uint hl_probe = 0u; hl_probe <= hl_mask; ++hl_probe) { \
        const uint hl_k = KEYS.data[hl_slot]; \
        if (hl_k == (key)) { (result) = int(VALS.data[hl_slot]); break; } \
        if (hl_k == EMPTY_KEY) break; \
        hl_slot = (hl_slot + 1u) & hl_mask; \
    } }

#endif
