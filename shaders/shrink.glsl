// Shrink: the mean of one step x step block of texels per output pixel (the live page's previews).
// Blocks are laid from the image's top-left corner, whole blocks only, as the CPU box filter
// lays them: GL rows below `top` (the image's bottom remainder) are left out.
uniform sampler2D src;
uniform int step;
uniform int top;

vec4 mre_pixel(ivec2 pixel) {
    ivec2 origin = ivec2(pixel.x * step, top + pixel.y * step);
    vec4 sum = vec4(0.0);
    for (int j = 0; j < step; ++j) {
        for (int i = 0; i < step; ++i) {
            sum += texelFetch(src, origin + ivec2(i, j), 0);
        }
    }
    return sum / float(step * step);
}
