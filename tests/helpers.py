"""Helpers the tests import by name (kept out of conftest.py: a second suite's conftest, run in
the same pytest call, would shadow the module name)."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np


def mre_command() -> list[str]:
    script = Path(sys.executable).parent / "mre"
    return [str(script)] if script.exists() else [sys.executable, "-m", "mre_graph.cli"]


def assert_one_line_error(result: subprocess.CompletedProcess, *needles: str) -> str:
    """A user error: exit 1, a message on stderr without traceback, containing every needle."""
    assert result.returncode == 1, (result.returncode, result.stdout, result.stderr)
    err = result.stderr.strip()
    assert "Traceback" not in err, err
    assert err.startswith("mre: error: "), err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def interior(mask: np.ndarray) -> np.ndarray:
    """The pixels of ``mask`` whose four neighbours are in it too (silhouettes left out)."""
    inner = mask.copy()
    inner[1:] &= mask[:-1]
    inner[:-1] &= mask[1:]
    inner[:, 1:] &= mask[:, :-1]
    inner[:, :-1] &= mask[:, 1:]
    return inner


SUBPIXEL = 2.0 ** -8  # GL rasterisers snap window coordinates to (at least) 8 sub-pixel bits


def snapping_slack(reference: np.ndarray, valid: np.ndarray | None = None, factor: float = 2.0) -> np.ndarray:
    """Per pixel, how far a value interpolated over a triangle may stray from the exact one when
    the driver sets interpolation up from vertices snapped to the sub-pixel grid (NVIDIA does;
    llvmpipe interpolates from the unsnapped ones): ``factor`` sub-pixel steps times the value's
    largest change to a 4-neighbour (both ``valid``). (H, W) or (H, W, C) in, (H, W) out."""
    ref = np.asarray(reference, np.float64)
    ref = ref[..., None] if ref.ndim == 2 else ref
    valid = np.ones(ref.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    change = np.zeros(ref.shape[:2])
    for axis in (0, 1):
        step = np.linalg.norm(np.diff(ref, axis=axis), axis=-1)
        both = np.logical_and(*(np.take(valid, range(0, valid.shape[axis] - 1), axis),
                                np.take(valid, range(1, valid.shape[axis]), axis)))
        step = np.where(both, step, 0.0)
        pad = [(0, 0), (0, 0)]
        for side in ((1, 0), (0, 1)):  # the step to the previous and to the next pixel
            pad[axis] = side
            change = np.maximum(change, np.pad(step, pad))
    return factor * SUBPIXEL * change


def run_cli_here(*args, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """`mre ARGS` run by the CLI's own ``main`` in this process (its GL context shared), in
    ``cwd`` with ``env`` added to the environment: for tests whose subject is what a command
    says and writes, not the process around it (signals, start-up and a killed process are
    tested through real subprocesses, the ``mre_process`` fixture)."""
    import contextlib
    import io
    import os

    from mre_graph.cli import main

    out, err = io.StringIO(), io.StringIO()
    before, saved = os.getcwd(), {k: os.environ.get(k) for k in (env or {})}
    os.chdir(cwd)
    os.environ.update(env or {})
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:  # argparse: --help, --version, bad arguments
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        os.chdir(before)
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return subprocess.CompletedProcess(["mre", *map(str, args)], code, out.getvalue(), err.getvalue())


def reclaim_current_context() -> None:
    """Make the suite's GL context current again: a test whose code made a context of its own
    current (a host application's window), or destroyed it, would leave later GL calls going there."""
    from mre_graph.session import get_gpu
    get_gpu().ctx.__enter__()  # moderngl's enter makes it current; nothing is restored later


def write_equirect(path: Path, fn, w: int = 256, h: int = 128) -> None:
    """Write a latitude-longitude EXR of the radiance ``fn(direction)`` (the Cubemap node's layout:
    the centre column looks down -z, the top row straight up)."""
    from mre_graph.imageio import write_exr
    v, u = (np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w
    theta, phi = np.meshgrid(v * np.pi, (u - 0.5) * 2 * np.pi, indexing="ij")
    d = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)
    write_exr(path, fn(d).astype(np.float32), half=False)
