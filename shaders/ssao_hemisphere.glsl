// SSAO, technique "hemisphere": cosine-weighted directions in the normal's hemisphere
// (view space), each marched in steps out to the radius; a direction is occluded when
// a step lands inside a solid: behind the depth buffer's surface by more than the bias and
// in front of the solid's far side. The far side comes from FillFront's back faces where
// they are linked; else it is guessed (the thickness: full weight up to half of it behind the
// surface, none at it; the guess keeps thin foreground objects from casting halos while big
// occluders still count). Steps sit at the far end of their strata (t = radius (j + 1) /
// steps): a point inside a solid tells that the ray entered it before the point. Directions
// rotate per pixel in a 4x4 interleave.
#include "ssao_common.glsl"
uniform float radius;
uniform float bias;      // fraction of the radius: origin lift and depth tolerance
uniform float thickness; // in radii: how far behind a surface a sample still counts as inside
uniform int directions;
uniform int steps;

// A direction that finds no occluder but passes behind a solid's far side (known from the back
// faces) or leaves the screen went through space no pixel shows: it counts half, the other
// directions standing in for its other half (0: counted open, biased bright in contact creases
// where rays run under objects; 1: left out, biased dark behind thin objects; measured on three
// scenes). An open pixel stays exactly 1 either way: nothing occluded, nothing to scale.
const float HIDDEN_WEIGHT = 0.5;

// Steps that land within this many pixels of their own pixel tell nothing: that near, the depth
// buffer's tangent-plane reconstruction of a curved or rough surface strays by more than the
// tolerance, so fine steps found occluders on open scanned surfaces (32 x 16 read worse than
// 32 x 8 by 0.003); a crease that near is found by the farther steps.
const float NEAR = 2.0;

#ifdef MRE_SSAO_BACK
uniform sampler2D backs;  // FillFront back: the nearest back face's view-space position
#endif

// How much a step at distance d, behind the visible surface at distance front by depth, counts
// as inside a solid: with the back faces known, 1 in front of the nearest back face and -1
// behind it (hidden space: unknown); else the thickness guess in [0, 1]
float ssao_inside(vec2 px, float d, float front, float depth, float deep, float tolerance) {
#ifdef MRE_SSAO_BACK
    vec4 B = texelFetch(backs, ivec2(px), 0);
    if (B.w <= 0.0) return 1.0;  // no back face behind: open geometry (a ground plane) is solid
    float back = length(B.xyz);
    if (back >= front - tolerance) return d <= back + tolerance ? 1.0 : -1.0;
#endif
    return clamp(2.0 - 2.0 * depth / deep, 0.0, 1.0);
}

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
    float known = float(directions);
    for (int i = 0; i < directions; ++i) {
        // stratified cosine-weighted directions (Fibonacci spiral), rotated per pixel
        float u = (float(i) + fract(jitter + 0.618034 * float(i))) / float(directions);
        float phi = 2.399963 * float(i) + 2.0 * MRE_PI * jitter;
        float r = sqrt(u);
        vec3 dir = T * (r * cos(phi)) + B * (r * sin(phi)) + N * sqrt(max(1.0 - u, 0.0));
        float inside = 0.0;  // the largest weight of a step behind a surface
        bool hidden = false;
        for (int j = 0; j < steps; ++j) {
            float t = radius * float(j + 1) / float(steps);
            vec3 S = origin + dir * t;
            vec2 px = ssao_project(S);
            if (!ssao_on_screen(px) || S.z >= 0.0) {  // off screen: unknown, like hidden space
                hidden = true;
                break;
            }
            if (distance(px, vec2(src) + 0.5) < NEAR) continue;  // too near to tell (see NEAR)
            vec4 Q = texelFetch(positions, ivec2(px), 0);
            if (Q.w <= 0.0) continue;
            // the surface on the ray through S (see ssao_surface): in front of S, it occludes
            float front = length(ssao_surface(px, Q));
            float depth = length(S) - front;
            if (depth > tolerance) {
                float w = ssao_inside(px, length(S), front, depth, deep, tolerance);
                inside = max(inside, w);
                hidden = hidden || w < 0.0;
            }
            if (inside >= 1.0) break;
        }
        occluded += inside;
        if (inside <= 0.0 && hidden) known -= HIDDEN_WEIGHT;
    }
    return ssao_result(1.0 - occluded / max(known, 1e-6), P, N);
}
