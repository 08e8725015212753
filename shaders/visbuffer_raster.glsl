// The compute rasteriser's coverage rule and visibility writes (visbuffer_setup.glsl and
// visbuffer_tiles.glsl include it after their #extension lines).
//
// Coverage is the hardware's rule: a pixel is covered where its centre lies inside the
// triangle, vertices snapped to 1/256 pixel (8 sub-pixel bits), and a centre exactly on an edge
// belongs to the triangle only when that edge is a top or a left edge (window coordinates, y up;
// counter-clockwise triangles: left edges run down, top edges run left). Edge functions of
// snapped integer coordinates are exact in double precision (products below 2^47), so two
// triangles sharing an edge compute the same value with opposite signs: no pixel on a shared edge
// is dropped or drawn twice.
//
// MRE_VIS_MODE: 0 one 64-bit atomicMin of depth|id (GL_NV_shader_atomic_int64);
//               1 two passes of 32-bit atomics: mre_vis_pass 0 keeps the nearest depth, 1 the
//                 smallest id at exactly that depth (the same program both times: bit-identical);
//               2 count coverage per pixel (tests: every pixel of a closed surface once);
//               3 the 64-bit write done by plain loads and stores (tests of mode 0's logic on
//                 devices without 64-bit atomics, where no pixel is covered twice).
#include "visbuffer_common.glsl"

#ifndef MRE_VIS_MODE
#define MRE_VIS_MODE 1
#endif

#if MRE_VIS_MODE == 0
layout(std430, binding = MRE_VIS_BINDING) buffer MreVis64 { uint64_t mre_vis64[]; };
#else
layout(std430, binding = MRE_VIS_BINDING) buffer MreVis { uint mre_vis[]; };
#endif

uniform ivec2 mre_size;     // viewport in pixels
uniform int mre_vis_pass;   // mode 1: 0 depth, 1 id

#define MRE_SUBPIXEL 256.0
#define MRE_HALF_PIXEL 128.0

// One triangle ready to rasterise: snapped vertices (1/256 pixel), counter-clockwise, and the plane
// of its NDC depth over NDC x, y (z/w is affine in screen space: the plane of the whole original
// triangle, so the parts a clipped triangle is cut into share it).
struct MreTri {
    dvec2 v[3];
    dvec3 depth;       // z_ndc = dot(depth, (x_ndc, y_ndc, 1))
    double area;       // twice the signed area, > 0
    double bias[3];    // 0 for top-left edges, -1 else: E + bias >= 0 is "covered"
    ivec4 box;         // covered pixel range: x0, y0, x1, y1 (inclusive)
    uint id;
};

bool mre_top_left(dvec2 a, dvec2 b) {
    dvec2 d = b - a;
    return d.y < 0.0lf || (d.y == 0.0lf && d.x < 0.0lf);
}

