// The MRT front-pass contract (FillFront). A material shader includes this file and,
// in its fragment stage, calls mre_write(color): one draw writes the three targets
//   color    (location MRE_LOC_COLOR)    linear HDR colour, alpha 1
//   position (location MRE_LOC_POSITION) view-space xyz, w = 1 on geometry
//   normal   (location MRE_LOC_NORMAL)   view-space unit normal, alpha = GI flag
//   ambient  (location MRE_LOC_AMBIENT)  the ambient light a material reflects, kept apart from
//            colour for CubemapIllumination to occlude: alpha 1 where the material wrote it
// Only the targets some node reads are bound; mre_write skips the others. A material that knows
// which part of its light is ambient (pbr.glsl) calls mre_write_lit(color, ambient) instead: the
// ambient part goes to the ambient target where one is bound, else it is added to colour.
// Uniform names follow vvvv: tW (per instance), tV, tP, tTex, cAmb, GI.
// The vertex stage hands on PosWV, NormWV (view space) and TexCd; in the fragment
// stage PosW and NormW (world space) are expressions rebuilt from them (two fewer
// varyings: the vertex/setup cost dominates dense meshes on software rasterisers).
//
// World space here is camera-relative: the world translated so that the camera sits at
// the origin (composed in float64 on the CPU), so that float32 only ever holds
// coordinates near the viewer. tW, tV, tVI, camPos (= 0), lPos, tLV, PosW all use it;
// directions (lDir, NormW) are unchanged. Lighting, which only takes differences, reads
// as before; a shader that needs absolute world coordinates (world-space patterns, height
// fog) adds worldOrigin: mre_position_absolute().
//
// FillFront's compute raster (raster: compute) compiles the same file a third time, as a compute
// shader with MRE_RESOLVE and MRE_FRAGMENT defined: visbuffer_resolve.glsl then provides PosWV,
// NormWV and TexCd (rebuilt from the visible triangle's id with perspective-correct barycentrics),
// mre_front_facing(), mre_texture() (textureGrad with the derivatives a 2x2 quad would see) and a
// mre_write() that stores to images; the material's main() is renamed mre_material_main and called
// once per covered pixel. Fragment-only features (gl_FrontFacing, gl_FragCoord, dFdx, discard,
// custom vertex stages) do not compile there: such a material is drawn by the hardware raster.
//
// Meshes with vertex colours (glTF COLOR_0) are drawn with MRE_VERTEX_COLOR, and normal-mapped ones
// with MRE_NORMAL_MAP, object by object and by the hardware raster: mre_texture() then includes the
// interpolated colour, and mre_normal_view() / mre_normal_world() the normal map.
//
// Batched draws (MRE_BATCHED: many objects in one indirect multi-draw) read the material per
// instance instead of from uniforms: cAmb, cSpc, lPower, GI, doubleSided, cPbr, cEmi (and tTex in
// the vertex stage) are then names for vertex attributes and flat varyings, used as before. A material that
// declares uniforms of its own per object, or reads tTex in its fragment stage, does not compile
// batched and is drawn object by object.

uniform mat4 tV;        // camera-relative world -> view (tV * tW is the model-view matrix)
uniform mat4 tP;        // view -> clip
uniform mat4 tVI;       // view -> camera-relative world
uniform vec3 camPos;    // camera position, camera-relative world space: (0, 0, 0)
uniform vec3 worldOrigin; // world position of the camera-relative origin (the camera)
#ifdef MRE_RESOLVE
// the compute resolve reads these per object (visbuffer_resolve.glsl sets them per pixel)
mat3 tTex;
vec4 cAmb;
vec4 cSpc;
float lPower;
float GI;
int doubleSided;
vec4 cPbr;
vec3 cEmi;
float alphaCutoff;
float normalScale;
#elif !defined(MRE_BATCHED)
uniform mat3 tTex;      // texture transform, applied to (u, v, 1)
uniform vec4 cAmb;      // material colour (albedo; Constant: the colour)
uniform vec4 cSpc;      // specular colour
uniform float lPower;   // Phong exponent
uniform float GI;       // 0 switches SSAO and cube-map illumination off
uniform int doubleSided;
uniform vec4 cPbr;      // metallic-roughness shading (pbr.glsl): metallic, roughness, occlusion strength, 0
uniform vec3 cEmi;      // emitted light, linear (pbr.glsl adds it)
uniform float alphaCutoff; // programs compiled with MRE_ALPHA_MASK cut out where cAmb.a * tex0.a is below it
uniform float normalScale; // programs compiled with MRE_NORMAL_MAP: the normal map's x and y scale
#endif
uniform sampler2D tex0; // material texture (1x1 white when the material has none)
uniform sampler2D texNormal; // MRE_NORMAL_MAP: tangent-space normals (linear; x along +u, y up the image)
// a map's own coordinates, where the file gives it a KHR_texture_transform of its own or another
// uv set: an affine on (TexCd, 1), its last entry 1, or on (TexCd1, 1), the second set (programs
// compiled with MRE_SECOND_UV), its last entry 2; all zeros, as an unset uniform is: TexCd itself.
// Also tTexMetalRough, tTexOcclusion and tTexEmissive beside pbr.glsl's maps
uniform mat3 tTexNormal;

