// SSAO, technique "horizon" (GTAO class): per slice through the view vector, march
// both ways in screen space for the highest horizon within the radius, clamp the
// horizons to the normal's hemisphere and integrate cosine-weighted visibility over
// the slice in closed form (Jimenez et al. 2016); the slices' sum is normalised by
// what they give an open surface, and they rotate per pixel.
#include "ssao_common.glsl"
uniform float radius;
uniform float falloff;   // horizons fade out from falloff * radius to radius
uniform int directions;  // slices
uniform int steps;       // per side

// the largest step (in radii) between the samples inside and outside the radius that still
// counts as one surface crossing it
const float CROSSING_GAP = 0.5;

vec4 mre_pixel(ivec2 texel) {
    ivec2 pixel = ssao_ao_pixel(texel);
    if (any(greaterThanEqual(pixel, ssao_ao_size()))) return vec4(1.0, 0.0, 0.0, 0.0);
    ivec2 src = ssao_source(pixel);
    vec4 P;
    vec3 N;
    if (!ssao_load(src, P, N)) return vec4(1.0, 0.0, 0.0, 0.0);
    vec3 V = normalize(-P.xyz);
    vec2 here = vec2(src) + 0.5;
    // the radius in pixels at this depth
    float pixels = ssao_pixels(radius, P.z);
    if (pixels < 1.0) return ssao_result(1.0, P, N);
    float jitter = ssao_interleave(pixel);
    float visibility = 0.0;
    float open = 0.0;  // what the same slices give an unoccluded surface
    for (int s = 0; s < directions; ++s) {
        float phi = (float(s) + jitter) * MRE_PI / float(directions);
        vec2 dir = vec2(cos(phi), sin(phi));
        vec3 sliceDir = vec3(dir, 0.0);
        vec3 ortho = normalize(sliceDir - dot(sliceDir, V) * V);
        vec3 axis = normalize(cross(ortho, V));
        vec3 projN = N - axis * dot(N, axis);
        float projLen = length(projN);
        if (projLen < 1e-6) continue;
        float n = sign(dot(projN, ortho)) * acos(clamp(dot(projN / projLen, V), -1.0, 1.0));
        float h[2];
        for (int side = 0; side < 2; ++side) {
            float sgn = side == 0 ? -1.0 : 1.0;
            float best = -1.0;  // cosine of the horizon angle from V
            vec3 inner = vec3(0.0);  // the last sample inside the radius before the first outside (P to begin with)
            vec3 outer = vec3(0.0);  // the first sample outside the radius
            bool crossed = false;
            for (int j = 0; j < steps; ++j) {
                float offset = max(1.0, pixels * (float(j) + fract(jitter * 5.0 + 0.25)) / float(steps));
                vec2 px = here + sgn * dir * offset;
                if (!ssao_on_screen(px)) break;
                vec4 Q = texelFetch(positions, ivec2(px), 0);
                if (Q.w <= 0.0) continue;
                vec3 w = ssao_surface(px, Q) - P.xyz;  // on the slice's line, not at the texel centre
                float len = length(w);
                if (!(len > 1e-30)) continue;  // (written so that NaN is skipped)
                if (len > radius) {
                    if (!crossed) outer = w;
                    crossed = true;
                    continue;
                }
                if (!crossed) inner = w;
                float c = dot(w, V) / len;
                float fade = clamp((len - falloff * radius) / max((1.0 - falloff) * radius, 1e-30), 0.0, 1.0);
                best = max(best, mix(c, -1.0, fade));
            }
            if (crossed && falloff >= 1.0 && distance(outer, inner) < CROSSING_GAP * radius) {
                // |inner + s (outer - inner)| = radius, s in [0, 1]: the surface leaving the radius
                vec3 e = outer - inner;
                float b = dot(inner, e);
                float s = (-b + sqrt(max(b * b - dot(e, e) * (dot(inner, inner) - radius * radius), 0.0)))
                        / max(dot(e, e), 1e-30);
                best = max(best, dot(inner + clamp(s, 0.0, 1.0) * e, V) / radius);
            }
            h[side] = sgn * acos(clamp(best, -1.0, 1.0));
        }
        float h1 = n + max(h[0] - n, -0.5 * MRE_PI);
        float h2 = n + min(h[1] - n, 0.5 * MRE_PI);
        float a = 0.25 * (-cos(2.0 * h1 - n) + cos(n) + 2.0 * h1 * sin(n))
                + 0.25 * (-cos(2.0 * h2 - n) + cos(n) + 2.0 * h2 * sin(n));
        visibility += projLen * a;
        open += projLen * (cos(n) + n * sin(n));  // the slice integral with h = n -+ pi/2
    }
    // dividing by the slices' own unoccluded value (its expectation is 1) keeps open
    // surfaces at exactly 1 with few slices, even at grazing views
    return ssao_result(open > 0.0 ? clamp(visibility / open, 0.0, 1.0) : 1.0, P, N);
}
