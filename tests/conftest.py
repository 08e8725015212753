"""Shared fixtures: a real GL context (EGL; Mesa llvmpipe on CPU machines), patch files, the CLI."""
from __future__ import annotations

import contextlib
import os
import subprocess
import textwrap
from pathlib import Path

import pytest

from helpers import mre_command, run_cli_here
from mre_graph.context import EvalContext
from mre_graph.session import Session, get_gpu


@pytest.fixture(scope="session", autouse=True)
def mesh_cache_dir(tmp_path_factory):
    """The mesh cache in a temporary folder, not the user's (subprocesses inherit it)."""
    before = os.environ.get("MRE_CACHE_DIR")
    os.environ["MRE_CACHE_DIR"] = str(tmp_path_factory.mktemp("mesh-cache"))
    yield Path(os.environ["MRE_CACHE_DIR"])
    if before is None:
        os.environ.pop("MRE_CACHE_DIR", None)
    else:
        os.environ["MRE_CACHE_DIR"] = before


@pytest.fixture(scope="session")
def gpu():
    return get_gpu()


@pytest.fixture
def write_patch(tmp_path):
    """Write a dedented patch text to a file in the test's folder and return its path."""
    def write(text: str, name: str = "patch.yaml") -> Path:
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(textwrap.dedent(text).lstrip("\n"))
        return path
    return write


@pytest.fixture
def open_text(tmp_path, gpu):
    """Open a session from patch text (paths resolve against the test's folder)."""
    sessions = []

    def open_(text: str, **kwargs) -> Session:
        s = Session.from_text(textwrap.dedent(text).lstrip("\n"), base_dir=tmp_path, **kwargs)
        sessions.append(s)
        return s
    yield open_
    for s in sessions:
        s.close()


class _Sessions:
    """Sessions a test opens, closed when it ends, passed or failed (``sessions.text(TEXT, ...)``
    as ``Session.from_text``, ``sessions.open(PATH, ...)`` as ``Session.open``)."""

    def __init__(self):
        self.opened: list[Session] = []

    def text(self, text: str, **kwargs) -> Session:
        return self._keep(Session.from_text(text, **kwargs))

    def open(self, path, **kwargs) -> Session:
        return self._keep(Session.open(path, **kwargs))

    def _keep(self, session: Session) -> Session:
        self.opened.append(session)
        return session

    def close(self) -> None:
        for session in self.opened:
            session.close()  # closing twice is harmless


@pytest.fixture
def sessions(gpu):
    """Open sessions that close with the test (no hand-written close())."""
    opened = _Sessions()
    yield opened
    opened.close()


@pytest.fixture
def eval_context(gpu):
    """``eval_context(pass_mode, size=(1, 1), ...)``: an ``EvalContext.standalone`` on the test's GPU,
    closed when the test ends, passed or failed."""
    with contextlib.ExitStack() as opened:
        def open_(*args, **kwargs) -> EvalContext:
            return opened.enter_context(contextlib.closing(EvalContext.standalone(gpu, *args, **kwargs)))
        yield open_


@pytest.fixture
def mre_process(tmp_path):
    """Run the real `mre` command in a subprocess (working directory: the test's folder)."""
    def run(*args: str, cwd: Path | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
        full_env = dict(os.environ, **(env or {}))
        return subprocess.run(mre_command() + [str(a) for a in args], cwd=cwd or tmp_path, env=full_env,
                              capture_output=True, text=True, timeout=300)
    return run


@pytest.fixture
def mre_here(tmp_path, gpu):
    """Run `mre` by the CLI's ``main`` in this process: the same arguments, output and exit
    status without a process start (about 0.8 s each); modules about what commands say and
    write use it as their ``mre``."""
    def run(*args: str, cwd: Path | None = None, env: dict | None = None) -> subprocess.CompletedProcess:
        return run_cli_here(*args, cwd=cwd or tmp_path, env=env)
    return run


@pytest.fixture
def mre(mre_process):
    """`mre` in a subprocess, the default (a module may make it ``mre_here``)."""
    return mre_process


def pytest_collection_modifyitems(items):
    """Tests that share a module-scoped fixture (a rendered G-buffer and its ray-traced
    reference, a Ray cluster) run on one xdist worker (``--dist loadgroup``, set in
    pyproject.toml), so the fixture is built once rather than once on every worker."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is not None and any(d.scope == "module" for defs in info.name2fixturedefs.values() for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