// the light (FillFront's light pin)
uniform vec3 lDir;      // directional: unit direction the light travels, world space
uniform vec3 lPos;      // point: position, camera-relative world space
uniform vec3 lAtt;      // point: attenuation 1 / (a0 + a1 d + a2 d^2)
uniform vec3 lCol;      // colour x intensity
uniform vec3 lAmb;      // ambient light colour

vec3 mre_safe_normalize(vec3 v) {
    float len = length(v);
    return len > 1e-20 ? v / len : vec3(0.0, 0.0, 1.0);
}

#ifdef MRE_VERTEX
layout(location = 0) in vec3 PosO;
layout(location = 1) in vec3 NormO;
layout(location = 2) in vec2 TexCdO;
// per instance: tW (object -> camera-relative world) as four columns, the normal matrix
// (inverse transpose) as three
layout(location = 3) in vec4 tW0;
layout(location = 4) in vec4 tW1;
layout(location = 5) in vec4 tW2;
layout(location = 6) in vec4 tW3;
layout(location = 7) in vec3 tN0;
layout(location = 8) in vec3 tN1;
layout(location = 9) in vec3 tN2;

out vec3 PosWV;
out vec3 NormWV;
out vec2 TexCd;

#ifdef MRE_VERTEX_COLOR
// per vertex: the mesh's colours (glTF COLOR_0, linear RGBA), drawn object by object: batched
// draws give attributes 10 to 15 to the material
#ifdef MRE_BATCHED
#error "vertex colours are drawn object by object, not batched"
#endif
layout(location = 10) in vec4 ColO;
out vec4 mre_vColor;
#endif

#ifdef MRE_NORMAL_MAP
// per vertex: the tangent frame a normal map needs (xyz along +u, w the bitangent's sign),
// drawn object by object as vertex colours are
#ifdef MRE_BATCHED
#error "normal-mapped meshes are drawn object by object, not batched"
#endif
layout(location = 11) in vec4 TanO;
out vec4 mre_vTangent;  // view space; w turned over where tW mirrors
#endif

#ifdef MRE_SECOND_UV
// per vertex: the second uv set the material's maps read (glTF textures on another TEXCOORD_n),
// drawn object by object as vertex colours are
#ifdef MRE_BATCHED
#error "meshes with a second uv set are drawn object by object, not batched"
#endif
layout(location = 12) in vec2 TexCd1O;
out vec2 TexCd1;
#endif

#ifdef MRE_BATCHED
// per instance: the material (cAmb, cSpc, (lPower, GI, doubleSided, metallic), (tTex's first
// row, roughness), (its second row, occlusion strength), (cEmi, alphaCutoff)): attributes 10 to 15
layout(location = 10) in vec4 mre_iAmb;
layout(location = 11) in vec4 mre_iSpc;
layout(location = 12) in vec4 mre_iParams;
layout(location = 13) in vec4 mre_iTex0;
layout(location = 14) in vec4 mre_iTex1;
layout(location = 15) in vec4 mre_iEmi;
flat out vec4 mre_mAmb;
flat out vec4 mre_mSpc;
flat out vec3 mre_mParams;
flat out vec4 mre_mPbr;
flat out vec4 mre_mEmi;
#define cAmb mre_iAmb
#define cSpc mre_iSpc
#define lPower mre_iParams.x
#define GI mre_iParams.y
#define doubleSided int(mre_iParams.z)
#define cPbr vec4(mre_iParams.w, mre_iTex0.w, mre_iTex1.w, 0.0)
#define cEmi mre_iEmi.xyz
#define alphaCutoff mre_iEmi.w
#define tTex mat3(vec3(mre_iTex0.x, mre_iTex1.x, 0.0), vec3(mre_iTex0.y, mre_iTex1.y, 0.0), vec3(mre_iTex0.z, mre_iTex1.z, 1.0))
#endif

