// Finiteness by the exponent bits. Compilers that assume finite maths (NVIDIA's among them)
// may fold isnan()/isinf() and x != x away; a bit test they cannot.
bool mre_is_nan(float x) { return (floatBitsToUint(x) & 0x7fffffffu) > 0x7f800000u; }
bool mre_finite(float x) { return (floatBitsToUint(x) & 0x7f800000u) != 0x7f800000u; }
bool mre_finite(vec3 v) { return mre_finite(v.x) && mre_finite(v.y) && mre_finite(v.z); }
bool mre_finite(vec4 v) { return mre_finite(v.xyz) && mre_finite(v.w); }
