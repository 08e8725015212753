// Benchmark pass: a plain copy (the bandwidth floor of a one-read, one-write pass).
uniform sampler2D src;

vec4 mre_pixel(ivec2 pixel) { return texelFetch(src, pixel, 0); }
