// Depth- and normal-aware blur of (possibly half-resolution) AO to full resolution: a
// (2R+1)^2 window in AO pixels whose end taps count half (R = 2 spans exactly one 4x4
// interleave period), each tap weighted by how close its view depth lies to this
// pixel's (relative to the depth) and how alike the normals are, so the pattern goes
// away without halos across depth edges or creases. One texel per tap: the AO passes
// store (ao, z, normal). Intensity and power applied; inactive pixels give 1.
#include "ssao_common.glsl"
uniform sampler2D ao;
uniform int radius;            // in AO pixels
uniform float depthTolerance;  // relative depth difference that halves a tap's weight

vec4 mre_pixel(ivec2 pixel) {
    vec4 P;
    vec3 N;
    if (!ssao_load(pixel, P, N)) return vec4(1.0);
    ivec2 aoSize = textureSize(ao, 0);
    ivec2 centre = pixel / scale;
    float invTolerance = 1.0 / (depthTolerance * abs(P.z) + 1e-30);
    float sum = 0.0;
    float weight = 0.0;
    for (int y = -radius; y <= radius; ++y) {
        for (int x = -radius; x <= radius; ++x) {
            vec4 tap = texelFetch(ao, clamp(centre + ivec2(x, y), ivec2(0), aoSize - 1), 0);
            if (!(tap.g < 0.0)) continue;  // inactive (background, GI = 0, NaN)
            float dz = (tap.g - P.z) * invTolerance;
            float alike = max(dot(N, ssao_decode_normal(tap.ba)), 0.0);
            alike *= alike;
            alike *= alike;  // ^4: a 90-degree crease weighs nothing, 25 degrees still ~0.7
            float w = (abs(x) == radius ? 0.5 : 1.0) * (abs(y) == radius ? 0.5 : 1.0)
                    * exp(-0.693 * dz * dz) * alike;
            sum += w * tap.r;
            weight += w;
        }
    }
    return vec4(ssao_shape(weight > 0.0 ? sum / weight : texelFetch(ao, min(centre, aoSize - 1), 0).r));
}
