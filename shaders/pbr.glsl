// Metallic-roughness shading as glTF 2.0 specifies it (include after front.glsl): Lambert diffuse
// and GGX specular with the height-correlated Smith visibility and Schlick's Fresnel, from
//   base colour = cAmb * tex0 (sRGB-decoded),  metallic = cPbr.x * texMetalRough.b,
//   roughness = cPbr.y * texMetalRough.g,      occlusion = 1 + cPbr.z * (texOcclusion.r - 1),
//   emitted = cEmi * texEmissive.
// Light units as Phong's: lCol is what a white Lambert surface facing the light shows, so the
// BRDF is scaled by pi (the spec's irradiance pi * lCol). Ambient light is the light's uniform
// lAmb or, compiled with MRE_ENVIRONMENT (FillFront's environment pin), the environment as
// image-based light: the Lambert part from its irradiance E(N) / pi (order-2 spherical harmonics),
// the specular part from its radiance around the mirror direction, from a mip level that
// roughness picks (0 sharp .. 1 the coarsest, as CubemapIllumination's roughness), both weighted
// by an analytic fit of the split-sum environment BRDF, so a white non-metal under a uniform
// environment (or lAmb) reflects it exactly; the occlusion map darkens only ambient light.
// Roughness is kept at least 0.045 (below that GGX's peak exceeds what the half-float colour
// target holds).
#include "lights.glsl"
#ifdef MRE_ENVIRONMENT
#include "sh_irradiance.glsl"
uniform samplerCube environment;  // radiance, mip-mapped (Cubemap)
uniform float envLod;             // the environment's coarsest mip level
#endif

uniform sampler2D texMetalRough;  // G: roughness, B: metallic (linear; white without one)
uniform sampler2D texOcclusion;   // R: occlusion (linear; white without one)
uniform sampler2D texEmissive;    // emitted colour (sRGB-decoded; white without one)
uniform mat3 tTexMetalRough;      // each map's own coordinates, where it has them (see tTexNormal)
uniform mat3 tTexOcclusion;
uniform mat3 tTexEmissive;

const float MRE_PI = 3.14159265358979;

struct MrePbr {
    vec3 diffuse;      // base colour * (1 - metallic)
    vec3 f0;           // reflectance at normal incidence: 0.04 for non-metals, the base colour for metals
    float roughness;   // perceptual
    float alpha;       // roughness squared
    float occlusion;
    vec3 emitted;
};

#ifdef MRE_FRAGMENT
MrePbr mre_pbr_material() {
    vec3 base = (cAmb * mre_texture()).rgb;
    vec4 mr = mre_sample(texMetalRough, tTexMetalRough);
    float metallic = clamp(cPbr.x * mr.b, 0.0, 1.0);
    float roughness = clamp(cPbr.y * mr.g, 0.045, 1.0);
    MrePbr m;
    m.diffuse = base * (1.0 - metallic);
    m.f0 = mix(vec3(0.04), base, metallic);
    m.roughness = roughness;
    m.alpha = roughness * roughness;
    m.occlusion = 1.0 + cPbr.z * (mre_sample(texOcclusion, tTexOcclusion).r - 1.0);
    m.emitted = cEmi * mre_sample(texEmissive, tTexEmissive).rgb;
    return m;
}
#endif

// reflected light from one light of colour ``light`` arriving along -L (L: towards the light)
vec3 mre_pbr_direct(MrePbr m, vec3 N, vec3 V, vec3 L, vec3 light) {
    float nl = dot(N, L);
    if (nl <= 0.0) {
        return vec3(0.0);
    }
    float nv = max(dot(N, V), 1e-4);
    vec3 H = mre_safe_normalize(L + V);
    float nh = max(dot(N, H), 0.0);
    float vh = max(dot(V, H), 0.0);
    vec3 F = m.f0 + (1.0 - m.f0) * pow(1.0 - vh, 5.0);
    float a2 = m.alpha * m.alpha;
    float d = nh * nh * (a2 - 1.0) + 1.0;
    float D = a2 / (MRE_PI * d * d);
    float vis = 0.5 / (nl * sqrt(nv * nv * (1.0 - a2) + a2) + nv * sqrt(nl * nl * (1.0 - a2) + a2));
    vec3 brdf = (1.0 - F) * m.diffuse / MRE_PI + F * (D * vis);
    return MRE_PI * brdf * light * nl;
}

// the share of ambient light the specular lobe reflects at (roughness, N.V): the environment BRDF's
// scale and bias (Karis's fit for mobile shading) applied to f0
vec3 mre_pbr_specular_share(MrePbr m, vec3 N, vec3 V) {
    float nv = max(dot(N, V), 0.0);
    vec4 r = m.roughness * vec4(-1.0, -0.0275, -0.572, 0.022) + vec4(1.0, 0.0425, 1.04, -0.04);
    float a004 = min(r.x * r.x, exp2(-9.28 * nv)) * r.x + r.y;
    vec2 ab = vec2(-1.04, 1.04) * a004 + r.zw;
    return clamp(m.f0 * ab.x + ab.y, 0.0, 1.0);
}

// reflected ambient light (lAmb, or the environment with MRE_ENVIRONMENT), occluded
vec3 mre_pbr_ambient(MrePbr m, vec3 N, vec3 V) {
    vec3 specular = mre_pbr_specular_share(m, N, V);
#ifdef MRE_ENVIRONMENT
    vec3 diffuse_light = max(mre_irradiance_over_pi(N), vec3(0.0));
    vec3 specular_light = textureLod(environment, reflect(-V, N), m.roughness * envLod).rgb;
#else
    vec3 diffuse_light = lAmb;
    vec3 specular_light = lAmb;
#endif
    return (diffuse_light * m.diffuse * (1.0 - specular) + specular_light * specular) * m.occlusion;
}
