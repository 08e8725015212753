// Gather texels of src at integer pixel coordinates stored, one per texel, in an RG32F
// texture of the same layout as the output (rows of up to 4096 coordinates).
uniform sampler2D src;
uniform sampler2D coords;

vec4 mre_pixel(ivec2 pixel) {
    ivec2 c = ivec2(texelFetch(coords, pixel, 0).xy);
    return texelFetch(src, clamp(c, ivec2(0), textureSize(src, 0) - 1), 0);
}
