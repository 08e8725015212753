// FillFront's resolve, step 2: each object's place in the tile list and its resolve dispatch.
#include "visbuffer_common.glsl"

layout(local_size_x = 1) in;
layout(std430, binding = MRE_OBJECT_BINDING) buffer MreObjects { uint mre_objects[]; };

uniform uint mre_object_count;

void main() {
    uint run = 0u;
    for (uint o = 0u; o < mre_object_count; o++) {
        uint at = o * MRE_OBJECT_WORDS;
        uint count = mre_objects[at + MRE_OBJECT_COUNT];
        mre_objects[at + MRE_OBJECT_OFFSET] = run;
        mre_objects[at + MRE_OBJECT_CURSOR] = 0u;
        uvec3 args = mre_group_args(count);
        mre_objects[at + MRE_OBJECT_ARGS] = args.x;
        mre_objects[at + MRE_OBJECT_ARGS + 1u] = args.y;
        mre_objects[at + MRE_OBJECT_ARGS + 2u] = args.z;
        run += count;
    }
}
