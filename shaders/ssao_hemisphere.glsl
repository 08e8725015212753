// SSAO, technique "hemisphere": cosine-weighted directions in the normal's hemisphere
// (view space), each marched in steps out to the radius; a direction is occluded when
// a step lands behind the depth buffer's surface by more than the bias, weighted down
// to 0 between half the thickness and the thickness behind it (the guess that keeps thin
// foreground objects from casting halos while big occluders still count). Steps sit at
// the far end of their strata (t = radius (j + 1) / steps): a point behind a surface
// tells that the ray entered it before the point, so one point at t only finds blockers
// nearer than t, and a point drawn uniformly in [0, radius) missed about half of them.
// Directions rotate per pixel in a 4x4 interleave.
#include "ssao_common.glsl"
uniform float radius;
uniform float bias;      // fraction of the radius: origin lift and depth tolerance
uniform float thickness; // in radii: how far behind a surface a sample still counts as inside
uniform int directions;
uniform int steps;

vec4 mre_pixel(ivec2 texel) {
    ivec2 pixel = ssao_ao_pixel(texel);
    if (any(greaterThanEqual(pixel, ssao_ao_size()))) return vec4(1.0, 0.0, 0.0, 0.0);
    ivec2 src = ssao_source(pixel);
    vec4 P;
    vec3 N;
    if (!ssao_load(src, P, N)) return vec4(1.0, 0.0, 0.0, 0.0);
    vec3 T = normalize(abs(N.z) < 0.999 ? cross(N, vec3(0.0, 0.0, 1.0)) : cross(N, vec3(1.0, 0.0, 0.0)));
    vec3 B = cross(N, T);
    float jitter = ssao_interleave(pixel);
    float tolerance = bias * radius;  // absorbs the depth buffer's per-pixel discretisation
    float deep = max(thickness * radius, 2.0 * tolerance + 1e-30);
    // a radius under a pixel is below what the depth buffer resolves
    if (ssao_pixels(radius, P.z) < 1.0) return ssao_result(1.0, P, N);
    vec3 origin = P.xyz + N * tolerance;
    float occluded = 0.0;
    for (int i = 0; i < directions; ++i) {
        // stratified cosine-weighted directions (Fibonacci spiral), rotated per pixel
        float u = (float(i) + fract(jitter + 0.618034 * float(i))) / float(directions);
        float phi = 2.399963 * float(i) + 2.0 * MRE_PI * jitter;
        float r = sqrt(u);
        vec3 dir = T * (r * cos(phi)) + B * (r * sin(phi)) + N * sqrt(max(1.0 - u, 0.0));
        float inside = 0.0;  // the largest weight of a step behind a surface
        for (int j = 0; j < steps; ++j) {
            float t = radius * float(j + 1) / float(steps);
            vec3 S = origin + dir * t;
            vec2 px = ssao_project(S);
            if (!ssao_on_screen(px) || S.z >= 0.0) break;  // off screen: counts as open
            if (ivec2(px) == src) continue;                // the pixel itself tells nothing
            vec4 Q = texelFetch(positions, ivec2(px), 0);
            if (Q.w <= 0.0) continue;
            // the surface on the ray through S (see ssao_surface): in front of S, it occludes
            float depth = length(S) - length(ssao_surface(px, Q));
            if (depth > tolerance) inside = max(inside, clamp(2.0 - 2.0 * depth / deep, 0.0, 1.0));
            if (inside >= 1.0) break;
        }
        occluded += inside;
    }
    return ssao_result(1.0 - occluded / float(directions), P, N);
}
