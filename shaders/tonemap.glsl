// ToneMap: exposure -> tone curve -> sRGB encode -> colour correction -> vignette, one pass.
// Output: display-encoded colour in [0, 1], alpha = the input's coverage, clamped to [0, 1].
#include "display_luma.glsl"
#include "tonemap_curves.glsl"
#include "tonemap_grade.glsl"

uniform sampler2D src;
uniform float exposureScale;  // key * 2^ev with auto exposure, else 2^ev
#if TONEMAP_LUMINANCE_TEXTURE
uniform sampler2D luminanceTexture;  // 1x1, adapted luminance in .r
uniform float key;
#else
uniform float luminance;      // adapted luminance, sanitised on the CPU (1 without auto exposure)
#endif

// Scene values above this are far into every curve's shoulder; it keeps x^2 finite in float32.
const float SCENE_MAX = 1e9;

// NaN -> key (exposure 2^ev, no information), otherwise clamped to a usable range.
float adapted_luminance() {
#if TONEMAP_LUMINANCE_TEXTURE
    float l = texelFetch(luminanceTexture, ivec2(0), 0).r;
    return isnan(l) ? key : clamp(l, 1e-10, 1e10);
#else
    return luminance;
#endif
}

// c in [0, 1]; 1.055 p - 0.055 written so that white encodes to exactly 1 in float32
vec3 srgb_encode(vec3 c) {
    vec3 p = pow(max(c, vec3(0.0031308)), vec3(1.0 / 2.4));
    vec3 curve = p + 0.055 * (p - 1.0);
    return mix(curve, 12.92 * c, lessThanEqual(c, vec3(0.0031308)));
}

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = texelFetch(src, pixel, 0);
    vec3 hdr = c.rgb;
    hdr = mix(hdr, vec3(0.0), isnan(hdr));  // NaN -> black; +Inf saturates below
    float exposure = exposureScale / adapted_luminance();
    vec3 scene = min(max(hdr * exposure, 0.0), SCENE_MAX);
    vec3 encoded = srgb_encode(mre_display_clamp(tone_curve(scene)));
    encoded = color_correct(encoded);
#if TONEMAP_VIGNETTE
    encoded = vignette(encoded, mre_uv(pixel));
#endif
    return vec4(encoded, mre_display_clamp(c.a));
}
