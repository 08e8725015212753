// Colour correction and vignette on display-encoded colour in [0, 1] (as an image
// editor's adjustments work on the encoded picture). Each step clamps to [0, 1].
// Colour correction runs as three steps, each compiled in only when its pins are not neutral.
#if TONEMAP_HSV
uniform float hueShift;     // in turns (degrees / 360)
uniform float saturation;   // multiplies HSV saturation
uniform float value;        // multiplies HSV value

vec3 rgb_to_hsv(vec3 c) {
    float hi = max(c.r, max(c.g, c.b));
    float lo = min(c.r, min(c.g, c.b));
    float delta = hi - lo;
    float hue = 0.0;
    if (delta > 0.0) {
        if (hi == c.r) hue = (c.g - c.b) / delta;
        else if (hi == c.g) hue = 2.0 + (c.b - c.r) / delta;
        else hue = 4.0 + (c.r - c.g) / delta;
        hue = fract(hue / 6.0);
    }
    return vec3(hue, hi > 0.0 ? delta / hi : 0.0, hi);
}

vec3 hsv_to_rgb(vec3 hsv) {
    // each channel is a trapezoid in hue: 1 within 60 degrees of its primary, 0 beyond 120
    vec3 shape = clamp(abs(fract(hsv.x + vec3(0.0, 2.0 / 3.0, 1.0 / 3.0)) * 6.0 - 3.0) - 1.0, 0.0, 1.0);
    return hsv.z * mix(vec3(1.0), shape, hsv.y);
}

vec3 adjust_hsv(vec3 c) {
    vec3 hsv = rgb_to_hsv(c);
    hsv.x = fract(hsv.x + hueShift);
    hsv.y = clamp(hsv.y * saturation, 0.0, 1.0);
    hsv.z *= value;
    return clamp(hsv_to_rgb(hsv), 0.0, 1.0);
}
#endif

#if TONEMAP_CONTRAST
uniform float contrast;     // around 0.5

vec3 adjust_contrast(vec3 c) { return clamp((c - 0.5) * contrast + 0.5, 0.0, 1.0); }
#endif

#if TONEMAP_LEVELS
uniform vec3 levelsInBlack;
uniform vec3 levelsInRange;   // max(in white - in black, 1e-5)
uniform vec3 levelsInvGamma;  // 1 / gamma
uniform vec3 levelsOutBlack;
uniform vec3 levelsOutWhite;

vec3 adjust_levels(vec3 c) {
    vec3 x = clamp((c - levelsInBlack) / levelsInRange, 0.0, 1.0);
    x = vec3(x.r > 0.0 ? pow(x.r, levelsInvGamma.r) : 0.0,
             x.g > 0.0 ? pow(x.g, levelsInvGamma.g) : 0.0,
             x.b > 0.0 ? pow(x.b, levelsInvGamma.b) : 0.0);
    return clamp(mix(levelsOutBlack, levelsOutWhite, x), 0.0, 1.0);
}
#endif

vec3 color_correct(vec3 c) {
#if TONEMAP_HSV
    c = adjust_hsv(c);
#endif
#if TONEMAP_CONTRAST
    c = adjust_contrast(c);
#endif
#if TONEMAP_LEVELS
    c = adjust_levels(c);
#endif
    return c;
}

#if TONEMAP_VIGNETTE
uniform float vignetteAmount;
uniform float vignetteRadius;    // where the darkening starts, 1 = the corners
uniform float vignetteSoftness;  // width of the ramp to full strength (>= 1e-6)
uniform float vignetteStretch;   // horizontal scale: 1 = an ellipse fitting the frame, aspect = a circle
uniform vec3 vignetteColor;      // display-encoded

vec3 vignette(vec3 c, vec2 uv) {
    vec2 q = (uv - 0.5) * 2.0 * vec2(vignetteStretch, 1.0);
    float d = length(q) / length(vec2(vignetteStretch, 1.0));  // 1 at the corners
    float t = clamp((d - vignetteRadius) / vignetteSoftness, 0.0, 1.0);
    return mix(c, vignetteColor, vignetteAmount * t * t * (3.0 - 2.0 * t));
}
#endif
