// FillFront's compute raster, stage 1: one invocation per (instance, triangle) of every object.
// It transforms the triangle as front.glsl's vertex stage does, clips it in clip space against
// the near and far planes and a guard band (only where it crosses them: a polygon of up to 9
// vertices, fanned into triangles), culls by facing, and rasterises the small ones here; larger
// ones (a pixel box wider or taller than MRE_VIS_SMALL) go to the tile stage, which spreads a
// triangle over many work groups so that big triangles do not serialise.
#if MRE_VIS_MODE == 0
#extension GL_ARB_gpu_shader_int64 : require
#extension GL_NV_shader_atomic_int64 : require
#endif
#include "visbuffer_raster.glsl"
#include "finite.glsl"

#ifndef MRE_VIS_SMALL
#define MRE_VIS_SMALL 16
#endif

layout(local_size_x = 64) in;
layout(std430, binding = MRE_STATE_BINDING) buffer MreState { uint mre_state[]; };
layout(std430, binding = MRE_VERTEX_BINDING) readonly buffer MreVertices { float mre_vertices[]; };
layout(std430, binding = MRE_INDEX_BINDING) readonly buffer MreIndices { uint mre_indices[]; };
layout(std430, binding = MRE_INSTANCE_BINDING) readonly buffer MreInstances { float mre_instances[]; };
#if MRE_VIS_MODE == 1
layout(std430, binding = MRE_OVERFLOW_BINDING) buffer MreOverflow { uint mre_overflow[]; };
#endif

uniform mat4 tV;                  // camera-relative world -> view (as the draws)
uniform mat4 tP;                  // view -> clip
uniform uint mre_big_capacity;    // records the large-triangle buffer holds
uniform vec2 mre_guard;           // the guard band: |x| <= guard.x w, |y| <= guard.y w
// Every object in one dispatch: the meshes' vertices and indices and the objects' instances back
// to back in shared buffers, and per object a row of MRE_TABLE_WORDS uints (visbuffer.py: TABLE_*)
// in id order; an invocation finds its object by its id (the largest first id not above it).
layout(std430, binding = MRE_TABLE_BINDING) readonly buffer MreTable { uint mre_table[]; };
uniform uint mre_object_count;    // rows of the table
uniform uint mre_total_ids;       // ids of every object together
// the invocation's object (from its row)
uint mre_triangles, mre_instance_count, mre_id_base, mre_vertex_first, mre_index_first, mre_instance_first;
int mre_cull;                     // 0 none, 1 back, 2 front

mat4 mre_instance(uint j) {
    uint at = 25u * (mre_instance_first + j);
    return mat4(mre_instances[at], mre_instances[at + 1u], mre_instances[at + 2u], mre_instances[at + 3u],
                mre_instances[at + 4u], mre_instances[at + 5u], mre_instances[at + 6u], mre_instances[at + 7u],
                mre_instances[at + 8u], mre_instances[at + 9u], mre_instances[at + 10u], mre_instances[at + 11u],
                mre_instances[at + 12u], mre_instances[at + 13u], mre_instances[at + 14u], mre_instances[at + 15u]);
}

vec4 mre_clip_vertex(uint v, mat4 tW) {
    uint at = 8u * (mre_vertex_first + v);
    vec4 p = vec4(mre_vertices[at], mre_vertices[at + 1u], mre_vertices[at + 2u], 1.0);
    precise vec4 world = tW * p;
    precise vec4 view = tV * world;
    precise vec4 clip = tP * view;
    return clip;
}

// Signed distance to clip plane k (>= 0 inside): near, far, then the guard band's four sides.
float mre_plane(int k, vec4 c) {
    precise float d;
    if (k == 0) d = c.w + c.z;
    else if (k == 1) d = c.w - c.z;
    else if (k == 2) d = mre_guard.x * c.w - c.x;
    else if (k == 3) d = mre_guard.x * c.w + c.x;
    else if (k == 4) d = mre_guard.y * c.w - c.y;
    else d = mre_guard.y * c.w + c.y;
    return d;
}

// Where edge inside -> outside crosses the plane, always computed from the inside end, so the
// two triangles sharing an edge get the same point.
vec4 mre_cut(vec4 inside, vec4 outside, float din, float dout) {
    precise float t = din / (din - dout);
    precise vec4 p = inside + t * (outside - inside);
    return p;
}

uint mre_outcode(vec4 c) {
    uint code = 0u;
    for (int k = 0; k < 6; k++) {
        if (mre_plane(k, c) < 0.0) code |= 1u << uint(k);
    }
    return code;
}

bool mre_small(MreTri t) {
    return t.box.z - t.box.x < MRE_VIS_SMALL && t.box.w - t.box.y < MRE_VIS_SMALL;
}