void mre_front_vertex(vec3 pos, vec3 normal) {
    mat4 tW = mat4(tW0, tW1, tW2, tW3);
    vec4 world = tW * vec4(pos, 1.0);
    vec4 view = tV * world;
    PosWV = view.xyz;
    NormWV = mat3(tV) * (mat3(tN0, tN1, tN2) * normal);
    TexCd = (tTex * vec3(TexCdO, 1.0)).xy;
#ifdef MRE_SECOND_UV
    TexCd1 = (tTex * vec3(TexCd1O, 1.0)).xy;
#endif
#ifdef MRE_VERTEX_COLOR
    mre_vColor = ColO;
#endif
#ifdef MRE_NORMAL_MAP
    mat3 linear = mat3(tW);
    mre_vTangent = vec4(mat3(tV) * (linear * TanO.xyz), determinant(linear) < 0.0 ? -TanO.w : TanO.w);
#endif
#ifdef MRE_BATCHED
    mre_mAmb = mre_iAmb;
    mre_mSpc = mre_iSpc;
    mre_mParams = mre_iParams.xyz;
    mre_mPbr = cPbr;
    mre_mEmi = mre_iEmi;
#endif
    gl_Position = tP * view;
}

#ifndef MRE_CUSTOM_VERTEX
void main() { mre_front_vertex(PosO, NormO); }
#endif
#endif

#if defined(MRE_FRAGMENT) && !defined(MRE_RESOLVE)
in vec3 PosWV;
in vec3 NormWV;
in vec2 TexCd;
#ifdef MRE_SECOND_UV
in vec2 TexCd1;
#endif
#ifdef MRE_VERTEX_COLOR
in vec4 mre_vColor;
#endif
#ifdef MRE_NORMAL_MAP
in vec4 mre_vTangent;
#endif
#ifdef MRE_BATCHED
flat in vec4 mre_mAmb;
flat in vec4 mre_mSpc;
flat in vec3 mre_mParams;
flat in vec4 mre_mPbr;
flat in vec4 mre_mEmi;
#define cAmb mre_mAmb
#define cSpc mre_mSpc
#define lPower mre_mParams.x
#define GI mre_mParams.y
#define doubleSided int(mre_mParams.z)
#define cPbr mre_mPbr
#define cEmi mre_mEmi.xyz
#define alphaCutoff mre_mEmi.w
#endif

#ifdef MRE_LOC_COLOR
layout(location = MRE_LOC_COLOR) out vec4 mre_out_color;
#endif
#ifdef MRE_LOC_POSITION
layout(location = MRE_LOC_POSITION) out vec4 mre_out_position;
#endif
#ifdef MRE_LOC_NORMAL
layout(location = MRE_LOC_NORMAL) out vec4 mre_out_normal;
#endif
#ifdef MRE_LOC_AMBIENT
layout(location = MRE_LOC_AMBIENT) out vec4 mre_out_ambient;
#endif
#endif

#ifdef MRE_RESOLVE
#include "visbuffer_resolve.glsl"
#endif

#ifdef MRE_FRAGMENT
// world-space (camera-relative) position and normal, reconstructed from the view-space ones
#define PosW ((tVI * vec4(PosWV, 1.0)).xyz)
#define NormW (mat3(tVI) * NormWV)

// the absolute world position (float32: as precise as coordinates of that size allow)
vec3 mre_position_absolute() { return PosW + worldOrigin; }

// whether the pixel shows the triangle's front (counter-clockwise) face: use it for gl_FrontFacing
#ifdef MRE_RESOLVE
bool mre_front_facing() { return mre_resolve_front; }
#else
bool mre_front_facing() { return gl_FrontFacing; }
#endif

float mre_facing() { return (doubleSided == 1 && !mre_front_facing()) ? -1.0 : 1.0; }

// a material texture at TexCd, filtered alike by both rasters
#ifdef MRE_RESOLVE
vec4 mre_sample(sampler2D map) { return textureGrad(map, TexCd, mre_dTexCd_dx, mre_dTexCd_dy); }
#else
vec4 mre_sample(sampler2D map) { return texture(map, TexCd); }
#endif

// a map at its own coordinates ``t`` (tTexNormal, ...: TexCd itself where t is all zeros)
vec4 mre_sample(sampler2D map, mat3 t) {
    if (t[2][2] == 0.0) {
        return mre_sample(map);
    }
    vec2 from = TexCd;
#if defined(MRE_SECOND_UV) && !defined(MRE_RESOLVE)
    if (t[2][2] > 1.5) {
        from = TexCd1;
    }
#endif
    vec2 uv = (mat3(t[0], t[1], vec3(t[2].xy, 1.0)) * vec3(from, 1.0)).xy;
#ifdef MRE_RESOLVE
    return textureGrad(map, uv, mat2(t) * mre_dTexCd_dx, mat2(t) * mre_dTexCd_dy);
#else
    return texture(map, uv);
#endif
}

