// Variance shadow map lookup (VSM): the Chebyshev upper bound of the fraction of
// light reaching a point, from the blurred moments (E[d], E[d^2]) of a VSMShadowMap.
uniform sampler2D shadowMap;
uniform mat4 tLV;              // (camera-relative) world -> light view; cube maps: -> light-relative world
uniform mat4 tLP;              // light view -> clip
uniform int lightKind;         // 0 orthographic (directional), 1 perspective (point, one frustum), 2 cube (point)
uniform float depthNear;       // stored depth d = (z - near) / (far - near)
uniform float depthFar;
uniform float vsmMinVariance;  // variance floor, normalised depth squared
uniform float vsmPrecision;    // relative precision of the moments (float32 or float16 storage)
uniform float vsmBleed;        // light-bleeding reduction: visibility below this becomes 0
uniform float vsmTexel;         // a texel's world size (orthographic) or per unit of distance (perspective, cube)
uniform float vsmFilterRadius;  // the texels the moments were blurred over (Blur notes it in the texture)
uniform float shadowStrength;
uniform vec3 shadowColor;
// cube maps: a 3 x 2 atlas of faces +X, -X, +Y, -Y, +Z, -Z, each cubeFaceSize texels plus a
// guard band of cubeGuard texels on every side (rendered, not padding)
uniform mat3 cubeFaces[6];     // light-relative direction -> (right, up, forward) of each face
uniform float cubeFaceSize;
uniform float cubeGuard;

// the atlas coordinates of a light-relative point (its face picked by the major axis)
vec2 mre_cube_uv(vec3 v) {
    vec3 a = abs(v);
    int face = (a.x >= a.y && a.x >= a.z) ? (v.x >= 0.0 ? 0 : 1) : (a.y >= a.z ? (v.y >= 0.0 ? 2 : 3) : (v.z >= 0.0 ? 4 : 5));
    vec3 f = cubeFaces[face] * v;
    vec2 local = f.xy / f.z;  // in [-1, 1] on the face
    float tile = cubeFaceSize + 2.0 * cubeGuard;
    vec2 texel = vec2(float(face % 3), float(face / 3)) * tile + cubeGuard + (local * 0.5 + 0.5) * cubeFaceSize;
    return texel / vec2(textureSize(shadowMap, 0));
}

// ``slope``: the tangent of the angle between the receiver's normal and the light (0: no bias).
float mre_vsm_visibility(vec3 posW, float slope) {
    vec4 v = tLV * vec4(posW, 1.0);
    vec2 uv;
    float z;
    if (lightKind == 2) {
        z = length(v.xyz);
        if (!(z > 0.0)) return 1.0;                // at the light itself
        uv = mre_cube_uv(v.xyz);
    } else {
        vec4 clip = tLP * v;
        if (clip.w <= 0.0) return 1.0;             // behind a point light's frustum
        uv = clip.xy / clip.w * 0.5 + 0.5;
        if (any(lessThan(uv, vec2(0.0))) || any(greaterThan(uv, vec2(1.0)))) return 1.0;  // outside the map
        z = lightKind == 0 ? -v.z : length(v.xyz);
    }
    float d = (z - depthNear) / (depthFar - depthNear);
    // receiver-plane bias: over the blur's footprint a plane at this slope spans this much depth
    // (an inside corner's other wall, nearer the light than the plane's continuation, would
    // otherwise darken the crease)
    d -= (vsmFilterRadius + 1.0) * vsmTexel * (lightKind == 0 ? 1.0 : z) * slope / (depthFar - depthNear);
    vec2 m = textureLod(shadowMap, uv, 0.0).xy;
    if (d <= m.x) return 1.0;
    // E[d^2] - E[d]^2 cancels: its rounding noise scales with E[d^2] and the storage precision
    float variance = max(m.y - m.x * m.x, max(vsmMinVariance, 4.0 * vsmPrecision * m.y));
    float delta = d - m.x;
    float p = variance / (variance + delta * delta);
    return clamp((p - vsmBleed) / (1.0 - vsmBleed), 0.0, 1.0);
}

float mre_vsm_visibility(vec3 posW) { return mre_vsm_visibility(posW, 0.0); }  // no receiver bias

// As above for a receiver with the (shading) normal normalW: a surface turned away from the
// light is in its own shadow (0), whatever the blurred moments say; near the edge of a thin
// caster they mix in the depths beyond it and would read as lit.
float mre_vsm_visibility(vec3 posW, vec3 normalW) {
    vec4 v = tLV * vec4(posW, 1.0);
    vec3 towards = normalize(transpose(mat3(tLV)) * (lightKind == 0 ? vec3(0.0, 0.0, 1.0) : -v.xyz));
    float c = dot(normalize(normalW), towards);
    if (!(c > 0.0)) return 0.0;
    return mre_vsm_visibility(posW, min(sqrt(max(1.0 - c * c, 0.0)) / c, 10.0));
}

// What direct light is multiplied by: 1 when lit, shadowColor in full shadow (by strength).
vec3 mre_shadow_factor(float visibility) {
    return mix(vec3(1.0), shadowColor, shadowStrength * (1.0 - visibility));
}
vec3 mre_shadow_factor(vec3 posW) { return mre_shadow_factor(mre_vsm_visibility(posW, 0.0)); }
vec3 mre_shadow_factor(vec3 posW, vec3 normalW) { return mre_shadow_factor(mre_vsm_visibility(posW, normalW)); }
