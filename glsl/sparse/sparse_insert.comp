#version 450
// Sparse structure build, step 1 of a level: inserts every candidate node into the level's
// hash table and records, per slot, the smallest candidate index that maps to it (its owner).
// Candidates come from the occupied coarse cells (b, x, y, z) at depth D - 1:
// - LEAVES: candidate j is child t = j % 8 of cell j / 8, f = 2 * cell + (t >> 2, t >> 1 & 1,
//   t & 1) (x is the high bit of the child slot, as in ocnn), dropped when a coordinate lies in
//   the clip margin: ocnn's Points.clip keeps only points strictly inside (-0.99, 0.99), i.e.
//   fine indices in [CLIP_LO, CLIP_HI] (the host computes the bounds in f64);
// - otherwise: candidate j is cell j shifted right by SHIFT (the ancestor at this depth).
// The owner decides the row order: rows follow the order of first occurrence, so the build is
// deterministic whatever order the atomics run in.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sparse_hash.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint NCELLS = 1;
layout(constant_id = 2) const bool LEAVES = false;
layout(constant_id = 3) const uint SHIFT = 0;
layout(constant_id = 4) const uint DEPTH = 1;     // depth of this level
layout(constant_id = 5) const uint HASH_BITS = 1;
layout(constant_id = 6) const uint CLIP_LO = 0;
layout(constant_id = 7) const uint CLIP_HI = 0;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Cells { uvec4 data[]; } cells;
layout(set = 0, binding = 1) buffer Keys { uint data[]; } keys;
layout(set = 0, binding = 2) buffer Owner { uint data[]; } owner;
layout(set = 0, binding = 3) writeonly buffer CandSlot { uint data[]; } cand_slot;

const uint CANDIDATES = LEAVES ? NCELLS * 8u : NCELLS;

void main() {
    GRID_STRIDE_LOOP(j, CANDIDATES, WG) {
        const uvec4 cell = cells.data[LEAVES ? j / 8u : j];
        uvec3 c;
        bool keep = true;
        if (LEAVES) {
            const uint t = j % 8u;
            c = 2u * cell.yzw + uvec3(t >> 2, (t >> 1) & 1u, t & 1u);
            keep = all(greaterThanEqual(c, uvec3(CLIP_LO))) && all(lessThanEqual(c, uvec3(CLIP_HI)));
        } else {
            c = cell.yzw >> SHIFT;
        }
        uint result = EMPTY_KEY;
        if (keep) {
            const uint key = pack_key(cell.x, c, DEPTH);
            const uint mask = (1u << HASH_BITS) - 1u;
            uint slot = first_slot(key, HASH_BITS);
            for (uint probe = 0u; probe <= mask; ++probe) {
                const uint prev = atomicCompSwap(keys.data[slot], EMPTY_KEY, key);
                if (prev == EMPTY_KEY || prev == key) {
                    atomicMin(owner.data[slot], j);
                    result = slot;
                    break;
                }
                slot = (slot + 1u) & mask;
            }
        }
        cand_slot.data[j] = result;
    }
}
