// FillFront's resolve (raster: compute): front.glsl includes this when MRE_RESOLVE is defined, and
// the material's main() becomes mre_material_main, called here once per pixel where the object
// is visible. One dispatch per resolve group (the objects of one material program, textures and
// uniforms) runs over the 8 x 8 tiles that show the group (visbuffer_classify.glsl); each
// invocation finds the object its pixel shows, loads that object's material (the uniforms
// cAmb ... tTex of front.glsl, from the material table) and rebuilds what the vertex stage would have handed on
// from the visible triangle's id: PosWV, NormWV and TexCd interpolated with perspective-correct
// barycentrics, and the TexCd derivatives of the pixel's 2x2 quad (as a fragment shader's
// implicit derivatives: the quad's corner pixel and its right and upper neighbours, on the
// triangle's plane, as helper invocations would extrapolate).
#ifdef MRE_CUSTOM_VERTEX
#error "a custom vertex stage (MRE_CUSTOM_VERTEX) runs only in the hardware raster: use FillFront's raster: hardware"
#endif
#include "visbuffer_common.glsl"

layout(local_size_x = MRE_RESOLVE_TILE, local_size_y = MRE_RESOLVE_TILE) in;
layout(std430, binding = MRE_VIS_BINDING) readonly buffer MreVis { uint mre_vis[]; };
layout(std430, binding = MRE_VERTEX_BINDING) readonly buffer MreVertices { float mre_vertices[]; };
layout(std430, binding = MRE_INDEX_BINDING) readonly buffer MreIndices { uint mre_indices[]; };
layout(std430, binding = MRE_INSTANCE_BINDING) readonly buffer MreInstances { float mre_instances[]; };
layout(std430, binding = MRE_OBJECT_BINDING) readonly buffer MreObjects { uint mre_objects[]; };
layout(std430, binding = MRE_OBJECT_TILE_BINDING) readonly buffer MreObjectTiles { uint mre_object_tiles[]; };
layout(std430, binding = MRE_TABLE_BINDING) readonly buffer MreTable { uint mre_table[]; };
layout(std430, binding = MRE_MATERIAL_BINDING) readonly buffer MreMaterials { float mre_materials[]; };

#ifndef MRE_POSITION_FORMAT
#define MRE_POSITION_FORMAT rgba32f
#endif
#ifdef MRE_LOC_COLOR
layout(rgba16f, binding = MRE_LOC_COLOR) uniform writeonly image2D mre_image_color;
#endif
#ifdef MRE_LOC_POSITION
layout(MRE_POSITION_FORMAT, binding = MRE_LOC_POSITION) uniform writeonly image2D mre_image_position;
#endif
#ifdef MRE_LOC_NORMAL
layout(rgba16f, binding = MRE_LOC_NORMAL) uniform writeonly image2D mre_image_normal;
#endif
#ifdef MRE_LOC_AMBIENT
layout(rgba16f, binding = MRE_LOC_AMBIENT) uniform writeonly image2D mre_image_ambient;
#endif

uniform ivec2 mre_size;
uniform uint mre_object;          // this dispatch's group: its first object
uniform uint mre_object_count;    // objects of the scene (rows of the tables)

// what the fragment stage's inputs would hold at this pixel
vec3 PosWV;
vec3 NormWV;
vec2 TexCd;
vec2 mre_dTexCd_dx;
vec2 mre_dTexCd_dy;
bool mre_resolve_front;
ivec2 mre_resolve_pixel;

void mre_resolve_write(vec3 color, vec3 position, vec3 normal, float gi, vec4 ambient) {
#ifdef MRE_LOC_COLOR
    imageStore(mre_image_color, mre_resolve_pixel, vec4(color, 1.0));
#endif
#ifdef MRE_LOC_POSITION
    imageStore(mre_image_position, mre_resolve_pixel, vec4(position, 1.0));
#endif
#ifdef MRE_LOC_NORMAL
    imageStore(mre_image_normal, mre_resolve_pixel, vec4(normal, gi));
#endif
#ifdef MRE_LOC_AMBIENT
    imageStore(mre_image_ambient, mre_resolve_pixel, ambient);
#endif
}

uint mre_instance_first;
float mre_instance_float(uint instance, uint k) { return mre_instances[25u * (mre_instance_first + instance) + k]; }

// the object showing an id: the last whose first id is not above it
uint mre_object_of(uint id) {
    uint lo = 0u, hi = mre_object_count;
    while (hi - lo > 1u) {
        uint mid = (lo + hi) / 2u;
        if (mre_objects[mid * MRE_OBJECT_WORDS + MRE_OBJECT_BASE] <= id) lo = mid; else hi = mid;
    }
    return lo;
}

vec4 mre_material_vec4(uint at) {
    return vec4(mre_materials[at], mre_materials[at + 1u], mre_materials[at + 2u], mre_materials[at + 3u]);
}

