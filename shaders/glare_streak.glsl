// Glare streaks: rays of light from bright spots, in two stages (after Kawase's light
// streaks). Along each ray the kernel is one-sided and exponential, weight decay^t for taps
// t = 0 .. SAMPLES^2 - 1 spaced `spacing` texels apart; it factors into SAMPLES taps spaced
// `spacing` (stage 1) followed by SAMPLES taps spaced SAMPLES * spacing (stage 2), each
// normalised, so the product is the normalised kernel exactly.
// Stage 1 writes ray k into rows [k h, (k + 1) h) of a texture COUNT tiles tall (h: the
// source height); stage 2 reads each tile, clamped to it as a clamp-to-edge sampler would,
// and averages the rays. Taps are bilinear.
uniform sampler2D src;       // stage 1: a glare level; stage 2: the tiles of stage 1
uniform vec2 directions[COUNT];  // the way each ray's light travels (unit vectors, pixels y up)
uniform float spacing;       // stage 1 tap spacing in source texels
uniform float decay;         // weight ratio between neighbouring taps of this stage

vec3 ray(vec2 centre, vec2 step, vec2 lo, vec2 hi, vec2 texel) {
    vec3 sum = vec3(0.0);
    float w = 1.0, total = 0.0;
    for (int t = 0; t < SAMPLES; ++t) {
        vec2 p = clamp(centre - float(t) * step, lo, hi);
        sum += w * textureLod(src, p * texel, 0.0).rgb;
        total += w;
        w *= decay;
    }
    return sum / total;
}

vec4 mre_pixel(ivec2 pixel) {
    vec2 texel = 1.0 / vec2(textureSize(src, 0));
#if STAGE == 1
    int h = textureSize(src, 0).y;
    int k = pixel.y / h;
    vec2 centre = vec2(pixel.x, pixel.y - k * h) + 0.5;
    vec2 far = vec2(1.0e30);
    return vec4(ray(centre, directions[k] * spacing, -far, far, texel), 1.0);
#else
    float h = float(textureSize(src, 0).y / COUNT);
    vec2 width = vec2(textureSize(src, 0).x, h);
    vec3 sum = vec3(0.0);
    for (int k = 0; k < COUNT; ++k) {
        vec2 base = vec2(0.0, float(k) * h);
        vec2 centre = base + vec2(pixel) + 0.5;
        sum += ray(centre, directions[k] * (spacing * float(SAMPLES)), base + 0.5, base + width - 0.5, texel);
    }
    return vec4(sum / float(COUNT), 1.0);
#endif
}
