// Shared by the DoF passes: the circle of confusion of a view-space position.
// DOF_MODE 0: artist, 1: physical (a define). Radii are in full-resolution pixels,
// signed: negative in front of the focus plane (the near field), positive behind it.
#include "finite.glsl"
uniform float focus;         // focus distance F (scene units, along the view axis)
uniform float cocScale;      // physical: the radius at z -> infinity; artist: max_radius
uniform float focusRange;    // artist: depth around F that stays sharp
uniform float maxRadius;     // the cap on every radius (full-resolution pixels)

const float DOF_FAR = 1e38;  // the background's depth

// depth along the view axis; the background, NaN and Inf positions count as infinitely far
float dof_depth(vec4 P) {
    float z = -P.z;
    if (!mre_finite(P) || P.w <= 0.0 || abs(z) >= DOF_FAR) return DOF_FAR;
    return max(z, 1e-30);
}

const float DOF_FOCUS_INFINITY = 1e30;   // a focus distance this large stands for infinity

// |1 - F/z| is the thin lens' |z - F| / z, finite for z -> infinity and for F -> infinity
float dof_coc_of_depth(float z) {
    if (z >= DOF_FAR) return focus >= DOF_FOCUS_INFINITY ? 0.0 : min(cocScale, maxRadius);
    float defocus = abs(1.0 - focus / z);
#if DOF_MODE == 0
    float r = cocScale * clamp(defocus - focusRange / z, 0.0, 1.0);
#else
    float r = cocScale * defocus;
#endif
    r = min(r, maxRadius);
    return z < focus ? -r : r;
}

float dof_coc(vec4 P) { return dof_coc_of_depth(dof_depth(P)); }

// colour that can be filtered: NaN -> 0, +-Inf -> the largest half float
vec3 dof_sanitize(vec3 c) {
    return vec3(mre_is_nan(c.r) ? 0.0 : clamp(c.r, -65504.0, 65504.0),
                mre_is_nan(c.g) ? 0.0 : clamp(c.g, -65504.0, 65504.0),
                mre_is_nan(c.b) ? 0.0 : clamp(c.b, -65504.0, 65504.0));
}
