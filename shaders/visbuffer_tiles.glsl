// FillFront's compute raster, stage 3: the large triangles, one 16 x 16 pixel tile of one triangle's
// box per work group. Work group g belongs to the triangle whose tile range (visbuffer_scan.glsl's
// prefix sums) holds g: a screen-filling triangle becomes thousands of work groups over every SM.
#if MRE_VIS_MODE == 0
#extension GL_ARB_gpu_shader_int64 : require
#extension GL_NV_shader_atomic_int64 : require
#endif
#include "visbuffer_raster.glsl"

layout(local_size_x = MRE_RASTER_TILE, local_size_y = MRE_RASTER_TILE) in;
layout(std430, binding = MRE_STATE_BINDING) readonly buffer MreState { uint mre_state[]; };
layout(std430, binding = MRE_PREFIX_BINDING) readonly buffer MrePrefix { uint mre_prefix[]; };

uniform uint mre_big_capacity;

void main() {
    uint group = mre_group_index();
    if (group >= mre_state[MRE_STATE_TILES]) return;
    uint lo = 0u, hi = min(mre_state[MRE_STATE_BIG], mre_big_capacity);
    while (hi - lo > 1u) {  // the last triangle whose first work group is at or before this one
        uint mid = (lo + hi) / 2u;
        if (mre_prefix[mid] <= group) lo = mid; else hi = mid;
    }
    MreTri t = mre_load_big(lo);
    ivec2 first = t.box.xy / MRE_RASTER_TILE;
    int across = t.box.z / MRE_RASTER_TILE - first.x + 1;
    int tile = int(group - mre_prefix[lo]);
    ivec2 pixel = (first + ivec2(tile % across, tile / across)) * MRE_RASTER_TILE + ivec2(gl_LocalInvocationID.xy);
    if (any(lessThan(pixel, t.box.xy)) || any(greaterThan(pixel, t.box.zw))) return;
    mre_raster_pixel(t, pixel);
}
