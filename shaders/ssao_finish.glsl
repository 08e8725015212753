// AO at full resolution without the blur: the nearest AO pixel, intensity and power applied.
#include "ssao_common.glsl"
uniform sampler2D ao;

vec4 mre_pixel(ivec2 pixel) {
    vec4 P = texelFetch(positions, pixel, 0);
    vec4 Nn = texelFetch(normals, pixel, 0);
    if (!ssao_active(P, Nn)) return vec4(1.0);
    return vec4(ssao_shape(texelFetch(ao, ssao_raw_texel(min(pixel / scale, ssao_ao_size() - 1)), 0).r));
}
