// Fog: exponential fog by the distance to the viewer, read from the view-space position
// buffer. One read of colour and position, one write. FOG_TECHNIQUE: 0 exp, 1 exp_height,
// 2 exp_sun (a define: each technique compiles to its own small program).
uniform sampler2D colors;      // FillFront colour (linear HDR)
uniform sampler2D positions;   // FillFront position: view-space xyz, w = 1 on geometry
uniform mat4 tP;               // the camera's projection: rays through background pixels
uniform float density;         // extinction per unit length (exp_height: at heightBase)
uniform vec3 fogColor;
uniform float start;           // fog-free distance in front of the camera
uniform float maxOpacity;
uniform int fogBackground;
uniform vec3 upView;           // world +y in view space
uniform float eyeHeight;       // camera height above the fog's base level
uniform float falloff;         // exp_height: density ~ exp(-falloff * height)
uniform vec3 sunView;          // exp_sun: unit direction towards the sun, view space
uniform vec3 sunColor;         // exp_sun: colour x strength
uniform float sunPower;

#include "finite.glsl"

const float FOG_INF = 1e38;    // stands for an infinite distance / optical depth

// (1 - exp(-x)) / x for x >= 0, without the 0/0 at x = 0 or the cancellation near it
float fog_one_minus_exp_over_x(float x) {
    if (x < 0.1) return 1.0 - x * (0.5 - x * (1.0 / 6.0 - x * (1.0 / 24.0 - x / 120.0)));
    return (1.0 - exp(-x)) / x;
}

// 1 - exp(-tau), accurate for tiny tau and exactly 1 for huge or infinite tau
float fog_opacity(float tau) {
    if (tau > 88.0) return 1.0;
    return tau * fog_one_minus_exp_over_x(tau);
}

// the view-space unit ray through a pixel centre (for the background, which has no position)
vec3 fog_ray(ivec2 pixel) {
    vec2 ndc = mre_uv(pixel) * 2.0 - 1.0;
    return normalize(vec3((ndc.x + tP[2][0]) / tP[0][0], (ndc.y + tP[2][1]) / tP[1][1], -1.0));
}

// Optical depth along the ray from `start` to `dist` (dist >= FOG_INF: to infinity).
float fog_optical_depth(vec3 dir, float dist) {
    bool infinite = dist >= FOG_INF;
    float len = infinite ? FOG_INF : max(dist - start, 0.0);
#if FOG_TECHNIQUE == 1
    // density * exp(-k h(t)) with h linear along the ray, integrated in closed form:
    // L * exp(-k h_low) * (1 - exp(-k dh)) / (k dh), from the lower (denser) end, so that only
    // decaying exponentials appear; dh = 0 (a level ray) is the limit, not 0/0
    float vy = dot(upView, dir);
    float hStart = eyeHeight + start * vy;
    float k = falloff;
    if (infinite) {
        if (k * vy <= 0.0) return FOG_INF;             // level or downwards: no end to the fog
        return density * exp(min(-k * hStart, 80.0)) / (k * vy);
    }
    if (len <= 0.0) return 0.0;
    float hLow = min(hStart, hStart + vy * len);
    return density * len * exp(min(-k * hLow, 80.0)) * fog_one_minus_exp_over_x(k * abs(vy) * len);
#else
    return infinite ? FOG_INF : density * len;
#endif
}

vec3 fog_colour(vec3 dir) {
#if FOG_TECHNIQUE == 2
    float towards = dot(dir, sunView);
    return fogColor + sunColor * (towards > 0.0 ? pow(towards, sunPower) : 0.0);
#else
    return fogColor;
#endif
}

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = mre_clean(texelFetch(colors, pixel, 0));  // non-finite components read as 0
    vec4 P = texelFetch(positions, pixel, 0);
    bool background = mre_is_nan(P.w) || P.w <= 0.0;
    float dist = background ? FOG_INF : length(P.xyz);
    // NaN / Inf positions, and the background unless fogged: untouched
    bool skip = background ? fogBackground == 0 : (!mre_finite(dist) || dist >= FOG_INF);
    float opacity = 0.0;
    vec3 dir = vec3(0.0, 0.0, -1.0);
    if (!skip) {
        dir = background ? fog_ray(pixel) : P.xyz / max(dist, 1e-30);
        opacity = min(fog_opacity(fog_optical_depth(dir, dist)), maxOpacity);
    }
    // fog laid over the pixel: colour as mixed, coverage as "over" composites it (a fogged
    // transparent background becomes as opaque as its fog); no fog: the input, bit for bit
    // (chosen by its bits, so that no arithmetic touches it)
    uvec4 fogged = floatBitsToUint(vec4(mix(c.rgb, fog_colour(dir), opacity), mix(c.a, 1.0, opacity)));
    return uintBitsToFloat(opacity > 0.0 ? fogged : floatBitsToUint(c));
}
