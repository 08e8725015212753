// Per-pixel Phong as in vvvv's Phong shaders (include after front.glsl). With MRE_SHADOW
// defined (the _VSM variants) the direct light is scaled by the shadow map's visibility.
#ifdef MRE_SHADOW
#include "vsm.glsl"
#endif
// In world space:
//   albedo * (lAmb + lCol * max(N.L, 0) * att) + cSpc * lCol * max(R.V, 0)^lPower * att
// with R = reflect(-L, N); no specular where N.L <= 0.
// ``direct`` scales the light's colour (1, or the shadow factor of the _VSM variants).
vec3 mre_phong(vec3 albedo, vec3 N, vec3 L, vec3 V, float att, vec3 direct) {
    float nl = max(dot(N, L), 0.0);
    vec3 R = reflect(-L, N);
    float spec = nl > 0.0 ? pow(max(dot(R, V), 0.0), lPower) : 0.0;
    vec3 light = lCol * direct * att;
    return albedo * (lAmb + light * nl) + cSpc.rgb * light * spec;
}

// Point light attenuation 1 / (a0 + a1 d + a2 d^2).
float mre_attenuation(float d) {
    return 1.0 / max(lAtt.x + lAtt.y * d + lAtt.z * d * d, 1e-6);
}

#ifdef MRE_FRAGMENT
// what the light's colour is scaled by at this fragment: 1, or the shadow factor
vec3 mre_direct() {
#ifdef MRE_SHADOW
    return mre_shadow_factor(PosW, mre_normal_world());
#else
    return vec3(1.0);
#endif
}
#endif
