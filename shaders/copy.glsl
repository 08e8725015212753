// Copy a texture of the output's size.
uniform sampler2D src;

vec4 mre_pixel(ivec2 pixel) { return texelFetch(src, pixel, 0); }
