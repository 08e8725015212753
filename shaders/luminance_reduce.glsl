// One step of the log-average luminance reduction: each output texel merges a BLOCK x BLOCK
// block of the level below. A level texel is (mean of log(L + epsilon), pixel count, min L,
// max L) over the pixels it stands for, so partial blocks at the right and top edges weigh
// exactly what they hold. FROM_IMAGE: the block is read from the HDR image (pixels whose
// luminance is not finite are skipped, negative luminance counts as 0). FINAL: the output is
// 1x1 and becomes (average, average, average, 1), with the level texel as a second output
// when STATS is set.
#include "luminance_common.glsl"
uniform sampler2D src;
uniform float epsilon;

const float MRE_NO_MIN = 3.0e38;

vec4 reduce_block(ivec2 pixel) {
    ivec2 size = textureSize(src, 0);
    ivec2 origin = pixel * BLOCK;
    float logSum = 0.0, count = 0.0, lo = MRE_NO_MIN, hi = 0.0;
    // constant bounds (unrolled); texels past the right and top edges count for nothing
    for (int y = 0; y < BLOCK; ++y) {
        for (int x = 0; x < BLOCK; ++x) {
            ivec2 p = origin + ivec2(x, y);
            bool inside = p.x < size.x && p.y < size.y;
            vec4 t = texelFetch(src, min(p, size - 1), 0);
#if FROM_IMAGE
            float L = mre_luminance(t.rgb);
            if (!inside || !mre_finite(L)) continue;
            L = max(L, 0.0);
            logSum += log(L + epsilon);
            count += 1.0;
            lo = min(lo, L);
            hi = max(hi, L);
#else
            if (!inside || t.y == 0.0) continue;  // outside, or an empty block (all of it skipped)
            logSum += t.x * t.y;
            count += t.y;
            lo = min(lo, t.z);
            hi = max(hi, t.w);
#endif
        }
    }
    if (count == 0.0) return vec4(log(epsilon), 0.0, 0.0, 0.0);  // nothing finite: as black
    return vec4(logSum / count, count, lo, hi);
}

#if FINAL && STATS
void mre_pixel(ivec2 pixel, out vec4 average, out vec4 stats) {
    stats = reduce_block(pixel);
    average = vec4(vec3(exp(stats.x)), 1.0);
}
#elif FINAL
vec4 mre_pixel(ivec2 pixel) {
    return vec4(vec3(exp(reduce_block(pixel).x)), 1.0);
}
#else
vec4 mre_pixel(ivec2 pixel) {
    return reduce_block(pixel);
}
#endif
