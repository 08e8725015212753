#version 430
// The display transform of 8-bit outputs, on the GPU: a texture in, the bytes of a PNG's
// pixels out (top row first, channels interleaved, OUT_CHANNELS = 1, 3 or 4 of them, each
// row padded to whole words) in a storage buffer that is then read back: 4x (RGBA16F) to
// 8x (RGBA32F) fewer bytes than the texture itself. The rules of the CPU reference
// (mre_graph/imageio.py to_8bit), bit for bit up to float32 rounding:
//   colour channels mapped from their value range (mre_enc_remap), NaN -> 0, +inf -> 1, -inf -> 0,
//   clamp to [0, 1], sRGB-encode colour channels of
//   linear images (never alpha), then the frame's dither: TPDF noise and round half to even
//   from 1 to 254, stochastic rounding within a step of either end (unbiased up to 0 and 255).
// One invocation writes one word (4 bytes, which may span pixels) of one row; the channel
// count is a compile-time constant, so no invocation divides by a variable (software
// rasterisers divide lane by lane). The word after the rows gets bit 0 set when a kept
// alpha channel has a pixel below 1 (or NaN): a PNG drops an alpha that is opaque everywhere.
// With MRE_ENCODE_PASS, a full-screen pass (gl/passes.py: its mre_pixel, compiled in before
// this file) computes each pixel here instead of a texture holding it: a node's last pass
// folded into the encode, one pass and one full-size texture write less. This file's own
// names begin with mre_enc_ so that they cannot clash with the pass's.
#ifndef OUT_CHANNELS
#define OUT_CHANNELS 4
#endif
layout(local_size_x = 8, local_size_y = 8) in;

#ifndef MRE_ENCODE_PASS
uniform sampler2D mre_enc_src;
#endif
uniform ivec2 mre_enc_size;  // texture width, height
uniform int mre_enc_src_channels;  // the texture's components: 1, 2 or 4
uniform uint mre_enc_row_words;   // words per row: ceil(width * OUT_CHANNELS / 4)
uniform bool mre_enc_linear;      // sRGB-encode colour (else the values are display or data values)
uniform bool mre_enc_dither;
uniform uint mre_enc_frame_seed;  // pcg(frame), as imageio.dither_noise
uniform vec2 mre_enc_remap;       // colour channels become (v - remap.x) * remap.y first (a normal's -1..1 to 0..1)

layout(std430, binding = 0) buffer MreEncoded { uint mre_enc_data[]; };

// PCG-RXS-M-XS (Jarzynski and Olano 2020), as imageio._pcg.
uint mre_enc_pcg(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

#include "finite.glsl"

// The dither's per-pixel hash; each channel's is one more hash of it, split into two 16-bit
// uniforms in [0, 1) (exact: multiples of 2^-16). As imageio.dither_uniforms, bit for bit.
uint mre_enc_pixel_hash(uint x, uint y) { return mre_enc_pcg(x + mre_enc_pcg(y + mre_enc_frame_seed)); }

vec2 mre_enc_dither_uniforms(uint hash, uint c) {
    uint h = mre_enc_pcg(hash + c * 0x9E3779B9u);
    return vec2(float(h >> 16u), float(h & 0xFFFFu)) * (1.0 / 65536.0);
}

float mre_enc_srgb(float v) { return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055; }

// One channel's byte; alpha is never sRGB-encoded.
uint mre_enc_quantise(float v, bool alpha, uint hash, uint c) {
    if (!alpha) v = (v - mre_enc_remap.x) * mre_enc_remap.y;
    v = mre_is_nan(v) ? 0.0 : clamp(v, 0.0, 1.0);
    if (mre_enc_linear && !alpha) v = mre_enc_srgb(v);
    float scaled = v * 255.0;
    if (mre_enc_dither) {  // as imageio.dither_round
        vec2 u = mre_enc_dither_uniforms(hash, c);
        if (scaled < 1.0 || scaled > 254.0) return uint(floor(scaled + u.x));
        scaled += u.x - u.y;
    }
    return uint(clamp(roundEven(scaled), 0.0, 255.0));
}

vec4 mre_enc_fetch(uint x, uint y) {  // top row first; GL stores the bottom row first
    ivec2 pixel = ivec2(int(x), mre_enc_size.y - 1 - int(y));
#ifdef MRE_ENCODE_PASS
    vec4 texel = mre_pixel(pixel);
#else
    vec4 texel = texelFetch(mre_enc_src, pixel, 0);
#endif
    return mre_enc_src_channels == 2 ? vec4(texel.rg, 0.0, 0.0) : texel;  // two channels: blue is 0
}

void main() {
    uvec2 id = gl_GlobalInvocationID.xy;
    if (id.x >= mre_enc_row_words || id.y >= uint(mre_enc_size.y)) return;
    uint y = id.y;
    uint row_bytes = uint(mre_enc_size.x) * uint(OUT_CHANNELS);
    uint first = id.x * 4u;
    uint bytes4 = 0u;
    bool translucent = false;
#if OUT_CHANNELS == 4
    vec4 v = mre_enc_fetch(id.x, y);
    uint hash = mre_enc_dither ? mre_enc_pixel_hash(id.x, y) : 0u;
    translucent = mre_is_nan(v.a) || v.a < 1.0;
    bytes4 = mre_enc_quantise(v.r, false, hash, 0u) | (mre_enc_quantise(v.g, false, hash, 1u) << 8u)
           | (mre_enc_quantise(v.b, false, hash, 2u) << 16u) | (mre_enc_quantise(v.a, true, hash, 3u) << 24u);
#else
    uint x = first / uint(OUT_CHANNELS);
    uint c = first - x * uint(OUT_CHANNELS);
    vec4 texel = mre_enc_fetch(x, y);
    uint hash = mre_enc_dither ? mre_enc_pixel_hash(x, y) : 0u;
    for (uint k = 0u; k < 4u && first + k < row_bytes; ++k) {
        bytes4 |= mre_enc_quantise(texel[int(c)], false, hash, c) << (8u * k);
        if (++c == uint(OUT_CHANNELS)) {  // the next byte starts the next pixel
            c = 0u;
            ++x;
            if (k < 3u && first + k + 1u < row_bytes) {
                texel = mre_enc_fetch(x, y);
                if (mre_enc_dither) hash = mre_enc_pixel_hash(x, y);
            }
        }
    }
#endif
    mre_enc_data[y * mre_enc_row_words + id.x] = bytes4;
    uint flag = uint(mre_enc_size.y) * mre_enc_row_words;
    if (translucent && mre_enc_data[flag] == 0u) atomicOr(mre_enc_data[flag], 1u);  // read first: atomics serialise
}
