// Eye adaptation on 1x1 textures (value in .r): the adapted luminance moves from last
// frame's value towards the target by the fraction rateUp (target brighter) or rateDown
// (1 - exp(-dt * speed), computed on the CPU in float64). A negative or non-finite previous
// value marks the first frame: the target is taken as it is. A non-finite target keeps the
// previous value (the minimum on the first frame).
#include "luminance_common.glsl"
uniform sampler2D target;
uniform sampler2D previous;
uniform int hasPrevious;   // 0: previous is the number previousValue, not a texture
uniform float previousValue;
uniform float rateUp;
uniform float rateDown;
uniform float minimum;
uniform float maximum;

vec4 mre_pixel(ivec2 pixel) {
    float p = hasPrevious != 0 ? texelFetch(previous, ivec2(0), 0).r : previousValue;
    bool first = !(mre_finite(p) && p >= 0.0);
    float t = texelFetch(target, ivec2(0), 0).r;
    if (!mre_finite(t)) t = first ? minimum : p;
    t = clamp(t, minimum, maximum);
    float l = t;
    if (!first) {
        p = clamp(p, minimum, maximum);
        l = p + (t - p) * (t > p ? rateUp : rateDown);
    }
    return vec4(vec3(l), 1.0);
}
