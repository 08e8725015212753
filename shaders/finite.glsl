#ifndef MRE_FINITE_GLSL  // guarded: a program may join two sources that both include it
#define MRE_FINITE_GLSL
// Finiteness by the exponent bits. Compilers that assume finite maths (NVIDIA's among them)
// may fold isnan()/isinf() and x != x away; a bit test they cannot.
bool mre_is_nan(float x) { return (floatBitsToUint(x) & 0x7fffffffu) > 0x7f800000u; }
bool mre_finite(float x) { return (floatBitsToUint(x) & 0x7f800000u) != 0x7f800000u; }
bool mre_finite(vec3 v) { return mre_finite(v.x) && mre_finite(v.y) && mre_finite(v.z); }
bool mre_finite(vec4 v) { return mre_finite(v.xyz) && mre_finite(v.w); }

// The NaN policy of image passes: a non-finite component reads as 0 (black, or no geometry),
// component by component, so that no pass writes NaN or infinity where its input held one.
float mre_clean(float x) { return uintBitsToFloat(mre_finite(x) ? floatBitsToUint(x) : 0u); }  // bits kept
vec3 mre_clean(vec3 v) { return vec3(mre_clean(v.x), mre_clean(v.y), mre_clean(v.z)); }
vec4 mre_clean(vec4 v) { return vec4(mre_clean(v.xyz), mre_clean(v.w)); }
#endif
