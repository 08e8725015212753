// Irradiance as order-2 spherical harmonics, step 2: coefficient k (output texel k of 9) sums
// its tiles and takes the cosine lobe's band factor, giving E(n) / pi = sum_k c_k Y_k(n).
uniform sampler2D tiles;
uniform int tilesX;

vec4 mre_pixel(ivec2 pixel) {
    int k = pixel.x;
    int rows = textureSize(tiles, 0).y;
    vec3 sum = vec3(0.0);
    for (int y = 0; y < rows; ++y)
        for (int x = 0; x < tilesX; ++x)
            sum += texelFetch(tiles, ivec2(k * tilesX + x, y), 0).rgb;
    float band = k == 0 ? 1.0 : k < 4 ? 2.0 / 3.0 : 0.25;  // A_l / pi: 1, 2/3, 1/4
    return vec4(sum * band, 1.0);
}
