// Glare, one level down: half the size (rounded up), the [1 3 3 1] / 8 tent along each axis
// as four bilinear taps at +-0.75 texels around the output texel's centre, edges replicated.
uniform sampler2D src;

vec4 mre_pixel(ivec2 pixel) {
    vec2 texel = 1.0 / vec2(textureSize(src, 0));
    vec2 centre = (vec2(pixel) + 0.5) * 2.0;   // in source texels
    vec3 sum = textureLod(src, (centre + vec2(-0.75, -0.75)) * texel, 0.0).rgb
             + textureLod(src, (centre + vec2(0.75, -0.75)) * texel, 0.0).rgb
             + textureLod(src, (centre + vec2(-0.75, 0.75)) * texel, 0.0).rgb
             + textureLod(src, (centre + vec2(0.75, 0.75)) * texel, 0.0).rgb;
    return vec4(0.25 * sum, 1.0);
}
