// DoF setup: colour and CoC at the gather resolution (1/scale). Each texel keeps the CoC of
// its nearest source pixel and averages the colours of the source pixels in the same layer,
// so that a sharp foreground edge does not smear into the background's blur.
#include "dof_common.glsl"
uniform sampler2D colors;
uniform sampler2D positions;
uniform int scale;

vec4 mre_pixel(ivec2 pixel) {
    ivec2 last = textureSize(colors, 0) - 1;
    float nearest = DOF_FAR * 2.0;
    float coc = 0.0;
    for (int j = 0; j < scale; ++j)
        for (int i = 0; i < scale; ++i) {
            float z = dof_depth(texelFetch(positions, min(pixel * scale + ivec2(i, j), last), 0));
            if (z < nearest) { nearest = z; coc = dof_coc_of_depth(z); }
        }
    vec3 sum = vec3(0.0);
    float weight = 0.0;
    for (int j = 0; j < scale; ++j)
        for (int i = 0; i < scale; ++i) {
            ivec2 src = min(pixel * scale + ivec2(i, j), last);
            float c = dof_coc(texelFetch(positions, src, 0));
            float w = abs(c - coc) < 1.0 + 0.1 * abs(coc) ? 1.0 : 0.0;   // the same layer
            sum += w * dof_sanitize(texelFetch(colors, src, 0).rgb);
            weight += w;
        }
    return vec4(sum / max(weight, 1.0), coc / float(scale));
}
