// Benchmark pass: a TAPS-tap gather along a line (what blurs and SSAO do per pixel).
uniform sampler2D src;

vec4 mre_pixel(ivec2 pixel) {
    vec2 uv = mre_uv(pixel);
    vec2 texel = 1.0 / vec2(textureSize(src, 0));
    vec4 sum = vec4(0.0);
    for (int i = 0; i < TAPS; ++i) {
        float t = float(i) - float(TAPS - 1) * 0.5;
        sum += textureLod(src, uv + texel * vec2(t, 0.37 * t), 0.0);
    }
    return sum / float(TAPS);
}
