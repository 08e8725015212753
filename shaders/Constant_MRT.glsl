// Constant (MRT): colour = cAmb * texture, no lighting.
#include "front.glsl"

#ifdef MRE_FRAGMENT
void main() {
    mre_write(cAmb * mre_texture());
}
#endif
