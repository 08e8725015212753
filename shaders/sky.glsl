// Cubemap, source "sky": radiance of a horizon -> zenith gradient, a flat ground below the
// horizon and a sun disc (edge smoothed over a tenth of its radius), into the face atlas.
#include "cube_faces.glsl"
uniform int faceSize;
uniform vec3 zenith;
uniform vec3 horizon;
uniform vec3 ground;
uniform vec3 toSun;        // unit, towards the sun
uniform vec3 sunRadiance;  // colour x intensity
uniform float sunRadius;   // degrees
uniform float exponent;
uniform float intensity;

vec4 mre_pixel(ivec2 pixel) {
    vec3 d = cube_direction(pixel.y / faceSize, cube_coords(pixel, faceSize));
    vec3 sky = horizon + (zenith - horizon) * pow(clamp(d.y, 0.0, 1.0), exponent);
    vec3 radiance = d.y >= 0.0 ? sky : ground;
    float angle = degrees(acos(clamp(dot(d, toSun), -1.0, 1.0)));
    float disc = clamp((sunRadius - angle) / (0.1 * sunRadius) + 0.5, 0.0, 1.0);
    radiance = (radiance + disc * sunRadiance) * intensity;
    return vec4(clamp(radiance, 0.0, 65504.0), 1.0);  // stored as half floats
}
