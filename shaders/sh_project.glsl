// Irradiance as order-2 spherical harmonics, step 1: each output texel (k * tilesX + tx, ty)
// sums radiance * Y_k(d) * solid angle over one 8x8 tile of the cube-face atlas.
#include "cube_faces.glsl"
uniform sampler2D atlas;
uniform int faceSize;
uniform int tilesX;

float sh_basis(int k, vec3 d) {
    float x = d.x, y = d.y, z = d.z;
    return k == 0 ? 0.282095 : k == 1 ? 0.488603 * y : k == 2 ? 0.488603 * z : k == 3 ? 0.488603 * x
         : k == 4 ? 1.092548 * x * y : k == 5 ? 1.092548 * y * z : k == 6 ? 0.315392 * (3.0 * z * z - 1.0)
         : k == 7 ? 1.092548 * x * z : 0.546274 * (x * x - y * y);
}

vec4 mre_pixel(ivec2 pixel) {
    int k = pixel.x / tilesX;
    ivec2 origin = ivec2(pixel.x % tilesX, pixel.y) * 8;
    ivec2 size = textureSize(atlas, 0);
    vec3 sum = vec3(0.0);
    for (int j = 0; j < 8; ++j) {
        for (int i = 0; i < 8; ++i) {
            ivec2 t = origin + ivec2(i, j);
            if (t.x >= size.x || t.y >= size.y) continue;
            vec3 d = cube_direction(t.y / faceSize, cube_coords(t, faceSize));
            sum += texelFetch(atlas, t, 0).rgb * (sh_basis(k, d) * cube_texel_solid_angle(t, faceSize));
        }
    }
    return vec4(sum, 1.0);
}
