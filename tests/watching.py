"""Helpers for tests of ``mre watch``: the command in a subprocess, its lines read as they come,
and saves that appear at once (as an editor's atomic save does)."""
from __future__ import annotations

import os
import queue
import re
import signal
import subprocess
import threading
import time
from pathlib import Path

from helpers import mre_command

RENDER = re.compile(r"^render (\d+): (?:ran (.+) \(([\d.]+) ms\)|nothing to re-run \(([\d.]+) ms\)|(failed .*))$")
TIMEOUT = 120.0  # seconds for one render to be reported (a first render compiles shaders on llvmpipe)


def save(path: Path, text: str | bytes) -> None:
    """Replace a file's contents in one rename, with a new modification time."""
    tmp = path.with_name(f".{path.name}.saving")
    tmp.write_bytes(text.encode() if isinstance(text, str) else text)
    os.replace(tmp, path)


def without(folder: Path, *modules: str) -> dict[str, str]:
    """Environment variables under which ``modules`` do not import: a folder first on
    ``PYTHONPATH`` holds a ``MODULE.py`` for each that raises ImportError, as an absent one does."""
    folder.mkdir(parents=True, exist_ok=True)
    for module in modules:
        (folder / f"{module}.py").write_text(f"raise ImportError({f'no module named {module!r} (test shim)'!r})\n")
    return {"PYTHONPATH": os.pathsep.join(filter(None, [str(folder), os.environ.get("PYTHONPATH")]))}


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, (old, text)
    save(path, text.replace(old, new, 1))


class Render:
    """One ``render N: ...`` line and the lines printed before it since the last one."""

    def __init__(self, match: re.Match, before: list[str]):
        self.number = int(match.group(1))
        self.ran = match.group(2).split(", ") if match.group(2) else []
        self.failed = match.group(5) is not None
        self.before = before
        self.line = match.group(0)

    @property
    def errors(self) -> list[str]:
        return [line for line in self.before if line.startswith("mre: error: ")]

    def __repr__(self) -> str:
        return repr([*self.before, self.line])


class WatchProcess:
    """``mre watch ARGS`` running in ``cwd`` (``env``: variables added to ours), stdout and stderr
    merged in order."""

    def __init__(self, args: list[str], cwd: Path, env: dict[str, str] | None = None):
        self.proc = subprocess.Popen(mre_command() + ["watch", *map(str, args)], cwd=cwd, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True, bufsize=1,
                                     env=dict(os.environ, **(env or {})))
        self.lines: queue.Queue = queue.Queue()
        self.log: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def line(self, timeout: float = TIMEOUT) -> str | None:
        try:
            line = self.lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"mre watch printed nothing for {timeout} s; so far: {self.log}") from None
        if line is not None:
            self.log.append(line)
        return line

    def until(self, pattern: str, timeout: float = TIMEOUT) -> re.Match:
        """Read lines until one matches ``pattern`` (a regular expression)."""
        deadline = time.monotonic() + timeout
        while True:
            line = self.line(max(0.1, deadline - time.monotonic()))
            if line is None:
                raise AssertionError(f"mre watch ended (rc {self.proc.wait()}) before {pattern!r}: {self.log}")
            match = re.search(pattern, line)
            if match:
                return match

    def render(self, timeout: float = TIMEOUT) -> Render:
        """The next render report, with the lines before it."""
        before = []
        deadline = time.monotonic() + timeout
        while True:
            line = self.line(max(0.1, deadline - time.monotonic()))
            if line is None:
                raise AssertionError(f"mre watch ended (rc {self.proc.wait()}) before a render: {self.log}")
            match = RENDER.match(line)
            if match:
                return Render(match, before)
            before.append(line)

    def quiet(self, seconds: float) -> list[str]:
        """The lines printed within ``seconds`` (expected: none)."""
        deadline = time.monotonic() + seconds
        lines = []
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            self.log.append(line)
            lines.append(line)
        return lines

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 30.0) -> tuple[int, list[str]]:
        """Send a signal; returns the exit code and the lines printed until the end."""
        self.proc.send_signal(sig)
        rest = []
        deadline = time.monotonic() + timeout
        while True:
            line = self.line(max(0.1, deadline - time.monotonic()))
            if line is None:
                break
            rest.append(line)
        return self.proc.wait(timeout=timeout), rest

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
