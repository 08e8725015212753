// PhongPoint (MRT): per-pixel Phong lit by a point light with attenuation.
#include "front.glsl"
#include "phong.glsl"

#ifdef MRE_FRAGMENT
void main() {
    vec3 N = mre_normal_world();
    float d;
    vec3 L = mre_point_light(N, d);
    vec3 V = mre_safe_normalize(camPos - PosW);
    vec3 albedo = (cAmb * mre_texture()).rgb;
    mre_write(vec4(mre_phong(albedo, N, L, V, mre_attenuation(d), mre_direct()), 1.0));
}
#endif
