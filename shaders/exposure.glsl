// Exposure: colour times 2^stops, alpha kept.
#include "finite.glsl"
uniform sampler2D src;
uniform float stops;

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = mre_clean(texelFetch(src, pixel, 0));
    return vec4(c.rgb * exp2(stops), c.a);
}
