// Integer hashes for deterministic per-pixel noise (no trigonometric hashes:
// their precision differs between drivers).
uint mre_hash(uint x) {
    x ^= x >> 16; x *= 0x7feb352du;
    x ^= x >> 15; x *= 0x846ca68bu;
    x ^= x >> 16;
    return x;
}

uint mre_hash(uvec2 v) { return mre_hash(v.x ^ mre_hash(v.y)); }

// Uniform in [0, 1).
float mre_random(uvec2 v, uint seed) { return float(mre_hash(v ^ uvec2(seed * 0x9e3779b9u)) >> 8) / 16777216.0; }
