// Vignette: each pixel moves towards a tint by its distance from the image centre.
uniform sampler2D src;
uniform float amount;     // 0..1
uniform float radius;     // where the falloff starts, in r
uniform float softness;   // width of the falloff (> 0)
uniform float roundness;  // 1: circle in pixels, 0: the frame's ellipse
uniform vec3 tint;

vec4 mre_pixel(ivec2 pixel) {
    vec4 c = texelFetch(src, pixel, 0);
    vec2 half_size = 0.5 * vec2(mre_size);
    vec2 offset = vec2(pixel) + 0.5 - half_size;
    vec2 q = mix(offset / half_size, offset / min(half_size.x, half_size.y), roundness);
    float w = amount * smoothstep(radius, radius + softness, length(q));
    return vec4(mix(c.rgb, tint, w), c.a);
}
