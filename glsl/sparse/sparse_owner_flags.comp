#version 450
// Sparse structure build, step 2 of a level: flag[j] = 1 where candidate j owns its hash slot
// (the first occurrence of its node), else 0. The flags are then prefix-summed into rows.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint N = 1;   // candidates
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer CandSlot { uint data[]; } cand_slot;
layout(set = 0, binding = 1) readonly buffer Owner { uint data[]; } owner;
layout(set = 0, binding = 2) writeonly buffer Flags { uint data[]; } flags;

void main() {
    GRID_STRIDE_LOOP(j, N, WG) {
        const uint slot = cand_slot.data[j];
        flags.data[j] = slot != 0xFFFFFFFFu && owner.data[slot] == j ? 1u : 0u;
    }
}
