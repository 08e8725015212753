// Constant (MRT): colour = cAmb * texture, no lighting (the _VSM variant darkens it in shadow).
#include "front.glsl"
#ifdef MRE_SHADOW
#include "vsm.glsl"
#endif

#ifdef MRE_FRAGMENT
void main() {
    vec4 color = cAmb * mre_texture();
#ifdef MRE_SHADOW
    color.rgb *= mre_shadow_factor(PosW, mre_geometric_normal_world());
#endif
    mre_write(color);
}
#endif
