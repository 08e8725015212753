// Blend two images; b is read texel for texel when the sizes match (exact, and a NaN spreads to
// no other pixel), else sampled bilinearly by uv so that it may differ in size. Non-finite
// components read as 0.
#include "finite.glsl"
uniform sampler2D tex_a;
uniform sampler2D tex_b;
uniform int mode;      // 0 mix, 1 add, 2 multiply, 3 max
uniform float amount;

vec4 mre_pixel(ivec2 pixel) {
    vec4 a = mre_clean(texelFetch(tex_a, pixel, 0));
    vec4 b = mre_clean(textureSize(tex_b, 0) == mre_size ? texelFetch(tex_b, pixel, 0)
                                                         : textureLod(tex_b, mre_uv(pixel), 0.0));
    if (mode == 1) return a + amount * b;
    if (mode == 2) return a * b;
    if (mode == 3) return max(a, b);
    return mix(a, b, amount);
}
