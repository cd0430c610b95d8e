#version 450
// Kernel maps of the sparse structure: for every node i of the target level (count read from
// the GPU, dispatch sized by capacity) and tap k = 9(dx+1) + 3(dy+1) + (dz+1), the row of the
// node read by that tap, or -1 (outside the grid, other sample, or no node):
// - MODE 0, stride-1 conv at depth d: node c + (dx, dy, dz) at depth d (table A);
// - MODE 1, stride-2 conv d+1 -> d: node 2c + (dx, dy, dz) at depth d + 1 (table A), the
//   window ocnn centres on the first child (torch stride 2, padding 1);
// - MODE 2, nearest upsample d-1 -> d fused into the following stride-1 conv: if node
//   c + (dx, dy, dz) exists at depth d (table A), the row of its parent at depth d - 1
//   (table B), else -1;
// - MODE 3, parent index (one tap): row of c >> 1 at depth d - 1 (table B).
// The number of valid entries is added to valid[VALID_INDEX] (one atomic per workgroup): the
// FLOPs a convolution over the map really needs, for reports.
#extension GL_GOOGLE_include_directive : require
#include "common.glsl"
#include "sparse_hash.glsl"

layout(constant_id = 0) const uint WG = 64;
layout(constant_id = 1) const uint MODE = 0;
layout(constant_id = 2) const uint CAPACITY = 1;  // rows of the target level, at most
layout(constant_id = 3) const uint COUNT_INDEX = 0;
layout(constant_id = 4) const uint DEPTH_A = 1;
layout(constant_id = 5) const uint BITS_A = 1;
layout(constant_id = 6) const uint DEPTH_B = 1;
layout(constant_id = 7) const uint BITS_B = 1;
layout(constant_id = 8) const uint VALID_INDEX = 0;
layout(local_size_x_id = 0) in;

layout(set = 0, binding = 0) readonly buffer Coords { uvec4 data[]; } coords;
layout(set = 0, binding = 1) readonly buffer Counts { uint data[]; } counts;
layout(set = 0, binding = 2) readonly buffer KeysA { uint data[]; } keys_a;
layout(set = 0, binding = 3) readonly buffer RowsA { uint data[]; } rows_a;
layout(set = 0, binding = 4) readonly buffer KeysB { uint data[]; } keys_b;
layout(set = 0, binding = 5) readonly buffer RowsB { uint data[]; } rows_b;
layout(set = 0, binding = 6) writeonly buffer Map { int data[]; } map;
layout(set = 0, binding = 7) buffer Valid { uint data[]; } valid;

shared uint group_valid;

const uint TAPS = MODE == 3u ? 1u : 27u;

void main() {
    if (gl_LocalInvocationID.x == 0u) {
        group_valid = 0u;
    }
    barrier();
    uint found = 0u;
    const uint n = min(counts.data[COUNT_INDEX], CAPACITY);
    GRID_STRIDE_LOOP(i, n * TAPS, WG) {
        const uint node = i / TAPS, k = i % TAPS;
        const uvec4 c = coords.data[node];
        int result = NO_NODE;
        if (MODE == 3u) {
            const uint key = pack_key(c.x, c.yzw >> 1, DEPTH_B);
            HASH_LOOKUP(result, keys_b, rows_b, key, BITS_B)
        } else {
            const ivec3 offset = ivec3(int(k / 9u), int(k / 3u % 3u), int(k % 3u)) - 1;
            const ivec3 p = (MODE == 1u ? 2 * ivec3(c.yzw) : ivec3(c.yzw)) + offset;
            const int extent = 1 << DEPTH_A;
            if (all(greaterThanEqual(p, ivec3(0))) && all(lessThan(p, ivec3(extent)))) {
                const uint key = pack_key(c.x, uvec3(p), DEPTH_A);
                HASH_LOOKUP(result, keys_a, rows_a, key, BITS_A)
                if (MODE == 2u && result != NO_NODE) {
                    const uint parent = pack_key(c.x, uvec3(p) >> 1, DEPTH_B);
                    HASH_LOOKUP(result, keys_b, rows_b, parent, BITS_B)
                }
            }
        }
        map.data[i] = result;
        found += result != NO_NODE ? 1u : 0u;
    }
    atomicAdd(group_valid, found);
    barrier();
    if (gl_LocalInvocationID.x == 0u) {
        atomicAdd(valid.data[VALID_INDEX], group_valid);
    }
}
