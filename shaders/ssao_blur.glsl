// Depth- and normal-aware blur of (possibly half-resolution) AO to full resolution: a
// (2R+1)^2 window in AO pixels whose end taps count half (R = 2 spans exactly one 4x4
// interleave period), each tap weighted by how close its view depth lies to this
// pixel's (relative to the depth) and how alike the normals are, so the pattern goes
// away without halos across depth edges or creases. The result is the value at the centre of
// a weighted local linear fit (ao ~ a + b x + c y), not the weighted mean: where a crease or
// a depth edge leaves taps on one side only, the mean takes the value of pixels farther out
// (too open next to a crease: +0.03 on occluded pixels, measured), the fit does not; with a
// full window the two agree. One texel per tap: the AO passes store (ao, z, normal).
// Intensity and power applied; inactive pixels give 1.
#include "ssao_common.glsl"
uniform sampler2D ao;
uniform int radius;            // in AO pixels
uniform float depthTolerance;  // relative depth difference that halves a tap's weight

vec4 mre_pixel(ivec2 pixel) {
    vec4 P;
    vec3 N;
    if (!ssao_load(pixel, P, N)) return vec4(1.0);
    ivec2 aoSize = ssao_ao_size();
    ivec2 centre = pixel / scale;
    float invTolerance = 1.0 / (depthTolerance * abs(P.z) + 1e-30);
    float sum = 0.0;
    float weight = 0.0;
    // weighted sums for a local linear fit ao ~ a + b x + c y over the taps: where a crease or an
    // edge leaves only one side of the window, its mean would take the value farther out
    vec3 sx = vec3(0.0);   // sum w x, w y, w x x
    vec2 sy = vec2(0.0);   // sum w x y, w y y
    vec2 sa = vec2(0.0);   // sum w x ao, w y ao
    for (int y = -radius; y <= radius; ++y) {
        for (int x = -radius; x <= radius; ++x) {
            vec4 tap = texelFetch(ao, ssao_raw_texel(clamp(centre + ivec2(x, y), ivec2(0), aoSize - 1)), 0);
            if (!(tap.g < 0.0)) continue;  // inactive (background, GI = 0, NaN)
            float dz = (tap.g - P.z) * invTolerance;
            float alike = max(dot(N, ssao_decode_normal(tap.ba)), 0.0);
            alike *= alike;
            alike *= alike;  // ^4: a 90-degree crease weighs nothing, 25 degrees still ~0.7
            float w = (abs(x) == radius ? 0.5 : 1.0) * (abs(y) == radius ? 0.5 : 1.0)
                    * exp(-0.693 * dz * dz) * alike;
            // negligible taps are skipped: their products would reach denormal floats, which
            // some rasteriser threads flush to zero and others keep (results must not depend
            // on which thread shades a pixel)
            if (w < 1e-6) continue;
            float fx = float(x), fy = float(y);
            sum += w * tap.r;
            weight += w;
            sx += w * vec3(fx, fy, fx * fx);
            sy += w * vec2(fx * fy, fy * fy);
            sa += w * tap.r * vec2(fx, fy);
        }
    }
    if (!(weight > 0.0)) return vec4(ssao_shape(texelFetch(ao, ssao_raw_texel(min(centre, aoSize - 1)), 0).r));
    float mean = sum / weight;
    // the normal equations [[W Sx Sy] [Sx Sxx Sxy] [Sy Sxy Syy]] (a b c) = (Sa Sxa Sya), for a;
    // taps along a line only (or a single one) leave them singular: then the mean
    mat3 m = mat3(weight, sx.x, sx.y, sx.x, sx.z, sy.x, sx.y, sy.x, sy.y);
    float fitted = mean;
    if (abs(determinant(m)) > 1e-3 * weight * weight * weight) {
        vec3 coef = inverse(m) * vec3(sum, sa.x, sa.y);
        // at half resolution the fit is read where this pixel lies between AO samples
        vec2 offset = vec2(pixel - centre * scale) / float(scale);
        fitted = coef.x + coef.y * offset.x + coef.z * offset.y;
    }
    return vec4(ssao_shape(clamp(fitted, 0.0, 1.0)));
}
