// DoF composite at full resolution: the sharp pixel, blended into the upsampled background
// layer by its own CoC, under the upsampled near field. The background layer is upsampled
// depth-aware (its taps weighted by how close their CoC is to this pixel's), the near field
// bilinearly. A pixel whose CoC is under half a pixel with no near field over it is returned
// as it came.
#include "dof_common.glsl"
uniform sampler2D colors;
uniform sampler2D positions;
uniform sampler2D background;   // rgb, a = CoC (setup pixels)
uniform sampler2D nearField;    // premultiplied rgb, alpha = coverage (linear filtering)
uniform int scale;

vec3 dof_background(vec2 g, float coc) {
    ivec2 last = textureSize(background, 0) - 1;
    vec2 base = floor(g - 0.5);
    vec2 f = g - 0.5 - base;
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    for (int j = 0; j < 2; ++j)
        for (int i = 0; i < 2; ++i) {
            vec4 b = texelFetch(background, clamp(ivec2(base) + ivec2(i, j), ivec2(0), last), 0);
            float bilinear = (i == 1 ? f.x : 1.0 - f.x) * (j == 1 ? f.y : 1.0 - f.y);
            float d = (b.a * float(scale) - coc) / (1.0 + 0.25 * abs(coc));
            float w = (bilinear + 1e-4) / (1.0 + d * d);
            sum += w * b.rgb;
            weight += w;
        }
    return sum / weight;
}

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = mre_clean(texelFetch(colors, pixel, 0));
    float coc = dof_coc(texelFetch(positions, pixel, 0));
    vec2 g = (vec2(pixel) + 0.5) / float(scale);   // position in setup pixels
    vec4 near = textureLod(nearField, g / vec2(textureSize(nearField, 0)), 0.0);
    float t = coc < -float(scale) ? 1.0 : clamp((abs(coc) - 0.5) / float(scale), 0.0, 1.0);
    vec3 bg = c.rgb;
    if (t > 0.0) bg = mix(c.rgb, dof_background(g, coc), t);
    if (!(near.a > 0.0)) return vec4(bg, c.a);
    return vec4(bg * (1.0 - near.a) + near.rgb, c.a);
}
