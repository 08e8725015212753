// Shared by the luminance, adaptation and glare passes: luminance of linear RGB and a
// finiteness test.
//
// Luminance uses the Y row of the linear Rec. 709 / sRGB-primaries RGB -> XYZ matrix.
// Finiteness is read from the exponent bits: compilers that assume finite maths may fold
// isnan()/isinf() away, a bit test they cannot.
const vec3 MRE_LUMA = vec3(0.2126, 0.7152, 0.0722);

bool mre_finite(float x) { return (floatBitsToUint(x) & 0x7f800000u) != 0x7f800000u; }
bool mre_finite(vec3 v) { return mre_finite(v.x) && mre_finite(v.y) && mre_finite(v.z); }

float mre_luminance(vec3 rgb) { return dot(rgb, MRE_LUMA); }
