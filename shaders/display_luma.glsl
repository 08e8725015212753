// Luma of display-referred (sRGB-encoded) colour: Rec. 709 weights on the encoded
// values (Y', not luminance). ToneMap writes it to alpha; FXAA computes it the same way
// when its input carries no luma.
#include "finite.glsl"

const vec3 MRE_LUMA_WEIGHTS = vec3(0.2126, 0.7152, 0.0722);

float mre_display_luma(vec3 encoded) { return dot(encoded, MRE_LUMA_WEIGHTS); }

// Display values are in [0, 1]: NaN becomes 0, +-Inf and overshoots clamp.
float mre_display_clamp(float x) { return mre_is_nan(x) ? 0.0 : clamp(x, 0.0, 1.0); }
vec3 mre_display_clamp(vec3 c) {
    return vec3(mre_display_clamp(c.r), mre_display_clamp(c.g), mre_display_clamp(c.b));
}
