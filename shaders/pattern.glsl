// Procedural test patterns.
#include "hash.glsl"
uniform int kind;      // 0 checker, 1 gradient, 2 uv, 3 noise, 4 solid
uniform vec4 color_a;
uniform vec4 color_b;
uniform float cells;
uniform int seed;

vec4 mre_pixel(ivec2 pixel) {
    vec2 uv = mre_uv(pixel);
    if (kind == 0) {
        vec2 cell = floor(uv * vec2(cells, cells * float(mre_size.y) / float(mre_size.x)));
        return mod(cell.x + cell.y, 2.0) < 0.5 ? color_a : color_b;
    }
    if (kind == 1) return mix(color_a, color_b, uv.x);
    if (kind == 2) return vec4(uv, 0.0, 1.0);
    if (kind == 3) return mix(color_a, color_b, mre_random(uvec2(pixel), uint(seed)));
    return color_a;
}
