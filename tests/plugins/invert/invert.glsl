#include "invert_common.glsl"
uniform sampler2D src;

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = texelFetch(src, pixel, 0);
    return vec4(invert_rgb(c.rgb), c.a);
}
