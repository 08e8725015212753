// FillFront's resolve, step 1: which resolve groups each 8 x 8 tile shows (a group: the objects
// one dispatch resolves, counted in its first object's row). Run twice: mre_fill 0 counts the
// tiles of every group, 1 (after visbuffer_objects.glsl placed each group's list) writes the tile
// into its groups' lists. Every group a tile shows is named once, by the first of the tile's
// invocations that sees it.
#include "visbuffer_common.glsl"

layout(local_size_x = MRE_RESOLVE_TILE, local_size_y = MRE_RESOLVE_TILE) in;
layout(std430, binding = MRE_VIS_BINDING) readonly buffer MreVis { uint mre_vis[]; };
layout(std430, binding = MRE_OBJECT_BINDING) buffer MreObjects { uint mre_objects[]; };
layout(std430, binding = MRE_OBJECT_TILE_BINDING) writeonly buffer MreObjectTiles { uint mre_object_tiles[]; };

uniform ivec2 mre_size;
uniform uint mre_object_count;
uniform int mre_fill;

shared uint mre_here[MRE_RESOLVE_TILE * MRE_RESOLVE_TILE];

uint mre_object_of(uint id) {
    uint lo = 0u, hi = mre_object_count;
    while (hi - lo > 1u) {
        uint mid = (lo + hi) / 2u;
        if (mre_objects[mid * MRE_OBJECT_WORDS + MRE_OBJECT_BASE] <= id) lo = mid; else hi = mid;
    }
    return lo;
}

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    uint lane = gl_LocalInvocationIndex;
    uint object = MRE_VIS_EMPTY;
    if (all(lessThan(pixel, mre_size))) {
        uint id = mre_vis[2u * (uint(pixel.y) * uint(mre_size.x) + uint(pixel.x))];
        uint end = mre_objects[mre_object_count * MRE_OBJECT_WORDS + MRE_OBJECT_BASE];
        if (id < end) object = mre_objects[mre_object_of(id) * MRE_OBJECT_WORDS + MRE_OBJECT_GROUP];
    }
    mre_here[lane] = object;
    barrier();
    if (object == MRE_VIS_EMPTY || (lane > 0u && mre_here[lane - 1u] == object)) return;
    for (uint j = 0u; j < lane; j++) {
        if (mre_here[j] == object) return;
    }
    uint at = object * MRE_OBJECT_WORDS;
    if (mre_fill == 0) {
        atomicAdd(mre_objects[at + MRE_OBJECT_COUNT], 1u);
    } else {
        uint slot = atomicAdd(mre_objects[at + MRE_OBJECT_CURSOR], 1u);
        mre_object_tiles[mre_objects[at + MRE_OBJECT_OFFSET] + slot] = gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x;
    }
}
