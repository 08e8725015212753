// What the material shaders share about the FillFront's light (include after front.glsl). With
// MRE_SHADOW defined (the _VSM variants) the direct light is scaled by the shadow map's visibility.
#ifdef MRE_SHADOW
#include "vsm.glsl"
#endif

// Point light attenuation 1 / (a0 + a1 d + a2 d^2).
float mre_attenuation(float d) {
    return 1.0 / max(lAtt.x + lAtt.y * d + lAtt.z * d * d, 1e-6);
}

#ifdef MRE_FRAGMENT
// The point light from this fragment: the unit direction towards it (the normal N where the
// fragment sits at the light) and, in d, its distance.
vec3 mre_point_light(vec3 N, out float d) {
    vec3 toLight = lPos - PosW;
    d = length(toLight);
    return d > 0.0 ? toLight / d : N;
}

// what the light's colour is scaled by at this fragment: 1, or the shadow factor
vec3 mre_direct() {
#ifdef MRE_SHADOW
    return mre_shadow_factor(PosW, mre_geometric_normal_world());
#else
    return vec3(1.0);
#endif
}
#endif