// Reserve room for a triangle's large parts (or, in the 32-bit scheme's second pass, learn
// whether the first pass found none): false when they must be rasterised here.
bool mre_reserve(uint large, uint id, out uint first) {
    first = 0u;
#if MRE_VIS_MODE == 1
    if (mre_vis_pass == 1) return (mre_overflow[id / 32u] & (1u << (id % 32u))) == 0u;
#endif
    first = atomicAdd(mre_state[MRE_STATE_BIG], large);
    if (first + large <= mre_big_capacity) return true;
    // no room: they are rasterised here (slow, still right); the records reserved stay empty
    for (uint k = first; k < min(first + large, mre_big_capacity); k++) {
        mre_big[k * MRE_BIG_WORDS + MRE_BIG_BOX] = 1u;
        mre_big[k * MRE_BIG_WORDS + MRE_BIG_BOX + 1u] = 1u;
        mre_big[k * MRE_BIG_WORDS + MRE_BIG_BOX + 2u] = 0u;
        mre_big[k * MRE_BIG_WORDS + MRE_BIG_BOX + 3u] = 0u;
    }
#if MRE_VIS_MODE == 1
    atomicOr(mre_overflow[id / 32u], 1u << (id % 32u));
#endif
    return false;
}

bool mre_appending() {
#if MRE_VIS_MODE == 1
    return mre_vis_pass == 0;
#else
    return true;
#endif
}

// A triangle crossing a clip plane: clipped to a polygon, fanned, each part rasterised or sent on.
void mre_clipped(vec4 c0, vec4 c1, vec4 c2, uint crossed, dvec3 depth, uint id) {
    vec4 poly[9];
    poly[0] = c0;
    poly[1] = c1;
    poly[2] = c2;
    int n = 3;
    for (int k = 0; k < 6 && n >= 3; k++) {
        if ((crossed & (1u << uint(k))) == 0u) continue;
        vec4 kept[9];
        int m = 0;
        for (int i = 0; i < n; i++) {
            vec4 a = poly[i];
            vec4 b = poly[(i + 1) % n];
            float da = mre_plane(k, a), db = mre_plane(k, b);
            if (da >= 0.0) kept[m++] = a;
            if ((da >= 0.0) != (db >= 0.0)) kept[m++] = da >= 0.0 ? mre_cut(a, b, da, db) : mre_cut(b, a, db, da);
        }
        for (int i = 0; i < m; i++) poly[i] = kept[i];
        n = m;
    }
    uint large = 0u;
    for (int i = 1; i + 1 < n; i++) {
        MreTri t;
        if (mre_setup(poly[0], poly[i], poly[i + 1], depth, mre_cull, id, t) && !mre_small(t)) large++;
    }
    uint next = 0u;
    bool sent = large > 0u && mre_reserve(large, id, next);
    for (int i = 1; i + 1 < n; i++) {
        MreTri t;
        if (!mre_setup(poly[0], poly[i], poly[i + 1], depth, mre_cull, id, t)) continue;
        if (mre_small(t) || !sent) mre_raster_box(t);
        else if (mre_appending()) mre_store_big(next++, t);
    }
}

void main() {
    uint local = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * 64u + gl_LocalInvocationID.x;
    if (local >= mre_total_ids) return;
    uint lo = 0u, hi = mre_object_count - 1u;
    while (lo < hi) {
        uint mid = (lo + hi + 1u) / 2u;
        if (mre_table[mid * MRE_TABLE_WORDS + MRE_TABLE_BASE] <= local) lo = mid;
        else hi = mid - 1u;
    }
    uint row = lo * MRE_TABLE_WORDS;
    mre_id_base = mre_table[row + MRE_TABLE_BASE];
    mre_triangles = mre_table[row + MRE_TABLE_TRIANGLES];
    mre_instance_count = mre_table[row + MRE_TABLE_INSTANCES];
    mre_cull = int(mre_table[row + MRE_TABLE_CULL]);
    mre_vertex_first = mre_table[row + MRE_TABLE_VERTEX];
    mre_index_first = mre_table[row + MRE_TABLE_INDEX];
    mre_instance_first = mre_table[row + MRE_TABLE_INSTANCE];
    local -= mre_id_base;
    if (local >= mre_triangles * mre_instance_count) return;
    uint instance = local / mre_triangles;
    uint tri = local - instance * mre_triangles;
    uint id = mre_id_base + local;
    mat4 tW = mre_instance(instance);
    uint corner = mre_index_first + 3u * tri;
    vec4 c0 = mre_clip_vertex(mre_indices[corner], tW);
    vec4 c1 = mre_clip_vertex(mre_indices[corner + 1u], tW);
    vec4 c2 = mre_clip_vertex(mre_indices[corner + 2u], tW);
    if (!mre_finite(c0) || !mre_finite(c1) || !mre_finite(c2)) return;
    uint o0 = mre_outcode(c0), o1 = mre_outcode(c1), o2 = mre_outcode(c2);
    if ((o0 & o1 & o2) != 0u) return;  // wholly outside one plane
    dvec3 depth;
    if (!mre_depth_plane(c0, c1, c2, depth)) return;
    uint crossed = o0 | o1 | o2;
    if (crossed != 0u) {
        mre_clipped(c0, c1, c2, crossed, depth, id);
        return;
    }
    MreTri t;  // the common case: inside the clip volume and guard band, one triangle
    if (!mre_setup(c0, c1, c2, depth, mre_cull, id, t)) return;
    if (mre_small(t)) {
        mre_raster_box(t);
        return;
    }
    uint first;
    if (!mre_reserve(1u, id, first)) mre_raster_box(t);
    else if (mre_appending()) mre_store_big(first, t);
}