// The edge function of edge a -> b at a sample point p: > 0 on its left (inside a CCW triangle).
double mre_edge(dvec2 a, dvec2 b, dvec2 p) {
    return (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
}

// Snap a clip-space vertex (inside the guard band, w > 0) to fixed point.
dvec2 mre_snap(vec4 clip) {
    precise vec2 ndc = clip.xy / clip.w;
    precise vec2 window = (ndc * 0.5 + 0.5) * vec2(mre_size) * MRE_SUBPIXEL;
    return dvec2(roundEven(window));
}

// The depth plane of a triangle from its three clip-space vertices (x, y, w as the columns of M:
// for a point of the triangle's plane, z_ndc = z^T M^-1 (x_ndc, y_ndc, 1)); false when its plane
// passes through the eye (it projects to a line).
bool mre_depth_plane(vec4 c0, vec4 c1, vec4 c2, out dvec3 plane) {
    dmat3 m = dmat3(dvec3(c0.xyw), dvec3(c1.xyw), dvec3(c2.xyw));
    double det = determinant(m);
    if (det == 0.0lf) return false;
    precise dvec3 p = dvec3(c0.z, c1.z, c2.z) * inverse(m);
    plane = p;
    return true;
}

// Set a triangle up from three clip-space vertices (inside the clip volume and guard band) and
// its depth plane; false when culled, degenerate or covering no pixel centre. cull: 0 none, 1
// back faces, 2 front faces (front = counter-clockwise).
bool mre_setup(vec4 c0, vec4 c1, vec4 c2, dvec3 depth, int cull, uint id, out MreTri t) {
    dvec2 s[3];
    s[0] = mre_snap(c0);
    s[1] = mre_snap(c1);
    s[2] = mre_snap(c2);
    double area = mre_edge(s[0], s[1], s[2]);
    if (area == 0.0lf) return false;
    bool front = area > 0.0lf;
    if ((cull == 1 && !front) || (cull == 2 && front)) return false;
    t.v[0] = s[0];
    t.v[1] = front ? s[1] : s[2];
    t.v[2] = front ? s[2] : s[1];
    t.depth = depth;
    if (!front) area = -area;
    t.area = area;
    for (int k = 0; k < 3; k++) {
        t.bias[k] = mre_top_left(t.v[(k + 1) % 3], t.v[(k + 2) % 3]) ? 0.0lf : -1.0lf;
    }
    dvec2 lo = min(min(t.v[0], t.v[1]), t.v[2]);
    dvec2 hi = max(max(t.v[0], t.v[1]), t.v[2]);
    // pixel centres (256 p + 128) within [lo, hi]
    ivec2 p0 = ivec2(ceil((lo - MRE_HALF_PIXEL) / MRE_SUBPIXEL));
    ivec2 p1 = ivec2(floor((hi - MRE_HALF_PIXEL) / MRE_SUBPIXEL));
    p0 = max(p0, ivec2(0));
    p1 = min(p1, mre_size - 1);
    t.box = ivec4(p0, p1);
    t.id = id;
    return p0.x <= p1.x && p0.y <= p1.y;
}

dvec2 mre_sample(ivec2 pixel) { return dvec2(pixel) * MRE_SUBPIXEL + MRE_HALF_PIXEL; }

// The three edge functions at a pixel's centre (edge k is opposite vertex k).
dvec3 mre_edges(MreTri t, dvec2 p) {
    return dvec3(mre_edge(t.v[1], t.v[2], p), mre_edge(t.v[2], t.v[0], p), mre_edge(t.v[0], t.v[1], p));
}

bool mre_covered(MreTri t, dvec3 e) {
    return e.x + t.bias[0] >= 0.0lf && e.y + t.bias[1] >= 0.0lf && e.z + t.bias[2] >= 0.0lf;
}

// The window depth at a pixel's centre, as float bits; MRE_VIS_EMPTY on or beyond the far plane
// (a cleared depth of 1 wins there, as the hardware test "<" decides).
uint mre_depth_bits(MreTri t, ivec2 pixel) {
    precise dvec2 ndc = (dvec2(pixel) + 0.5lf) / dvec2(mre_size) * 2.0lf - 1.0lf;
    precise double z = dot(t.depth, dvec3(ndc, 1.0lf));
    float d = clamp(float(z * 0.5lf + 0.5lf), 0.0, 1.0);
    if (d >= 1.0) return MRE_VIS_EMPTY;
    uint bits = floatBitsToUint(d);
    return bits == 0x80000000u ? 0u : bits;  // -0 is 0
}

void mre_vis_write(ivec2 pixel, uint depth, uint id) {
    uint i = uint(pixel.y) * uint(mre_size.x) + uint(pixel.x);
#if MRE_VIS_MODE == 0
    atomicMin(mre_vis64[i], (uint64_t(depth) << 32) | uint64_t(id));
#elif MRE_VIS_MODE == 1
    if (mre_vis_pass == 0) {
        atomicMin(mre_vis[2u * i + 1u], depth);
    } else if (mre_vis[2u * i + 1u] == depth) {
        atomicMin(mre_vis[2u * i], id);
    }
#elif MRE_VIS_MODE == 2
    atomicAdd(mre_vis[2u * i], 1u);
#else
    uint have = mre_vis[2u * i + 1u];
    if (depth < have || (depth == have && id < mre_vis[2u * i])) {
        mre_vis[2u * i] = id;
        mre_vis[2u * i + 1u] = depth;
    }
#endif
}

// Test and write one pixel of a set-up triangle.
void mre_raster_pixel(MreTri t, ivec2 pixel) {
    dvec3 e = mre_edges(t, mre_sample(pixel));
    if (!mre_covered(t, e)) return;
    uint depth = mre_depth_bits(t, pixel);
    if (depth != MRE_VIS_EMPTY) mre_vis_write(pixel, depth, t.id);
}

// Every pixel of the triangle's box, by one invocation (small triangles; the rare overflow): the
// edge functions stepped exactly (integers in doubles), the depth plane stepped per pixel.
void mre_raster_box(MreTri t) {
    dvec3 step_x = dvec3(t.v[1].y - t.v[2].y, t.v[2].y - t.v[0].y, t.v[0].y - t.v[1].y) * MRE_SUBPIXEL;
    dvec3 row = mre_edges(t, mre_sample(t.box.xy));
    dvec3 step_y = dvec3(t.v[2].x - t.v[1].x, t.v[0].x - t.v[2].x, t.v[1].x - t.v[0].x) * MRE_SUBPIXEL;
    for (int y = t.box.y; y <= t.box.w; y++) {
        dvec3 e = row;
        for (int x = t.box.x; x <= t.box.z; x++) {
            if (mre_covered(t, e)) {
                uint depth = mre_depth_bits(t, ivec2(x, y));
                if (depth != MRE_VIS_EMPTY) mre_vis_write(ivec2(x, y), depth, t.id);
            }
            e += step_x;
        }
        row += step_y;
    }
}

// Large triangles travel to the tile stage as MRE_BIG_WORDS uints: snapped vertices, depth plane,
// pixel box, id (the area and edge biases are recomputed from the vertices: exact, so the same).
#define MRE_BIG_BOX 12u
#define MRE_BIG_ID 16u
layout(std430, binding = MRE_BIG_BINDING) buffer MreBig { uint mre_big[]; };

void mre_store_double(uint at, double value) {
    uvec2 bits = unpackDouble2x32(value);
    mre_big[at] = bits.x;
    mre_big[at + 1u] = bits.y;
}

double mre_load_double(uint at) { return packDouble2x32(uvec2(mre_big[at], mre_big[at + 1u])); }

// Components of double vectors are named, never indexed by a loop variable: NVIDIA's compiler
// fails to link a write through a dynamic index into a dvec ("can't find __setVectorIndex").
void mre_store_big(uint k, MreTri t) {
    uint at = k * MRE_BIG_WORDS;
    for (int j = 0; j < 3; j++) {
        mre_big[at + uint(2 * j)] = uint(int(t.v[j].x));
        mre_big[at + uint(2 * j + 1)] = uint(int(t.v[j].y));
    }
    mre_store_double(at + 6u, t.depth.x);
    mre_store_double(at + 8u, t.depth.y);
    mre_store_double(at + 10u, t.depth.z);
    mre_big[at + MRE_BIG_BOX] = uint(t.box.x);
    mre_big[at + MRE_BIG_BOX + 1u] = uint(t.box.y);
    mre_big[at + MRE_BIG_BOX + 2u] = uint(t.box.z);
    mre_big[at + MRE_BIG_BOX + 3u] = uint(t.box.w);
    mre_big[at + MRE_BIG_ID] = t.id;
}

MreTri mre_load_big(uint k) {
    uint at = k * MRE_BIG_WORDS;
    MreTri t;
    for (int j = 0; j < 3; j++) {
        t.v[j] = dvec2(double(int(mre_big[at + uint(2 * j)])), double(int(mre_big[at + uint(2 * j + 1)])));
    }
    t.depth = dvec3(mre_load_double(at + 6u), mre_load_double(at + 8u), mre_load_double(at + 10u));
    t.area = mre_edge(t.v[0], t.v[1], t.v[2]);
    for (int j = 0; j < 3; j++) {
        t.bias[j] = mre_top_left(t.v[(j + 1) % 3], t.v[(j + 2) % 3]) ? 0.0lf : -1.0lf;
    }
    t.box = ivec4(int(mre_big[at + MRE_BIG_BOX]), int(mre_big[at + MRE_BIG_BOX + 1u]),
                  int(mre_big[at + MRE_BIG_BOX + 2u]), int(mre_big[at + MRE_BIG_BOX + 3u]));
    t.id = mre_big[at + MRE_BIG_ID];
    return t;
}
