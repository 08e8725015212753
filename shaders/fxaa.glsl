// FXAA (3.11 class): luma edge detection, a search along the edge for its ends, and a
// sub-pixel blend, all in one pass on display-referred colour. The input is sampled with
// linear filtering and clamped edges.
#include "display_luma.glsl"

uniform sampler2D src;
uniform float edgeThreshold;     // local contrast needed, relative to the brightest luma
uniform float edgeThresholdMin;  // local contrast needed, absolute (keeps dark areas untouched)
uniform float subpix;            // strength of the sub-pixel blend, 0..1
// The number of search steps. A uniform, not a constant, so that compilers do not unroll the
// search: SIMD rasterisers such as llvmpipe mask branches instead of taking them, and run
// every step of an unrolled search on every pixel, where a loop stops once all lanes are done.
uniform int searchSteps;

// Search step lengths in texels: FXAA_ONES of 1, one of 1.5, FXAA_TWOS of 2, one of 4 and
// FXAA_FINAL, the guess taken when no end was found. Arithmetic, not a constant array: a
// dynamically indexed array is rebuilt per pixel on llvmpipe.
float search_step(int i) {
    if (i < FXAA_ONES) return 1.0;
    i -= FXAA_ONES;
    if (i == 0) return 1.5;
    i -= 1;
    if (i < FXAA_TWOS) return 2.0;
    return i == FXAA_TWOS ? 4.0 : FXAA_FINAL;
}

float luma_of(vec4 c) {
#if FXAA_LUMA_IN_ALPHA
    return mre_display_clamp(c.a);
#else
    return mre_display_clamp(mre_display_luma(c.rgb));
#endif
}

// The output's alpha: the input's coverage, blended as its colour is (1 where alpha holds luma).
float coverage_of(vec4 c) {
#if FXAA_LUMA_IN_ALPHA
    return 1.0;
#else
    return mre_display_clamp(c.a);
#endif
}

float luma_at(ivec2 p, ivec2 last) { return luma_of(texelFetch(src, clamp(p, ivec2(0), last), 0)); }

float luma_at(vec2 uv) { return luma_of(textureLod(src, uv, 0.0)); }

vec4 mre_pixel(ivec2 pixel) {
    ivec2 size = textureSize(src, 0);
    ivec2 last = size - 1;
    vec4 centre = texelFetch(src, pixel, 0);
    float m = luma_of(centre);
    float n = luma_at(pixel + ivec2(0, 1), last), s = luma_at(pixel + ivec2(0, -1), last);
    float e = luma_at(pixel + ivec2(1, 0), last), w = luma_at(pixel + ivec2(-1, 0), last);
    float hi = max(m, max(max(n, s), max(e, w)));
    float lo = min(m, min(min(n, s), min(e, w)));
    float range = hi - lo;
    if (range < max(edgeThresholdMin, hi * edgeThreshold)) return vec4(mre_display_clamp(centre.rgb), coverage_of(centre));

    float ne = luma_at(pixel + ivec2(1, 1), last), nw = luma_at(pixel + ivec2(-1, 1), last);
    float se = luma_at(pixel + ivec2(1, -1), last), sw = luma_at(pixel + ivec2(-1, -1), last);

    // sub-pixel aliasing: how far the centre stands out of its 3x3 neighbourhood's average
    float average = (2.0 * (n + s + e + w) + (ne + nw + se + sw)) / 12.0;
    float standout = clamp(abs(average - m) / range, 0.0, 1.0);
    float eased = standout * standout * (3.0 - 2.0 * standout);
    float subpixOffset = eased * eased * subpix;

    // a horizontal edge changes from row to row: second differences down the three columns
    float acrossRows = abs(nw - 2.0 * w + sw) + 2.0 * abs(n - 2.0 * m + s) + abs(ne - 2.0 * e + se);
    float acrossColumns = abs(nw - 2.0 * n + ne) + 2.0 * abs(w - 2.0 * m + e) + abs(sw - 2.0 * s + se);
    bool horizontal = acrossRows >= acrossColumns;

    vec2 texel = 1.0 / vec2(size);
    // the neighbour across the edge: the side with the steeper gradient
    float before = horizontal ? s : w, after = horizontal ? n : e;
    float gradientBefore = abs(before - m), gradientAfter = abs(after - m);
    bool towardsAfter = gradientAfter >= gradientBefore;
    float across = towardsAfter ? after : before;
    vec2 perpendicular = (horizontal ? vec2(0.0, texel.y) : vec2(texel.x, 0.0)) * (towardsAfter ? 1.0 : -1.0);
    vec2 along = horizontal ? vec2(texel.x, 0.0) : vec2(0.0, texel.y);
    float threshold = 0.25 * max(gradientBefore, gradientAfter);
    float edgeLuma = 0.5 * (m + across);

    // walk both ways along the edge (between the two rows or columns) until the luma
    // there leaves the edge's average by a quarter of the gradient
    vec2 uv = (vec2(pixel) + 0.5) * texel;
    vec2 start = uv + 0.5 * perpendicular;
    float reachNeg = search_step(0), reachPos = search_step(0);
    float endNeg = luma_at(start - along * reachNeg) - edgeLuma;
    float endPos = luma_at(start + along * reachPos) - edgeLuma;
    bool doneNeg = abs(endNeg) >= threshold, donePos = abs(endPos) >= threshold;
    for (int i = 1; i < searchSteps && !(doneNeg && donePos); ++i) {
        if (!doneNeg) {
            reachNeg += search_step(i);
            endNeg = luma_at(start - along * reachNeg) - edgeLuma;
            doneNeg = abs(endNeg) >= threshold;
        }
        if (!donePos) {
            reachPos += search_step(i);
            endPos = luma_at(start + along * reachPos) - edgeLuma;
            donePos = abs(endPos) >= threshold;
        }
    }

    // the nearer end decides: blend only if the edge bends towards this pixel there
    bool negNearer = reachNeg < reachPos;
    float nearest = min(reachNeg, reachPos);
    float endLuma = negNearer ? endNeg : endPos;
    bool centreBelow = m < edgeLuma;
    float edgeOffset = ((endLuma < 0.0) != centreBelow) ? 0.5 - nearest / (reachNeg + reachPos) : 0.0;

    float offset = max(edgeOffset, subpixOffset);
    vec4 blended = textureLod(src, uv + perpendicular * offset, 0.0);
    return vec4(mre_display_clamp(blended.rgb), coverage_of(blended));
}
