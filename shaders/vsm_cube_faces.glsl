#version 400
// VSMShadowMap, a cube map in one pass: the geometry stage sends each triangle to the six faces
// (one invocation each), maps the face's clip space into its tile of the 3 x 2 atlas (face k at
// tile (k % 3, k / 3), row 0 at the bottom) and clips it to the tile with four clip distances,
// so the atlas holds exactly what six separate face renders would. Triangles wholly outside a
// face's frustum are dropped there. The vertex stage (front.glsl, MRE_GEOMETRY_FOLLOWS) hands
// on light-relative world coordinates (tV is the identity).
layout(triangles, invocations = 6) in;
layout(triangle_strip, max_vertices = 3) out;

uniform mat3 faceRotations[6];  // light-relative world -> face view
uniform mat4 tP;                // a face's (guard-widened) projection

in vec3 mre_vs_PosWV[];
in vec3 mre_vs_NormWV[];
in vec2 mre_vs_TexCd[];
flat in vec4 mre_vs_mAmb[];
flat in vec4 mre_vs_mSpc[];
flat in vec3 mre_vs_mParams[];

out vec3 PosWV;
out vec3 NormWV;
out vec2 TexCd;
flat out vec4 mre_mAmb;
flat out vec4 mre_mSpc;
flat out vec3 mre_mParams;

void main() {
    int face = gl_InvocationID;
    mat3 rotation = faceRotations[face];
    vec4 clip[3];
    vec3 view[3];
    bvec4 outside = bvec4(true);
    for (int i = 0; i < 3; ++i) {
        view[i] = rotation * mre_vs_PosWV[i];
        clip[i] = tP * vec4(view[i], 1.0);
        vec4 d = vec4(clip[i].w + clip[i].x, clip[i].w - clip[i].x, clip[i].w + clip[i].y, clip[i].w - clip[i].y);
        outside = bvec4(ivec4(outside) * ivec4(lessThan(d, vec4(0.0))));
    }
    if (any(outside)) return;
    vec2 tile = vec2(float(face % 3), float(face / 3));
    for (int i = 0; i < 3; ++i) {
        vec4 c = clip[i];
        gl_Position = vec4(c.x / 3.0 + c.w * (2.0 * tile.x - 2.0) / 3.0, c.y / 2.0 + c.w * (tile.y - 0.5), c.z, c.w);
        gl_ClipDistance[0] = c.w + c.x;
        gl_ClipDistance[1] = c.w - c.x;
        gl_ClipDistance[2] = c.w + c.y;
        gl_ClipDistance[3] = c.w - c.y;
        PosWV = view[i];
        NormWV = rotation * mre_vs_NormWV[i];
        TexCd = mre_vs_TexCd[i];
        mre_mAmb = mre_vs_mAmb[i];
        mre_mSpc = mre_vs_mSpc[i];
        mre_mParams = mre_vs_mParams[i];
        EmitVertex();
    }
    EndPrimitive();
}
