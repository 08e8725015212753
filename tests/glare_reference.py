"""Float64 NumPy reference of the Glare node: each pass of its plan, written independently of the GLSL.

Images are (height, width, 3) float64 in GL orientation (row 0 at the bottom), as the
passes see them; :func:`reference_glare` takes and returns top-row-first arrays.
"""
from __future__ import annotations

import numpy as np

LAST_PASS = "glare_composite.glsl"


def bright(c: np.ndarray, threshold: float, knee: float, ceiling: float) -> np.ndarray:
    """The bright part of each pixel (non-finite pixels give 0), as the issue defines it."""
    c = np.where(np.isfinite(c).all(axis=-1, keepdims=True), c, 0.0)
    c = np.maximum(c, 0.0)
    b = c.max(axis=-1, keepdims=True)
    scale = np.where(b > ceiling, ceiling / np.maximum(b, 1e-300), 1.0)
    c, b = c * scale, np.minimum(b, ceiling)
    soft = np.clip(b - threshold + knee, 0.0, 2.0 * knee)
    soft = soft * soft / (4.0 * knee) if knee > 0 else np.zeros_like(b)
    above = np.maximum(soft, b - threshold)
    return np.where(b > 0, c * above / np.where(b > 0, b, 1.0), 0.0)


def tent_decimate(img: np.ndarray, factor: int, out_size: tuple[int, int]) -> np.ndarray:
    """Tent of half-width ``factor`` at every ``factor``-th texel, edges replicated, both axes."""
    offsets = np.arange(2 * factor) - factor // 2
    weights = (factor - np.abs(np.arange(2 * factor) + 0.5 - factor)) / factor ** 2
    for axis, n in ((1, out_size[0]), (0, out_size[1])):
        index = np.clip(np.arange(n)[:, None] * factor + offsets[None, :], 0, img.shape[axis] - 1)
        taken = np.take(img, index, axis=axis)  # axis -> (n, 2 factor)
        img = np.tensordot(taken, weights, axes=([axis + 1], [0]))
    return img


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear lookup at texel coordinates (u, v) (texel corners at integers), clamped to the edge."""
    h, w = img.shape[:2]
    x, y = u - 0.5, v - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[..., None], (y - y0)[..., None]
    xi = [np.clip(x0 + d, 0, w - 1).astype(int) for d in (0, 1)]
    yi = [np.clip(y0 + d, 0, h - 1).astype(int) for d in (0, 1)]
    return ((1 - fy) * ((1 - fx) * img[yi[0], xi[0]] + fx * img[yi[0], xi[1]])
            + fy * ((1 - fx) * img[yi[1], xi[0]] + fx * img[yi[1], xi[1]]))


def _centres(size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    v, u = np.mgrid[0:size[1], 0:size[0]].astype(np.float64)
    return u + 0.5, v + 0.5


def down(src: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    u, v = _centres(size)
    return 0.25 * sum(bilinear(src, 2 * u + dx, 2 * v + dy) for dx in (-0.75, 0.75) for dy in (-0.75, 0.75))


def up(fine: np.ndarray, coarse: np.ndarray, radius: float) -> np.ndarray:
    u, v = _centres((fine.shape[1], fine.shape[0]))
    tent = sum((2 - abs(i)) * (2 - abs(j)) * bilinear(coarse, u / 2 + i, v / 2 + j)
               for i in (-1, 0, 1) for j in (-1, 0, 1)) / 16.0
    return (1 - radius) * fine + radius * tent


def ray(src: np.ndarray, size: tuple[int, int], step: np.ndarray, samples: int, decay: float) -> np.ndarray:
    """A one-sided exponential ray: sum over t of decay^t src(p - t step), normalised."""
    u, v = _centres(size)
    weights = decay ** np.arange(samples)
    total = sum(w * bilinear(src, u - t * step[0], v - t * step[1]) for t, w in enumerate(weights))
    return total / weights.sum()


def run_pass(p, textures: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One pass of a Glare plan on float64 images (GL orientation); returns its targets."""
    size, uni, defs = p.size, p.uniforms, p.defines
    src = textures.get(p.inputs.get("src"))
    if p.shader == "glare_bright.glsl":
        b = bright(src, uni["threshold"], uni["knee"], uni["ceiling"])
        out = tent_decimate(b, defs["FACTOR"], size)
    elif p.shader == "glare_down.glsl":
        out = down(src, size)
    elif p.shader == "glare_up.glsl":
        out = up(textures[p.inputs["fine"]], textures[p.inputs["coarse"]], uni["radius"])
    elif p.shader == "glare_streak.glsl":
        n, count = defs["SAMPLES"], defs["COUNT"]
        dirs = np.asarray(uni["directions"], np.float64)
        if defs["STAGE"] == 1:
            level_size = (size[0], size[1] // count)
            out = np.concatenate([ray(src, level_size, d * uni["spacing"], n, uni["decay"]) for d in dirs], axis=0)
        else:
            h = src.shape[0] // count
            out = sum(ray(src[k * h:(k + 1) * h], size, d * uni["spacing"] * n, n, uni["decay"])
                      for k, d in enumerate(dirs)) / count
    elif p.shader == LAST_PASS:
        u, v = _centres(size)
        bloom = textures[p.inputs["bloom"]]
        light = np.asarray(uni["bloomGain"]) * bilinear(bloom, u / uni["bloomScale"], v / uni["bloomScale"])
        if defs["HAS_STREAKS"]:
            streaks = textures[p.inputs["streaks"]]
            light = light + np.asarray(uni["streakGain"]) * bilinear(streaks, u / uni["streakScale"],
                                                                   v / uni["streakScale"])
        return {"output": src + light, "glare": light}
    else:
        raise ValueError(p.shader)
    return {p.targets[0]: out}


def reference_glare(image: np.ndarray, plan, storage=None) -> dict[str, np.ndarray]:
    """Run a Glare plan on an RGB(A) image (top row first) in float64: {'output', 'glare'} RGB, top row first.

    ``storage=np.float16`` rounds every intermediate texture as RGBA16F storage does (the
    arithmetic stays float64), which isolates the passes' own error from the storage's."""
    textures = {"input": np.asarray(image, np.float64)[::-1, :, :3]}
    for p in plan:
        out = run_pass(p, textures)
        if storage is not None and p.shader != LAST_PASS:
            out = {k: v.astype(storage).astype(np.float64) for k, v in out.items()}
        textures.update(out)
    return {"output": textures["output"][::-1], "glare": textures["glare"][::-1]}
