// DoF gather at the setup's resolution: `samples` taps on a golden-angle spiral over a disc
// of radius R = max(own |CoC|, the largest near CoC around), split into two layers:
// - background (o0), from the taps outside the near field: taps behind this pixel are seen
//   only through its own blur (a sharp pixel takes none of a blurred background), taps in
//   front of it scatter over it by their own CoC (coverage over it, energy-weighted by
//   1 / CoC^2) and are laid over the rest. For a pixel in the near field it is the
//   background the foreground hides, filled from around. alpha = the pixel's own CoC, for
//   the composite's depth-aware upsampling.
// - near field (o1, premultiplied): near taps whose disc reaches this pixel, each spreading
//   its colour over its own disc (weight 1 / CoC^2), alpha = the coverage.
uniform sampler2D setup;     // rgb colour, a = signed CoC in setup pixels
uniform sampler2D tiles;     // r = the largest near CoC radius around the tile
uniform int samples;
uniform int tile;
uniform float maxRadiusG;    // max_radius in setup pixels

const float DOF_GOLDEN = 2.39996322972865;   // the golden angle (radians)
const float DOF_NEAR = 1.0;                  // CoC below -DOF_NEAR: the near field

void mre_pixel(ivec2 pixel, out vec4 background, out vec4 near) {
    vec4 centre = texelFetch(setup, pixel, 0);
    float own = centre.a;
    float radius = min(max(abs(own), texelFetch(tiles, pixel / tile, 0).r), maxRadiusG);
    near = vec4(0.0);
    background = vec4(centre.rgb, own);
    if (radius < 0.5) return;
    bool inNear = own < -DOF_NEAR;
    ivec2 last = textureSize(setup, 0) - 1;
    float bgWeight = inNear ? 0.0 : 1.0;
    vec3 bgSum = bgWeight * centre.rgb;
    vec3 fgSum = vec3(0.0), nearSum = vec3(0.0);
    float fgWeight = 0.0, nearWeight = 0.0;
    vec2 dir = vec2(1.0, 0.0);
    vec2 turn = vec2(cos(DOF_GOLDEN), sin(DOF_GOLDEN));
    for (int i = 0; i < samples; ++i) {
        float r = radius * sqrt((float(i) + 0.5) / float(samples));
        vec4 s = texelFetch(setup, clamp(pixel + ivec2(floor(dir * r + 0.5)), ivec2(0), last), 0);
        dir = vec2(dir.x * turn.x - dir.y * turn.y, dir.x * turn.y + dir.y * turn.x);
        if (s.a < -DOF_NEAR) {                 // the near field: its own layer
            float w = clamp(-s.a - r + 0.5, 0.0, 1.0) / max(s.a * s.a, 1.0);
            nearSum += w * s.rgb;
            nearWeight += w;
        } else if (inNear) {                   // what the foreground hides: filled from around
            bgSum += s.rgb;
            bgWeight += 1.0;
        } else if (s.a < own) {                // in front of this pixel: scatters over it
            float w = clamp(abs(s.a) - r + 0.5, 0.0, 1.0) / max(s.a * s.a, 1.0);
            fgSum += w * s.rgb;
            fgWeight += w;
        } else {                               // behind it: seen through its own blur only
            float w = clamp(abs(own) - r + 0.5, 0.0, 1.0);
            bgSum += w * s.rgb;
            bgWeight += w;
        }
    }
    float area = radius * radius / float(samples);   // the disc's area per tap, over pi
    if (bgWeight > 0.0) background.rgb = bgSum / bgWeight;
    if (fgWeight > 0.0) background.rgb = mix(background.rgb, fgSum / fgWeight, min(fgWeight * area, 1.0));
    float coverage = min(nearWeight * area, 1.0);
    if (nearWeight > 0.0) near = vec4(nearSum / nearWeight * coverage, coverage);
}
