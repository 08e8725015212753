// PBRPoint (MRT) with variance shadow map lookup (see vsm.glsl).
#define MRE_SHADOW 1
#include "PBRPoint_MRT.glsl"
