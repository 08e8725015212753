#version 430
// The display transform of 8-bit outputs, on the GPU: a texture in, the bytes of a PNG's
// pixels out (top row first, channels interleaved, OUT_CHANNELS = 1, 3 or 4 of them, each
// row padded to whole words) in a storage buffer that is then read back: 4x (RGBA16F) to
// 8x (RGBA32F) fewer bytes than the texture itself. The rules of the CPU reference
// (mre_graph/imageio.py to_8bit), bit for bit up to float32 rounding:
//   colour channels mapped from their value range (remap), NaN -> 0, +inf -> 1, -inf -> 0,
//   clamp to [0, 1], sRGB-encode colour channels of
//   linear images (never alpha), then the frame's dither: TPDF noise and round half to even
//   from 1 to 254, stochastic rounding within a step of either end (unbiased up to 0 and 255).
// One invocation writes one word (4 bytes, which may span pixels) of one row; the channel
// count is a compile-time constant, so no invocation divides by a variable (software
// rasterisers divide lane by lane). The word after the rows gets bit 0 set when a kept
// alpha channel has a pixel below 1 (or NaN): a PNG drops an alpha that is opaque everywhere.
#ifndef OUT_CHANNELS
#define OUT_CHANNELS 4
#endif
layout(local_size_x = 8, local_size_y = 8) in;

uniform sampler2D src;
uniform ivec2 size;          // texture width, height
uniform int src_channels;    // the texture's components: 1, 2 or 4
uniform uint row_words;      // words per row: ceil(width * OUT_CHANNELS / 4)
uniform bool linear_input;   // sRGB-encode colour (else the values are display or data values)
uniform bool dither;
uniform uint frame_seed;     // pcg(frame), as imageio.dither_noise
uniform vec2 remap;          // colour channels become (v - remap.x) * remap.y first (a normal's -1..1 to 0..1)

layout(std430, binding = 0) buffer Encoded { uint data[]; };

// PCG-RXS-M-XS (Jarzynski and Olano 2020), as imageio._pcg.
uint pcg(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

#include "finite.glsl"

// The dither's per-pixel hash; each channel's is one more hash of it, split into two 16-bit
// uniforms in [0, 1) (exact: multiples of 2^-16). As imageio.dither_uniforms, bit for bit.
uint pixel_hash(uint x, uint y) { return pcg(x + pcg(y + frame_seed)); }

vec2 dither_uniforms(uint hash, uint c) {
    uint h = pcg(hash + c * 0x9E3779B9u);
    return vec2(float(h >> 16u), float(h & 0xFFFFu)) * (1.0 / 65536.0);
}

float srgb(float v) { return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055; }

// One channel's byte; alpha is never sRGB-encoded.
uint quantise(float v, bool alpha, uint hash, uint c) {
    if (!alpha) v = (v - remap.x) * remap.y;
    v = mre_is_nan(v) ? 0.0 : clamp(v, 0.0, 1.0);
    if (linear_input && !alpha) v = srgb(v);
    float scaled = v * 255.0;
    if (dither) {  // as imageio.dither_round
        vec2 u = dither_uniforms(hash, c);
        if (scaled < 1.0 || scaled > 254.0) return uint(floor(scaled + u.x));
        scaled += u.x - u.y;
    }
    return uint(clamp(roundEven(scaled), 0.0, 255.0));
}

vec4 fetch(uint x, uint y) {  // top row first; GL stores the bottom row first
    vec4 texel = texelFetch(src, ivec2(int(x), size.y - 1 - int(y)), 0);
    return src_channels == 2 ? vec4(texel.rg, 0.0, 0.0) : texel;  // two channels: blue is 0
}

void main() {
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= row_words || id.y >= uint(size.y)) return;
    uint y = id.y;
    uint row_bytes = uint(size.x) * uint(OUT_CHANNELS);
    uint first = id.x * 4u;
    uint bytes4 = 0u;
    bool translucent = false;
#if OUT_CHANNELS == 4
    vec4 v = fetch(id.x, y);
    uint hash = dither ? pixel_hash(id.x, y) : 0u;
    translucent = mre_is_nan(v.a) || v.a < 1.0;
    bytes4 = quantise(v.r, false, hash, 0u) | (quantise(v.g, false, hash, 1u) << 8u)
           | (quantise(v.b, false, hash, 2u) << 16u) | (quantise(v.a, true, hash, 3u) << 24u);
#else
    uint x = first / uint(OUT_CHANNELS);
    uint c = first - x * uint(OUT_CHANNELS);
    vec4 texel = fetch(x, y);
    uint hash = dither ? pixel_hash(x, y) : 0u;
    for (uint k = 0u; k < 4u && first + k < row_bytes; ++k) {
        bytes4 |= quantise(texel[int(c)], false, hash, c) << (8u * k);
        if (++c == uint(OUT_CHANNELS)) {  // the next byte starts the next pixel
            c = 0u;
            ++x;
            if (k < 3u && first + k + 1u < row_bytes) {
                texel = fetch(x, y);
                if (dither) hash = pixel_hash(x, y);
            }
        }
    }
#endif
    data[y * row_words + id.x] = bytes4;
    uint flag = uint(size.y) * row_words;
    if (translucent && data[flag] == 0u) atomicOr(data[flag], 1u);  // read first: atomics serialise
}
