"""Writing files so that nothing half-written is ever seen, and cleaning up after crashes.

Every write goes to a temporary file beside its target, named
``.NAME.PID.RANDOM.tmp.SUFFIX``, and is renamed into place only once complete; a
group of files (one frame's outputs) is renamed together after all were written.
A process killed mid-write leaves its temporary file behind; the next run removes
temporary files of this naming whose process is gone.
"""
from __future__ import annotations

import contextlib
import os
import re
import secrets
from pathlib import Path
from typing import Iterator

_TEMP = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)\.[0-9a-f]{8}\.tmp(\.[^.]*)?$")


def is_temp(path: str | Path) -> bool:
    """Whether ``path`` names one of the temporaries this module writes beside a target."""
    return _TEMP.match(Path(path).name) is not None


_UMASK: list[int] = []


def _umask() -> int:
    """The process's umask, read once: reading it means setting it, which would race with
    files other threads create meanwhile (frames are committed while others are encoded)."""
    if not _UMASK:
        mask = os.umask(0)
        os.umask(mask)
        _UMASK.append(mask)
    return _UMASK[0]


def temp_path(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{path.suffix}")


def _folder(path: Path) -> Path:
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise FileNotFoundError(2, "output folder does not exist", str(folder))
    return folder


class WriteError(OSError):
    """Writing a file failed (disk full, file size limit, permissions): an OSError whose
    ``filename`` is the target, not its temporary; the CLI prints it as one line
    ``PATH: cannot write: REASON``."""


@contextlib.contextmanager
def writing(path: str | os.PathLike) -> Iterator[None]:
    """An OSError raised in the block becomes a :class:`WriteError` naming ``path``."""
    try:
        yield
    except WriteError:
        raise
    except OSError as exc:
        raise WriteError(exc.errno, exc.strerror or str(exc), os.fspath(path)) from exc


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only if the block succeeds.
    An OSError while writing or renaming is a :class:`WriteError` naming ``path``."""
    group = AtomicGroup()
    tmp = group.temp(path)
    try:
        with writing(path):
            yield tmp
            group.commit()
    except BaseException:
        group.discard()
        raise


class AtomicGroup:
    """Files written to temporaries beside their targets, then renamed into place together
    (:meth:`commit`) or deleted (:meth:`discard`). The two steps may run on different threads
    (a frame encoded by a worker, committed in frame order)."""

    def __init__(self) -> None:
        self.pending: list[tuple[Path, Path]] = []

    def temp(self, path: str | os.PathLike) -> Path:
        path = Path(path)
        _folder(path)
        tmp = temp_path(path)
        self.pending.append((tmp, path))
        return tmp

    def commit(self) -> None:
        """Rename every written temporary onto its target (with the umask's permissions)."""
        mode = 0o666 & ~_umask()
        for tmp, _ in self.pending:
            if tmp.exists():
                os.chmod(tmp, mode)
        for tmp, path in self.pending:
            if tmp.exists():
                os.replace(tmp, path)
        self.pending = []

    def discard(self) -> None:
        """Delete the temporaries; the targets stay as they were."""
        for tmp, _ in self.pending:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self.pending = []


@contextlib.contextmanager
def atomic_group() -> Iterator[AtomicGroup]:
    """Several files written to temporaries and renamed into place together, or not at all."""
    group = AtomicGroup()
    try:
        yield group
        group.commit()
    except BaseException:
        group.discard()
        raise


def process_alive(pid: int) -> bool:
    """Whether a process of this machine still runs (this one does; a zombie does not)."""
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return not _zombie(pid)


def _zombie(pid: int) -> bool:
    """A process that has exited but not been waited for yet (Linux): it writes nothing more."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[:1] == ["Z"]


def remove_stale_temps(folder: str | os.PathLike) -> list[Path]:
    """Delete temporary files of our naming left by processes that no longer run."""
    removed = []
    with contextlib.suppress(OSError):
        for entry in os.scandir(folder):
            match = _TEMP.match(entry.name)
            if match and entry.is_file(follow_symlinks=False) and not process_alive(int(match.group("pid"))):
                with contextlib.suppress(OSError):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


_umask()  # read while the process has one thread
