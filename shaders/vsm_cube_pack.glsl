// Cube shadow maps: six rendered faces (each with its guard band) into one 3 x 2 atlas,
// face k at tile (k % 3, k / 3), texel for texel.
uniform sampler2D face0;
uniform sampler2D face1;
uniform sampler2D face2;
uniform sampler2D face3;
uniform sampler2D face4;
uniform sampler2D face5;
uniform int tile;   // texels per tile edge

vec4 mre_pixel(ivec2 pixel) {
    ivec2 t = pixel / tile;
    ivec2 local = pixel - t * tile;
    int face = t.x + 3 * t.y;
    if (face == 0) return texelFetch(face0, local, 0);
    if (face == 1) return texelFetch(face1, local, 0);
    if (face == 2) return texelFetch(face2, local, 0);
    if (face == 3) return texelFetch(face3, local, 0);
    if (face == 4) return texelFetch(face4, local, 0);
    return texelFetch(face5, local, 0);
}
