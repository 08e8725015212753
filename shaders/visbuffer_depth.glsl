// FillFront's compute raster: the depth output. Compute: the visibility buffer's depth into an R32F
// image (1 where nothing is drawn). Draw (a full-screen triangle): that image into the DEPTH32F
// texture FillFront hands out, the same format as the hardware path's depth buffer.
#ifdef MRE_COMPUTE
#include "visbuffer_common.glsl"
layout(local_size_x = 8, local_size_y = 8) in;
layout(std430, binding = MRE_VIS_BINDING) readonly buffer MreVis { uint mre_vis[]; };
layout(r32f, binding = 0) uniform writeonly image2D mre_depth;
uniform ivec2 mre_size;

void main() {
    ivec2 pixel = ivec2(gl_GlobalInvocationID.xy);
    if (any(greaterThanEqual(pixel, mre_size))) return;
    uint i = uint(pixel.y) * uint(mre_size.x) + uint(pixel.x);
    float depth = mre_vis[2u * i] == MRE_VIS_EMPTY ? 1.0 : uintBitsToFloat(mre_vis[2u * i + 1u]);
    imageStore(mre_depth, pixel, vec4(depth));
}
#endif

#ifdef MRE_VERTEX
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
#endif

#ifdef MRE_FRAGMENT
uniform sampler2D depthImage;
void main() { gl_FragDepth = texelFetch(depthImage, ivec2(gl_FragCoord.xy), 0).r; }
#endif
