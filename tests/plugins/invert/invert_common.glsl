vec3 invert_rgb(vec3 c) { return vec3(1.0) - c; }
