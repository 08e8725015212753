// Cube-map texel directions, OpenGL face order +X, -X, +Y, -Y, +Z, -Z, laid out as an atlas
// of n x 6n texels (face f in rows f*n .. f*n+n-1, its row j at atlas row f*n+j). Texel (i, j)
// of a face has face coordinates sc = 2 (i + 0.5) / n - 1, tc = 2 (j + 0.5) / n - 1.
vec3 cube_direction(int face, vec2 st) {
    float sc = st.x, tc = st.y;
    vec3 d = face == 0 ? vec3(1.0, -tc, -sc) : face == 1 ? vec3(-1.0, -tc, sc)
           : face == 2 ? vec3(sc, 1.0, tc) : face == 3 ? vec3(sc, -1.0, -tc)
           : face == 4 ? vec3(sc, -tc, 1.0) : vec3(-sc, -tc, -1.0);
    return normalize(d);
}

vec2 cube_coords(ivec2 texel, int n) {
    return (vec2(texel.x, texel.y % n) + 0.5) / float(n) * 2.0 - 1.0;
}

// the exact solid angle of the face area from (0, 0) to (x, y) (signed), for texel weights
float cube_area(float x, float y) { return atan(x * y, sqrt(x * x + y * y + 1.0)); }

float cube_texel_solid_angle(ivec2 texel, int n) {
    vec2 lo = vec2(texel.x, texel.y % n) / float(n) * 2.0 - 1.0;
    vec2 hi = lo + 2.0 / float(n);
    return cube_area(lo.x, lo.y) - cube_area(lo.x, hi.y) - cube_area(hi.x, lo.y) + cube_area(hi.x, hi.y);
}
