"""Running the peer workers for bench_peers.py: an Xvfb display, the Panda3D worker's
command channel, the pyrender worker; each says why it cannot run instead of failing."""
from __future__ import annotations

import json
import os
import select
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from importlib.util import find_spec
from pathlib import Path
from typing import Iterator

HERE = Path(__file__).parent


class PeerUnavailable(Exception):
    """A peer that cannot run here; the message goes into the report's tables."""


def missing(module: str) -> str | None:
    """Why a peer's Python package is not usable, or None."""
    return None if find_spec(module) else f"{module} not installed (pip install '.[peers]')"


@contextmanager
def xvfb(width: int, height: int) -> Iterator[str]:
    """An Xvfb server on a free display number for the block's duration; yields ':N'."""
    exe = shutil.which("Xvfb")
    if exe is None:
        raise PeerUnavailable("Xvfb not found (Debian: apt-get install xvfb)")
    read, write = os.pipe()
    proc = subprocess.Popen([exe, "-displayfd", str(write), "-screen", "0", f"{width}x{height}x24", "-nolisten", "tcp"],
                            pass_fds=(write,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(write)
    try:
        ready, _, _ = select.select([read], [], [], 20)
        number = os.read(read, 64).decode().strip() if ready else ""
        if not number:
            raise PeerUnavailable("Xvfb did not start (no display number within 20 s)")
        yield f":{number}"
    finally:
        os.close(read)
        proc.terminate()
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def panda_environment(display: str, nvidia: bool) -> dict[str, str]:
    """The worker's environment: the display, and NVIDIA's GLX library where MRE runs on NVIDIA
    (libglvnd would otherwise pick Mesa's for an Xvfb display)."""
    env = dict(os.environ, DISPLAY=display, PYOPENGL_PLATFORM="glx")  # the worker's glFinish goes through GLX
    if nvidia:
        env.setdefault("__GLX_VENDOR_LIBRARY_NAME", "nvidia")
    return env


class PandaWorker:
    """peers_panda.py in a subprocess: one JSON command a line, one JSON reply a line."""

    def __init__(self, scene_file: Path, size: tuple[int, int], display: str, nvidia: bool, timeout: float = 120):
        reason = missing("panda3d") or missing("OpenGL")  # PyOpenGL (pyrender's) for glFinish and timer queries
        if reason:
            raise PeerUnavailable(reason)
        self.timeout = timeout
        self.log = tempfile.TemporaryFile(mode="w+")
        self.proc = subprocess.Popen([sys.executable, str(HERE / "peers_panda.py"), str(scene_file),
                                      f"{size[0]}x{size[1]}"], cwd=HERE, env=panda_environment(display, nvidia),
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self.log, text=True,
                                     bufsize=1)
        self._reply()  # {"ready": true}

    def _reply(self) -> dict:
        ready, _, _ = select.select([self.proc.stdout], [], [], self.timeout)
        line = self.proc.stdout.readline() if ready else ""
        if not line:
            self.close()
            raise PeerUnavailable(f"Panda3D worker stopped: {self._last_log_line()}")
        reply = json.loads(line)
        if "error" in reply:
            raise PeerUnavailable(f"Panda3D: {reply['error']}")
        return reply

    def _last_log_line(self) -> str:
        self.log.seek(0)
        lines = [ln.strip() for ln in self.log.read().splitlines() if ln.strip()]
        return lines[-1] if lines else "no output"

    def request(self, cmd: str, **fields) -> dict:
        self.proc.stdin.write(json.dumps({"cmd": cmd, **fields}) + "\n")
        return self._reply()

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write('{"cmd": "quit"}\n')
                self.proc.stdin.flush()
                self.proc.wait(10)
            except (BrokenPipeError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()


def pyrender_times(scene_file: Path, size: tuple[int, int], repeats: int, warmup: int = 3) -> dict:
    """Wall-clock ms of pyrender's colour and depth-only renders (read-back included)."""
    reason = missing("pyrender")
    if reason:
        raise PeerUnavailable(reason)
    # headless: pyrender makes its own EGL context, and pyglet must not look for an X display
    env = dict(os.environ, PYOPENGL_PLATFORM="egl", PYGLET_HEADLESS="true")
    cmd = [sys.executable, str(HERE / "peers_pyrender.py"), str(scene_file), f"{size[0]}x{size[1]}", str(repeats),
           str(warmup)]
    result = subprocess.run(cmd, cwd=HERE, capture_output=True, text=True, env=env, timeout=900)
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ["no output"])[-1]
        raise PeerUnavailable(f"pyrender did not run: {last}")
    return json.loads(result.stdout.strip().splitlines()[-1])
