// DoF: the signed circle of confusion radius of every pixel (full-resolution pixels).
#include "dof_common.glsl"
uniform sampler2D positions;

vec4 mre_pixel(ivec2 pixel) {
    return vec4(dof_coc(texelFetch(positions, pixel, 0)), 0.0, 0.0, 1.0);
}
