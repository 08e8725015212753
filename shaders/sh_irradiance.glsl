// Irradiance from an environment as order-2 spherical harmonics (Cubemap's shTable: coefficient k
// in texel k, such that sum_k c_k Y_k(n) = E(n) / pi, the radiance a white Lambert surface with
// unit world-space normal n reflects).
uniform sampler2D shTable;

vec3 mre_sh(int k) { return texelFetch(shTable, ivec2(k, 0), 0).rgb; }

vec3 mre_irradiance_over_pi(vec3 n) {
    return mre_sh(0) * 0.282095
         + mre_sh(1) * (0.488603 * n.y) + mre_sh(2) * (0.488603 * n.z) + mre_sh(3) * (0.488603 * n.x)
         + mre_sh(4) * (1.092548 * n.x * n.y) + mre_sh(5) * (1.092548 * n.y * n.z)
         + mre_sh(6) * (0.315392 * (3.0 * n.z * n.z - 1.0)) + mre_sh(7) * (1.092548 * n.x * n.z)
         + mre_sh(8) * (0.546274 * (n.x * n.x - n.y * n.y));
}
