// Shared by the luminance, adaptation and glare passes: luminance of linear RGB (the Y row of
// the linear Rec. 709 / sRGB-primaries RGB -> XYZ matrix) and the finiteness tests.
#include "finite.glsl"
const vec3 MRE_LUMA = vec3(0.2126, 0.7152, 0.0722);

float mre_luminance(vec3 rgb) { return dot(rgb, MRE_LUMA); }
