// Glare, one level up: this level mixed with the wider result below it,
// (1 - radius) * fine + radius * coarse, the coarse level magnified by 2 through a 3x3 tent
// ([1 2 1] / 4 along each axis, in coarse texels) of bilinear taps, edges replicated.
uniform sampler2D fine;
uniform sampler2D coarse;
uniform float radius;

vec4 mre_pixel(ivec2 pixel) {
    vec2 texel = 1.0 / vec2(textureSize(coarse, 0));
    vec2 centre = (vec2(pixel) + 0.5) * 0.5;   // in coarse texels
    vec3 sum = vec3(0.0);
    for (int j = -1; j <= 1; ++j) {
        for (int i = -1; i <= 1; ++i) {
            float w = float((2 - abs(i)) * (2 - abs(j)));
            sum += w * textureLod(coarse, (centre + vec2(i, j)) * texel, 0.0).rgb;
        }
    }
    vec3 here = texelFetch(fine, pixel, 0).rgb;
    return vec4(mix(here, sum / 16.0, radius), 1.0);
}
