// PhongDirectional (MRT): per-pixel Phong lit by a directional light.
#include "front.glsl"
#include "phong.glsl"

#ifdef MRE_FRAGMENT
void main() {
    vec3 N = mre_normal_world();
    vec3 L = -lDir;
    vec3 V = mre_safe_normalize(camPos - PosW);
    vec3 albedo = (cAmb * mre_texture()).rgb;
    mre_write(vec4(mre_phong(albedo, N, L, V, 1.0, mre_direct()), 1.0));
}
#endif
