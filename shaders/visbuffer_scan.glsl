// FillFront's compute raster, stage 2: each large triangle's first tile-stage work group (an
// exclusive prefix sum of the 16 x 16 tiles its pixel box spans) and the tile stage's dispatch.
#include "visbuffer_common.glsl"

layout(local_size_x = 256) in;
layout(std430, binding = MRE_STATE_BINDING) buffer MreState { uint mre_state[]; };
layout(std430, binding = MRE_BIG_BINDING) readonly buffer MreBig { uint mre_big[]; };
layout(std430, binding = MRE_PREFIX_BINDING) writeonly buffer MrePrefix { uint mre_prefix[]; };

uniform uint mre_big_capacity;

shared uint mre_sums[256];

uint mre_tiles_of(uint k) {  // the box: words 12..15 (visbuffer_raster.glsl)
    uint at = k * MRE_BIG_WORDS;
    ivec4 box = ivec4(int(mre_big[at + 12u]), int(mre_big[at + 13u]), int(mre_big[at + 14u]), int(mre_big[at + 15u]));
    if (box.x > box.z || box.y > box.w) return 0u;  // an empty record (an overflow's leftover)
    ivec2 a = box.xy / MRE_RASTER_TILE, b = box.zw / MRE_RASTER_TILE;
    return uint((b.x - a.x + 1) * (b.y - a.y + 1));
}

void main() {
    uint lane = gl_LocalInvocationID.x;
    uint n = min(mre_state[MRE_STATE_BIG], mre_big_capacity);
    uint per = (n + 255u) / 256u;
    uint start = min(lane * per, n), end = min(start + per, n);
    uint sum = 0u;
    for (uint k = start; k < end; k++) sum += mre_tiles_of(k);
    mre_sums[lane] = sum;
    barrier();
    if (lane == 0u) {
        uint run = 0u;
        for (uint i = 0u; i < 256u; i++) {
            uint v = mre_sums[i];
            mre_sums[i] = run;
            run += v;
        }
        mre_state[MRE_STATE_TILES] = run;
        uvec3 args = mre_group_args(run);
        mre_state[MRE_STATE_TILES_ARGS] = args.x;
        mre_state[MRE_STATE_TILES_ARGS + 1u] = args.y;
        mre_state[MRE_STATE_TILES_ARGS + 2u] = args.z;
    }
    barrier();
    uint run = mre_sums[lane];
    for (uint k = start; k < end; k++) {
        mre_prefix[k] = run;
        run += mre_tiles_of(k);
    }
}
