#version 450
// Sparse structure build, step 3 of a level: every owning candidate becomes row
// prefix[j] + block_sums[j / BLOCK] of its level. It writes the node's coordinates (b, x, y, z),
// stores the row in its hash slot (lookups return rows from now on) and counts the node for
// its sample (per-sample GroupNorm statistics).
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sparse_hash.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;      // candidates
layout(constant_id = 2) const uint BLOCK = 1;  // values per scan block
layout(constant_id = 3) const uint DEPTH = 1;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Flags { uint data[]; } flags;
layout(set = 0, binding = 1) readonly buffer Prefix { uint data[]; } prefix;
layout(set = 0, binding = 2) readonly buffer BlockSums { uint data[]; } block_sums;
layout(set = 0, binding = 3) readonly buffer CandSlot { uint data[]; } cand_slot;
layout(set = 0, binding = 4) readonly buffer Keys { uint data[]; } keys;
layout(set = 0, binding = 5) writeonly buffer Rows { uint data[]; } rows;
layout(set = 0, binding = 6) writeonly buffer Coords { uvec4 data[]; } coords;
layout(set = 0, binding = 7) buffer SampleCount { uint data[]; } sample_count;

void main() {
    GRID_STRIDE_LOOP(j, N, WG) {
        if (flags.data[j] != 0u) {
            const uint row = prefix.data[j] + block_sums.data[j / BLOCK];
            const uint slot = cand_slot.data[j];
            const uvec4 node = unpack_key(keys.data[slot], DEPTH);
            rows.data[slot] = row;
            coords.data[row] = node;
            atomicAdd(sample_count.data[node.x], 1u);
        }
    }
}
