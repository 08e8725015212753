// Tone curves: scene-referred linear colour (>= 0, finite) -> display-referred linear
// colour (clamped to [0, 1] by the caller). Each reads only its own uniforms, declared
// with it, so a pass compiles exactly one curve (TONEMAP_CURVE).
#define CURVE_HABLE 0
#define CURVE_REINHARD 1
#define CURVE_ACES 2
#define CURVE_NEUTRAL 3
#define CURVE_NONE 4

#if TONEMAP_CURVE == CURVE_HABLE
// Uncharted 2 (John Hable): the rational filmic curve f(x) = (x(Ax+CB)+DE) / (x(Ax+B)+DF) - E/F,
// applied as f(bias * x) / f(white). Written over one denominator, f(x) = x (p x + q) /
// (F (x (A x + B) + D F)) with p = A (F - E), q = B (C F - E): exactly 0 at black and no
// cancellation near it; the constant F cancels in the normalisation.
uniform vec2 hableNumerator;    // p, q (from the CPU, in float64)
uniform vec3 hableDenominator;  // A, B, D F
uniform float hableBias;        // exposure bias
uniform float hableScale;       // 1 / (the same at white)

vec3 tone_curve(vec3 scene) {
    vec3 x = hableBias * scene;
    vec3 num = x * (hableNumerator.x * x + hableNumerator.y);
    vec3 den = x * (hableDenominator.x * x + hableDenominator.y) + hableDenominator.z;
    return num / den * hableScale;
}

#elif TONEMAP_CURVE == CURVE_REINHARD
// Extended Reinhard per channel: x (1 + x / white^2) / (1 + x); white maps to 1.
uniform float reinhardWhite2;  // white^2

vec3 tone_curve(vec3 x) { return x * (1.0 + x / reinhardWhite2) / (1.0 + x); }

#elif TONEMAP_CURVE == CURVE_ACES
// Stephen Hill's fit of the ACES RRT + sRGB ODT: to the fit's working space, a rational
// per-channel curve, back to linear sRGB. GLSL matrices are column-major, so the rows of
// the published matrices are transposed here.
const mat3 ACES_IN = mat3(0.59719, 0.07600, 0.02840,
                          0.35458, 0.90834, 0.13383,
                          0.04823, 0.01566, 0.83777);
const mat3 ACES_OUT = mat3(1.60475, -0.10208, -0.00327,
                           -0.53108, 1.10813, -0.07276,
                           -0.07367, -0.00605, 1.07602);

vec3 tone_curve(vec3 x) {
    vec3 v = ACES_IN * x;
    vec3 fitted = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081);
    return ACES_OUT * fitted;
}

#elif TONEMAP_CURVE == CURVE_NEUTRAL
// Khronos PBR Neutral: identity below the compression start (after a small toe offset),
// a hyperbolic shoulder above it that desaturates towards white.
vec3 tone_curve(vec3 color) {
    const float startCompression = 0.8 - 0.04;
    const float desaturation = 0.15;
    float lowest = min(color.r, min(color.g, color.b));
    float offset = lowest < 0.08 ? lowest - 6.25 * lowest * lowest : 0.04;
    color -= offset;
    float peak = max(color.r, max(color.g, color.b));
    if (peak < startCompression) return color;
    float d = 1.0 - startCompression;
    float newPeak = 1.0 - d * d / (peak + d - startCompression);
    color *= newPeak / peak;
    float g = 1.0 - 1.0 / (desaturation * (peak - newPeak) + 1.0);
    return mix(color, vec3(newPeak), g);
}

#else
vec3 tone_curve(vec3 x) { return x; }  // none: clamped by the caller
#endif
