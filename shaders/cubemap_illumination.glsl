// CubemapIllumination: ambient light from an environment by the world-space normal. Where FillFront
// wrote its ambient target (hasAmbient) and the pixel's alpha there is 1, the material already
// reflected its ambient light as it is authored (pbr.glsl: FillFront's environment, or the
// light's uniform ambient without one): that light takes the place of
// diffuse * E(n) / pi + specular * L(r), occluded by the AO alone (pixels with GI 0 add it as it is).
#include "finite.glsl"
#include "sh_irradiance.glsl"
uniform sampler2D colors;
uniform sampler2D positions;
uniform sampler2D normals;
uniform sampler2D aos;
uniform sampler2D ambients;
uniform samplerCube environment;
uniform mat4 tVI;          // view -> world
uniform int hasAO;
uniform int hasAmbient;
uniform vec3 diffuse;
uniform float specular;
uniform float lod;
uniform float aoStrength;

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = mre_clean(texelFetch(colors, pixel, 0));
    vec4 P = mre_clean(texelFetch(positions, pixel, 0));
    vec4 Nn = mre_clean(texelFetch(normals, pixel, 0));
    vec4 A = hasAmbient == 1 ? mre_clean(texelFetch(ambients, pixel, 0)) : vec4(0.0);
    bool own = A.a > 0.5;  // the material weighted its own ambient light
    vec3 reflected = own ? max(A.rgb, vec3(0.0)) : vec3(0.0);
    if (P.w <= 0.0 || Nn.a <= 0.0 || dot(Nn.xyz, Nn.xyz) < 1e-12) return vec4(c.rgb + reflected, c.a);
    float ao = hasAO == 1 ? clamp(texelFetch(aos, pixel, 0).r, 0.0, 1.0) : 1.0;
    if (own) return vec4(c.rgb * mix(1.0, ao, aoStrength) + ao * reflected, c.a);
    vec3 n = normalize(mat3(tVI) * Nn.xyz);
    vec3 v = normalize(mat3(tVI) * -P.xyz);
    vec3 ambient = diffuse * max(mre_irradiance_over_pi(n), vec3(0.0));
    if (specular > 0.0) ambient += specular * textureLod(environment, reflect(-v, n), lod).rgb;
    return vec4(c.rgb * mix(1.0, ao, aoStrength) + ao * Nn.a * ambient, c.a);
}
