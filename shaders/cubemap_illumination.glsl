// CubemapIllumination: ambient light from an environment by the world-space normal.
#include "finite.glsl"
uniform sampler2D colors;
uniform sampler2D positions;
uniform sampler2D normals;
uniform sampler2D aos;
uniform samplerCube environment;
uniform mat4 tVI;          // view -> world
uniform sampler2D shTable; // irradiance / pi as order-2 spherical harmonics: coefficient k in texel k
uniform int hasAO;
uniform vec3 diffuse;
uniform float specular;
uniform float lod;
uniform float aoStrength;

vec3 sh(int k) { return texelFetch(shTable, ivec2(k, 0), 0).rgb; }

vec3 irradiance_over_pi(vec3 n) {
    return sh(0) * 0.282095
         + sh(1) * (0.488603 * n.y) + sh(2) * (0.488603 * n.z) + sh(3) * (0.488603 * n.x)
         + sh(4) * (1.092548 * n.x * n.y) + sh(5) * (1.092548 * n.y * n.z)
         + sh(6) * (0.315392 * (3.0 * n.z * n.z - 1.0)) + sh(7) * (1.092548 * n.x * n.z)
         + sh(8) * (0.546274 * (n.x * n.x - n.y * n.y));
}

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = mre_clean(texelFetch(colors, pixel, 0));
    vec4 P = mre_clean(texelFetch(positions, pixel, 0));
    vec4 Nn = mre_clean(texelFetch(normals, pixel, 0));
    if (P.w <= 0.0 || Nn.a <= 0.0 || dot(Nn.xyz, Nn.xyz) < 1e-12) return c;
    float ao = hasAO == 1 ? clamp(texelFetch(aos, pixel, 0).r, 0.0, 1.0) : 1.0;
    vec3 n = normalize(mat3(tVI) * Nn.xyz);
    vec3 v = normalize(mat3(tVI) * -P.xyz);
    vec3 ambient = diffuse * max(irradiance_over_pi(n), vec3(0.0));
    if (specular > 0.0) ambient += specular * textureLod(environment, reflect(-v, n), lod).rgb;
    return vec4(c.rgb * mix(1.0, ao, aoStrength) + ao * Nn.a * ambient, c.a);
}
