// Shared by the SSAO passes: the G-buffer, projection to pixels, the interleave pattern.
uniform sampler2D positions;   // FillFront position: view-space xyz, w = 1 on geometry
uniform sampler2D normals;     // FillFront normal: view-space normal, alpha = GI flag
uniform mat4 tP;               // the camera's projection (view -> clip)
uniform int scale;             // 1: full resolution, 2: half

const float MRE_PI = 3.14159265358979;

ivec2 ssao_full_size() { return textureSize(positions, 0); }

// pixel coordinates (full resolution, not rounded) of a view-space point
vec2 ssao_project(vec3 view) {
    vec4 clip = tP * vec4(view, 1.0);
    return (clip.xy / clip.w * 0.5 + 0.5) * vec2(ssao_full_size());
}

// the view-space direction of the camera ray through a (sub-)pixel position
vec3 ssao_ray(vec2 px) {
    vec2 ndc = px / vec2(ssao_full_size()) * 2.0 - 1.0;
    return vec3((ndc.x + tP[2][0]) / tP[0][0], (ndc.y + tP[2][1]) / tP[1][1], -1.0);
}

// The surface the depth buffer shows at sub-pixel position px, as the point where the ray
// through px meets the tangent plane of the texel there: independent of the pixel grid,
// which matters at grazing angles where neighbouring texel centres lie far apart in depth.
vec3 ssao_surface(vec2 px, vec4 texelPosition) {
    vec3 n = texelFetch(normals, ivec2(px), 0).xyz;
    vec3 r = ssao_ray(px);
    float denom = dot(r, n);
    return abs(denom) > 1e-30 ? r * (dot(texelPosition.xyz, n) / denom) : texelPosition.xyz;
}

bool ssao_on_screen(vec2 px) {
    return all(greaterThanEqual(px, vec2(0.0))) && all(lessThan(px, vec2(ssao_full_size())));
}

// the full-resolution texel an AO pixel stands for
ivec2 ssao_source(ivec2 pixel) { return min(pixel * scale, ssao_full_size() - 1); }

// The AO size (full or half resolution) and the layout of the technique passes' output.
// Deinterleaved (the default): the raw texture holds 4 x 4 blocks, block (i, j) the AO
// pixels whose interleave phase is (i, j), so neighbouring threads take the same sample
// directions and offsets and their fetches stay together in the caches, whatever the image
// width (with pixel-interleaved threads a warp fetches along up to 16 directions at once).
ivec2 ssao_ao_size() { return (ssao_full_size() + scale - 1) / scale; }

ivec2 ssao_block() { return (ssao_ao_size() + 3) / 4; }

// the AO pixel a technique pass computes for its output texel (inverse of ssao_raw_texel)
ivec2 ssao_ao_pixel(ivec2 texel) {
#ifdef MRE_SSAO_DEINTERLEAVED
    ivec2 block = ssao_block();
    ivec2 phase = texel / block;
    return (texel - phase * block) * 4 + phase;
#else
    return texel;
#endif
}

// where the technique passes stored an AO pixel's result
ivec2 ssao_raw_texel(ivec2 pixel) {
#ifdef MRE_SSAO_DEINTERLEAVED
    return (pixel & 3) * ssao_block() + (pixel >> 2);
#else
    return pixel;
#endif
}

// a 4x4 interleave pattern: 16 different offsets in [0, 1), blurred away afterwards
float ssao_interleave(ivec2 pixel) {
    const float order[16] = float[16](0.0, 8.0, 2.0, 10.0, 12.0, 4.0, 14.0, 6.0,
                                      3.0, 11.0, 1.0, 9.0, 15.0, 7.0, 13.0, 5.0);
    return (order[(pixel.x & 3) + 4 * (pixel.y & 3)] + 0.5) / 16.0;
}

// the user's shaping of raw AO: 1 - intensity * (1 - ao), raised to a power
uniform float intensity;
uniform float power;
float ssao_shape(float a) { return pow(clamp(1.0 - intensity * (1.0 - clamp(a, 0.0, 1.0)), 0.0, 1.0), power); }

// The technique passes write (ao, view-space z, octahedral normal) per AO pixel, so that
// the blur reads one texel per tap; z = 0 marks inactive pixels.
vec2 ssao_encode_normal(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 e = n.xy;
    if (n.z < 0.0) e = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return e;
}

vec3 ssao_decode_normal(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) n.xy = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    return normalize(n);
}

vec4 ssao_result(float ao, vec4 position, vec3 normal) {
    return vec4(ao, position.z, ssao_encode_normal(normal));
}

// 1 where the pixel takes part in SSAO: geometry with the GI flag on and a usable normal
// (NaN or infinite positions and normals count as inactive: garbage must not spread)
bool ssao_active(vec4 position, vec4 normal) {
    return position.w > 0.0 && normal.a > 0.0 && dot(normal.xyz, normal.xyz) > 1e-12
        && !any(isnan(position.xyz)) && !any(isinf(position.xyz)) && !any(isnan(normal.xyz));
}

// The G-buffer at a full-resolution texel: false where SSAO does not apply.
bool ssao_load(ivec2 texel, out vec4 position, out vec3 normal) {
    position = texelFetch(positions, texel, 0);
    vec4 n = texelFetch(normals, texel, 0);
    normal = vec3(0.0, 0.0, 1.0);
    if (!ssao_active(position, n)) return false;
    normal = normalize(n.xyz);
    return true;
}

// the occlusion radius in pixels at a view-space depth
float ssao_pixels(float radius, float z) {
    return radius * tP[1][1] * 0.5 * float(ssao_full_size().y) / max(-z, 1e-30);
}
