// One direction of a separable blur: sum of weights[i] * src[pixel + (i - R) * step],
// edges clamped (replicated). Weights come normalised from the CPU (float64) in an
// N x 1 R32F texture, so any radius works and sigma -> 0 or huge stays exact. A texture
// made of tiles (a cube shadow map's faces) is blurred tile by tile, each edge clamped.
// Non-finite texels count as 0, so one NaN or Inf does not spread over the kernel.
uniform sampler2D src;
uniform sampler2D weights;
uniform ivec2 stepdir;   // (1, 0) or (0, 1)
uniform int radius;
uniform ivec2 tile;      // tile size in texels; (0, 0): the whole texture is one tile

vec4 mre_pixel(ivec2 pixel) {
    ivec2 size = textureSize(src, 0);
    ivec2 first = tile.x > 0 ? (pixel / tile) * tile : ivec2(0);
    ivec2 last = tile.x > 0 ? min(first + tile, size) - 1 : size - 1;
    vec4 sum = vec4(0.0);
    for (int i = -radius; i <= radius; ++i) {
        float w = texelFetch(weights, ivec2(i + radius, 0), 0).r;
        vec4 v = texelFetch(src, clamp(pixel + i * stepdir, first, last), 0);
        sum += w * mix(vec4(0.0), v, lessThan(abs(v), vec4(3.4e38)));  // a select: NaN and Inf give 0
    }
    return sum;
}
