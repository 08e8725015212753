// Per-pixel Phong as in vvvv's Phong shaders (include after front.glsl).
#include "lights.glsl"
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
