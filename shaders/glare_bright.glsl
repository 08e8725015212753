// Glare, first pass: the bright part of the HDR image, reduced by FACTOR (2 or 4) in each
// direction with a tent filter of half-width FACTOR (weights (1 - |d| / FACTOR) / FACTOR
// along each axis: [1 3 3 1] / 8 for 2, [1 3 5 7 7 5 3 1] / 32 for 4), edges replicated.
// Every texel is read on its own (texelFetch) and sanitised before it is weighted, so a NaN
// or infinite pixel adds nothing instead of spreading.
#include "luminance_common.glsl"
uniform sampler2D src;
uniform float threshold;   // brightness (max channel) where the glare starts
uniform float knee;        // half-width of the soft knee around the threshold (absolute)
uniform float ceiling;     // brightest value (max channel) let through: bounds fireflies

// The part of colour c above the threshold, with a quadratic knee from threshold - knee to
// threshold + knee; hue is kept (the colour is scaled, not clipped per channel). The result
// lies in [0, c] and its max channel in [0, ceiling].
vec3 glare_bright(vec3 c) {
    if (!mre_finite(c)) return vec3(0.0);
    c = max(c, vec3(0.0));
    float b = max(c.r, max(c.g, c.b));
    if (b > ceiling) {
        c *= ceiling / b;
        b = ceiling;
    }
    float soft = clamp(b - threshold + knee, 0.0, 2.0 * knee);
    soft = knee > 0.0 ? soft * soft / (4.0 * knee) : 0.0;
    float above = max(soft, b - threshold);
    return b > 0.0 ? c * (above / b) : vec3(0.0);
}

vec4 mre_pixel(ivec2 pixel) {
    ivec2 last = textureSize(src, 0) - 1;
    ivec2 first = pixel * FACTOR - FACTOR / 2;
    vec3 sum = vec3(0.0);
    for (int j = 0; j < 2 * FACTOR; ++j) {
        float wy = float(FACTOR) - abs(float(j) + 0.5 - float(FACTOR));
        for (int i = 0; i < 2 * FACTOR; ++i) {
            float wx = float(FACTOR) - abs(float(i) + 0.5 - float(FACTOR));
            vec3 c = texelFetch(src, clamp(first + ivec2(i, j), ivec2(0), last), 0).rgb;
            sum += (wx * wy) * glare_bright(c);
        }
    }
    return vec4(sum / float(FACTOR * FACTOR * FACTOR * FACTOR), 1.0);
}
