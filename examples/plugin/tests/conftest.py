"""Fixtures for the plugin's tests: MRE's process-wide GL context and patches in a folder."""
from __future__ import annotations

import textwrap

import pytest

from mre_graph.session import Session, get_gpu


@pytest.fixture(scope="session")
def gpu():
    return get_gpu()


@pytest.fixture
def open_text(tmp_path, gpu):
    """Open a patch given as text (paths resolve against the test's folder)."""
    sessions = []

    def open_(text: str, **kwargs) -> Session:
        session = Session.from_text(textwrap.dedent(text).lstrip("\n"), base_dir=tmp_path, **kwargs)
        sessions.append(session)
        return session
    yield open_
    for session in sessions:
        session.close()
