// Gather texels of src at integer pixel coordinates stored in an N x 1 RG32F texture.
uniform sampler2D src;
uniform sampler2D coords;

vec4 mre_pixel(ivec2 pixel) {
    ivec2 c = ivec2(texelFetch(coords, ivec2(pixel.x, 0), 0).xy);
    return texelFetch(src, clamp(c, ivec2(0), textureSize(src, 0) - 1), 0);
}
