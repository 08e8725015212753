// Glare, last pass: the input plus the bloom (and the streaks), each magnified from its
// level by one bilinear tap. GLARE_OUTPUT: a second output holds the added light alone.
#include "finite.glsl"
uniform sampler2D src;
uniform sampler2D bloom;
uniform sampler2D streaks;
uniform vec3 bloomGain;     // intensity * tint
uniform vec3 streakGain;    // streak intensity * tint
uniform float bloomScale;   // input pixels per bloom texel
uniform float streakScale;  // input pixels per streak texel

vec3 glare_light(ivec2 pixel) {
    vec2 centre = vec2(pixel) + 0.5;
    vec3 light = bloomGain * textureLod(bloom, centre / (bloomScale * vec2(textureSize(bloom, 0))), 0.0).rgb;
#if HAS_STREAKS
    light += streakGain * textureLod(streaks, centre / (streakScale * vec2(textureSize(streaks, 0))), 0.0).rgb;
#endif
    return light;
}

#if GLARE_OUTPUT
void mre_pixel(ivec2 pixel, out vec4 result, out vec4 glare) {
    vec3 light = glare_light(pixel);
    vec4 c = mre_clean(texelFetch(src, pixel, 0));
    result = vec4(c.rgb + light, c.a);
    glare = vec4(light, 1.0);
}
#else
vec4 mre_pixel(ivec2 pixel) {
    vec4 c = mre_clean(texelFetch(src, pixel, 0));
    return vec4(c.rgb + glare_light(pixel), c.a);
}
#endif
