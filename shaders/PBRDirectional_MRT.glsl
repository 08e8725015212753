// PBRDirectional (MRT): metallic-roughness shading (pbr.glsl) lit by a directional light.
#include "front.glsl"
#include "pbr.glsl"

#ifdef MRE_FRAGMENT
void main() {
    vec3 N = mre_normal_world();
    vec3 V = mre_safe_normalize(camPos - PosW);
    MrePbr m = mre_pbr_material();
    vec3 c = mre_pbr_direct(m, N, V, -lDir, lCol * mre_direct()) + m.emitted;
    mre_write_lit(vec4(c, 1.0), mre_pbr_ambient(m, N, V));
}
#endif
