// FillFront's compute raster, stage 0: an empty visibility buffer (no id, depth 1), counters at 0.
#include "visbuffer_common.glsl"

layout(local_size_x = 256) in;
layout(std430, binding = MRE_VIS_BINDING) writeonly buffer MreVis { uint mre_vis[]; };
layout(std430, binding = MRE_STATE_BINDING) writeonly buffer MreState { uint mre_state[]; };
layout(std430, binding = MRE_OVERFLOW_BINDING) writeonly buffer MreOverflow { uint mre_overflow[]; };

uniform uint mre_pixels;
uniform uint mre_overflow_words;
uniform uint mre_empty_id;  // MRE_VIS_EMPTY, or 0 for coverage counts

void main() {
    uint i = mre_group_index() * 256u + gl_LocalInvocationID.x;
    if (i < mre_pixels) {
        mre_vis[2u * i] = mre_empty_id;
        mre_vis[2u * i + 1u] = floatBitsToUint(1.0);
    }
    if (i < mre_overflow_words) mre_overflow[i] = 0u;
    if (i < 16u) mre_state[i] = 0u;
}
