// DoF tiles: the largest near-field CoC radius of each TILE x TILE block of the setup texture
// (DOF_DILATE 0), or of each tile's neighbourhood of `reach` tiles (DOF_DILATE 1): how far a
// blurred foreground may spread over the pixels around it.
uniform sampler2D src;       // setup (a = signed CoC) or the tile maxima
uniform int tile;
uniform int reach;

vec4 mre_pixel(ivec2 pixel) {
    ivec2 last = textureSize(src, 0) - 1;
    float m = 0.0;
#if DOF_DILATE == 0
    for (int j = 0; j < tile; ++j)
        for (int i = 0; i < tile; ++i)
            m = max(m, -texelFetch(src, min(pixel * tile + ivec2(i, j), last), 0).a);
#else
    for (int j = -reach; j <= reach; ++j)
        for (int i = -reach; i <= reach; ++i)
            m = max(m, texelFetch(src, clamp(pixel + ivec2(i, j), ivec2(0), last), 0).r);
#endif
    return vec4(m, 0.0, 0.0, 1.0);
}
