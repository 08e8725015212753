// VSMShadowMap: depth moments (d, d^2) of the scene seen from a light, d linear in
// [0, 1] over the shadow frustum; the derivative term biases d^2 by the depth spread
// across the pixel, which keeps sloped receivers from self-shadowing. The depth test
// runs on the same linear d (gl_FragDepth), so its precision does not depend on how
// close the near plane comes to the light.
#include "front.glsl"

#ifdef MRE_FRAGMENT
uniform int lightKind;   // 0 orthographic (distance along the view axis), 1 perspective and 2 cube (distance)
uniform float depthNear;
uniform float depthFar;
uniform float depthBias; // added to the depth, in world units
layout(location = 0) out vec4 moments;

void main() {
    mre_alpha_test();  // cut-out leaves cast cut-out shadows
    float z = lightKind == 0 ? -PosWV.z : length(PosWV);
    float d = (z + depthBias - depthNear) / (depthFar - depthNear);
    float dx = dFdx(d);
    float dy = dFdy(d);
    moments = vec4(d, d * d + 0.25 * (dx * dx + dy * dy), 0.0, 1.0);
    gl_FragDepth = clamp(d, 0.0, 1.0);
}
#endif
