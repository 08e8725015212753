// PBRPoint (MRT): metallic-roughness shading (pbr.glsl) lit by a point light with attenuation.
#include "front.glsl"
#include "pbr.glsl"

#ifdef MRE_FRAGMENT
void main() {
    vec3 N = mre_normal_world();
    float d;
    vec3 L = mre_point_light(N, d);
    vec3 V = mre_safe_normalize(camPos - PosW);
    MrePbr m = mre_pbr_material();
    vec3 light = lCol * mre_attenuation(d) * mre_direct();
    vec3 c = mre_pbr_direct(m, N, V, L, light) + m.emitted;
    mre_write_lit(vec4(c, 1.0), mre_pbr_ambient(m, N, V));
}
#endif
