// The visibility buffer (FillFront's compute raster): per pixel two uints,
//   [2 i]     the id of the visible triangle: an object's base + instance * triangles + triangle
//             (MRE_VIS_EMPTY where nothing is drawn), so that draw order breaks depth ties as the
//             hardware depth test "<" does: the earlier draw keeps the pixel;
//   [2 i + 1] the window depth's float bits (depth in [0, 1): its bits order like the floats).
// Little-endian, the pair is one uint64 (depth << 32 | id): a 64-bit atomicMin keeps the nearest
// surface and, at equal depth, the smallest id. Pixel i = y * width + x, y = 0 the bottom row
// (GL window coordinates, as textures store it).
//
// Storage buffer bindings shared by the raster and resolve stages:
#define MRE_VIS_BINDING 0        // the visibility buffer
#define MRE_STATE_BINDING 1      // counters and indirect dispatch arguments (visbuffer.py: STATE_*)
#define MRE_BIG_BINDING 2        // large (sub-)triangles left to the tile stage, MRE_BIG_WORDS uints each
#define MRE_PREFIX_BINDING 3     // per large triangle: the first tile-stage work group it owns
#define MRE_VERTEX_BINDING 4     // the mesh's interleaved vertices: position, normal, uv (8 floats)
#define MRE_INDEX_BINDING 5      // its triangles (3 uints)
#define MRE_INSTANCE_BINDING 6   // its instances: tW (16 floats, column-major) + normal matrix (9)
#define MRE_OBJECT_BINDING 7     // per object: MRE_OBJECT_WORDS uints (visbuffer.py: OBJECT_*)
#define MRE_OBJECT_TILE_BINDING 8  // per object, the 8x8 resolve tiles where it is visible
#define MRE_OVERFLOW_BINDING 9   // two-pass scheme: one bit per triangle whose large parts did not fit
#define MRE_TABLE_BINDING 10     // one setup dispatch for every object: per object MRE_TABLE_WORDS uints
#define MRE_MATERIAL_BINDING 11  // the resolve: per object its material, MRE_MATERIAL_FLOATS floats

#define MRE_VIS_EMPTY 0xFFFFFFFFu
#define MRE_BIG_WORDS 20u
#define MRE_OBJECT_WORDS 8u
#define MRE_GROUPS_X 32768u      // indirect dispatches lay their groups out as (32768, n) rows

// state words
#define MRE_STATE_BIG 0u         // large triangles appended
#define MRE_STATE_TILES_ARGS 4u  // tile-stage dispatch (x, y, z)
#define MRE_STATE_TILES 7u       // tile-stage work groups in all

// object words
#define MRE_OBJECT_BASE 0u       // first id (the next object's base ends it; a sentinel follows the last)
#define MRE_OBJECT_COUNT 1u      // resolve tiles holding the object
#define MRE_OBJECT_OFFSET 2u     // where its tiles start in the tile list
#define MRE_OBJECT_CURSOR 3u     // filling the list
#define MRE_OBJECT_ARGS 4u       // its resolve dispatch (x, y, z)
#define MRE_OBJECT_GROUP 7u      // the first object of its resolve group: whose row counts, lists
                                 // and dispatches the group's tiles (objects of one material program,
                                 // textures and uniforms resolve in one dispatch)

// material floats (the resolve's per-object uniforms): cAmb, cSpc, (lPower, GI, doubleSided,
// alphaCutoff), cPbr, (cEmi, normalScale), then tTex's three columns, each padded to a vec4
#define MRE_MATERIAL_FLOATS 32u

// table words (one setup dispatch for every object)
#define MRE_TABLE_WORDS 8u
#define MRE_TABLE_BASE 0u        // first id
#define MRE_TABLE_TRIANGLES 1u   // triangles of its mesh
#define MRE_TABLE_INSTANCES 2u   // instances
#define MRE_TABLE_CULL 3u        // 0 none, 1 back, 2 front
#define MRE_TABLE_VERTEX 4u      // its mesh's first vertex in the shared vertices
#define MRE_TABLE_INDEX 5u       // its mesh's first index in the shared indices
#define MRE_TABLE_INSTANCE 6u    // its first instance in the shared instances

#define MRE_RESOLVE_TILE 8       // resolve tiles are 8 x 8 pixels
#define MRE_RASTER_TILE 16       // tile-stage work groups are 16 x 16 pixels

// the linear index of this work group in a (MRE_GROUPS_X, n) layout
uint mre_group_index() { return gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x; }

// (x, y, 1) work groups covering n in rows of at most MRE_GROUPS_X
uvec3 mre_group_args(uint n) {
    return n <= MRE_GROUPS_X ? uvec3(n, n > 0u ? 1u : 0u, 1u) : uvec3(MRE_GROUPS_X, (n + MRE_GROUPS_X - 1u) / MRE_GROUPS_X, 1u);
}