// the unit view-space normal the surface shows: the interpolated one, turned by the normal map
// where the program draws one (n' = T x + B y + N z of the map's (x, y, z), x and y scaled)
vec3 mre_normal_view() {
    vec3 n = mre_safe_normalize(NormWV);
#if defined(MRE_NORMAL_MAP) && !defined(MRE_RESOLVE)
    vec3 t = mre_vTangent.xyz - n * dot(n, mre_vTangent.xyz);
    if (dot(t, t) > 1e-20) {
        t = normalize(t);
        vec3 b = cross(n, t) * (mre_vTangent.w < 0.0 ? -1.0 : 1.0);
        vec3 m = mre_sample(texNormal, tTexNormal).xyz * 2.0 - 1.0;
        n = mre_safe_normalize(t * (m.x * normalScale) + b * (m.y * normalScale) + n * m.z);
    }
#endif
    return n;
}

// unit world-space normal (normal-mapped where drawn so; flipped on back faces of double-sided materials)
vec3 mre_normal_world() { return mat3(tVI) * mre_normal_view() * mre_facing(); }

// the same without the normal map: the surface's own (what shadow-map offsets follow)
vec3 mre_geometric_normal_world() { return mre_safe_normalize(NormW) * mre_facing(); }

// the mesh's colour at this pixel (glTF COLOR_0, interpolated; white where the mesh has none)
#if defined(MRE_VERTEX_COLOR) && !defined(MRE_RESOLVE)
vec4 mre_vertex_color() { return mre_vColor; }
#else
vec4 mre_vertex_color() { return vec4(1.0); }
#endif

// the material texture at TexCd (white without one) times the mesh's vertex colour: what a
// material multiplies its colour by (cAmb * mre_texture() is glTF's base colour)
vec4 mre_texture() { return mre_sample(tex0) * mre_vertex_color(); }

#include "finite.glsl"

// colour as the RGBA16F target can hold it: NaN -> 0, beyond +-65504 clamped (not Inf), so
// a material's NaN never reaches the passes after the front pass, whichever raster drew it (a
// bit test: NVIDIA's compiler folds c == c away)
vec3 mre_storable(vec3 c) {
    bvec3 number = bvec3(!mre_is_nan(c.x), !mre_is_nan(c.y), !mre_is_nan(c.z));
    return clamp(mix(vec3(0.0), c, number), -65504.0, 65504.0);
}

// alpha masking (glTF MASK): programs compiled with MRE_ALPHA_MASK, for the objects whose material
// has a cutoff, discard where the base colour's alpha is below it; mre_write calls it, other
// fragment shaders drawing such objects (shadow maps) call it themselves. The compute resolve
// cannot discard: masked objects are drawn by the hardware raster.
void mre_alpha_test() {
#if defined(MRE_ALPHA_MASK) && !defined(MRE_RESOLVE)
    if (cAmb.a * mre_texture().a < alphaCutoff) {
        discard;
    }
#endif
}

// the targets' values; ambient: the ambient target's (alpha 0 where the material keeps none apart)
void mre_write_targets(vec4 color, vec4 ambient) {
    mre_alpha_test();
#ifdef MRE_RESOLVE
    mre_resolve_write(mre_storable(color.rgb), PosWV, mre_normal_view() * mre_facing(), GI,
                      vec4(mre_storable(ambient.rgb), ambient.a));
#else
#ifdef MRE_LOC_COLOR
    mre_out_color = vec4(mre_storable(color.rgb), 1.0);
#endif
#ifdef MRE_LOC_POSITION
    mre_out_position = vec4(PosWV, 1.0);
#endif
#ifdef MRE_LOC_NORMAL
    mre_out_normal = vec4(mre_normal_view() * mre_facing(), GI);
#endif
#ifdef MRE_LOC_AMBIENT
    mre_out_ambient = vec4(mre_storable(ambient.rgb), ambient.a);
#endif
#endif
}

void mre_write(vec4 color) { mre_write_targets(color, vec4(0.0)); }

// colour whose ambient part is ``ambient``: apart in the ambient target where one is bound
void mre_write_lit(vec4 color, vec3 ambient) {
#ifdef MRE_LOC_AMBIENT
    mre_write_targets(color, vec4(ambient, 1.0));
#else
    mre_write_targets(vec4(color.rgb + ambient, color.a), vec4(0.0));
#endif
}
#endif

#ifdef MRE_RESOLVE
#define main mre_material_main  // the material's main() below: the resolve's shading, once per pixel
#endif