// the object's material, as the uniforms the material shader reads
void mre_load_material(uint object) {
    uint at = object * MRE_MATERIAL_FLOATS;
    cAmb = mre_material_vec4(at);
    cSpc = mre_material_vec4(at + 4u);
    vec4 params = mre_material_vec4(at + 8u);
    lPower = params.x;
    GI = params.y;
    doubleSided = int(params.z);
    alphaCutoff = params.w;
    cPbr = mre_material_vec4(at + 12u);
    vec4 emission = mre_material_vec4(at + 16u);
    cEmi = emission.xyz;
    normalScale = emission.w;
    tTex = mat3(mre_material_vec4(at + 20u).xyz, mre_material_vec4(at + 24u).xyz, mre_material_vec4(at + 28u).xyz);
}

// Perspective-correct barycentrics at a point of the window (pixels): the clip-space (x, y, w)
// of the three vertices as columns, inverted once per pixel.
vec3 mre_barycentrics(dmat3 inverse_clip, vec2 window) {
    dvec3 b = inverse_clip * dvec3(dvec2(window) / dvec2(mre_size) * 2.0lf - 1.0lf, 1.0lf);
    return vec3(b / (b.x + b.y + b.z));
}

void mre_material_main();

void main() {
    uint at = mre_object * MRE_OBJECT_WORDS;
    uint group = mre_group_index();
    if (group >= mre_objects[at + MRE_OBJECT_COUNT]) return;
    uint tile = mre_object_tiles[mre_objects[at + MRE_OBJECT_OFFSET] + group];
    uint across = (uint(mre_size.x) + uint(MRE_RESOLVE_TILE) - 1u) / uint(MRE_RESOLVE_TILE);
    ivec2 pixel = ivec2(tile % across, tile / across) * MRE_RESOLVE_TILE + ivec2(gl_LocalInvocationID.xy);
    if (any(greaterThanEqual(pixel, mre_size))) return;
    uint id = mre_vis[2u * (uint(pixel.y) * uint(mre_size.x) + uint(pixel.x))];
    if (id == MRE_VIS_EMPTY || id >= mre_objects[mre_object_count * MRE_OBJECT_WORDS + MRE_OBJECT_BASE]) return;
    uint object = mre_object_of(id);
    if (mre_objects[object * MRE_OBJECT_WORDS + MRE_OBJECT_GROUP] != mre_object) return;  // another group's
    uint row = object * MRE_TABLE_WORDS;
    uint triangles = mre_table[row + MRE_TABLE_TRIANGLES];
    uint vertex_first = mre_table[row + MRE_TABLE_VERTEX];
    uint index_first = mre_table[row + MRE_TABLE_INDEX];
    mre_instance_first = mre_table[row + MRE_TABLE_INSTANCE];
    uint local = id - mre_table[row + MRE_TABLE_BASE];
    uint instance = local / triangles;
    uint tri = local - instance * triangles;
    mre_load_material(object);
    mat4 tW;
    for (uint c = 0u; c < 4u; c++) {
        tW[c] = vec4(mre_instance_float(instance, 4u * c), mre_instance_float(instance, 4u * c + 1u),
                     mre_instance_float(instance, 4u * c + 2u), mre_instance_float(instance, 4u * c + 3u));
    }
    mat3 tN;
    for (uint c = 0u; c < 3u; c++) {
        tN[c] = vec3(mre_instance_float(instance, 16u + 3u * c), mre_instance_float(instance, 17u + 3u * c),
                     mre_instance_float(instance, 18u + 3u * c));
    }
    vec3 view[3];
    vec3 normal[3];
    vec2 uv[3];
    mat3 clip;
    for (int k = 0; k < 3; k++) {
        uint v = 8u * (vertex_first + mre_indices[index_first + 3u * tri + uint(k)]);
        vec4 p = tV * (tW * vec4(mre_vertices[v], mre_vertices[v + 1u], mre_vertices[v + 2u], 1.0));
        view[k] = p.xyz;
        normal[k] = mat3(tV) * (tN * vec3(mre_vertices[v + 3u], mre_vertices[v + 4u], mre_vertices[v + 5u]));
        uv[k] = (tTex * vec3(mre_vertices[v + 6u], mre_vertices[v + 7u], 1.0)).xy;
        vec4 c = tP * p;
        clip[k] = c.xyw;
    }
    dmat3 inverse_clip = inverse(dmat3(clip));
    vec3 b = mre_barycentrics(inverse_clip, vec2(pixel) + 0.5);
    PosWV = b.x * view[0] + b.y * view[1] + b.z * view[2];
    NormWV = b.x * normal[0] + b.y * normal[1] + b.z * normal[2];
    TexCd = b.x * uv[0] + b.y * uv[1] + b.z * uv[2];
    vec2 quad = vec2(pixel & ivec2(~1)) + 0.5;
    vec3 b0 = mre_barycentrics(inverse_clip, quad);
    vec3 bx = mre_barycentrics(inverse_clip, quad + vec2(1.0, 0.0));
    vec3 by = mre_barycentrics(inverse_clip, quad + vec2(0.0, 1.0));
    mat3x2 uvs = mat3x2(uv[0], uv[1], uv[2]);
    mre_dTexCd_dx = uvs * (bx - b0);
    mre_dTexCd_dy = uvs * (by - b0);
    mre_resolve_front = determinant(clip) > 0.0;
    mre_resolve_pixel = pixel;
    mre_material_main();
}
