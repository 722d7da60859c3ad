"""Files written safely: checked before work starts, written whole or not at all, one writer at a time."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ..errors import FileError


def check_writable(path: str | Path) -> Path:
    """Fail early (before any simulation) when `path` cannot be written."""
    path = Path(path)
    parent = path.resolve().parent
    if path.is_dir():
        raise FileError(f"output {str(path)!r} is a directory, not a file; choose a file path (or remove it)")
    if not parent.is_dir():
        raise FileError(f"output directory {str(parent)!r} does not exist; create it or choose another -o path")
    try:
        fd, tmp = tempfile.mkstemp(dir=parent, prefix=".wormti-check-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise FileError(f"cannot write to {str(parent)!r} ({exc.strerror}); choose another -o path") from None
    return path


def umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path next to `path` (named `.NAME.*.tmp`) to write; renamed onto `path` when the block
    ends normally, removed on any failure or interrupt, so `path` is always absent, old or whole."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.resolve().parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~umask())  # mkstemp makes it private; the result gets the usual mode
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_json_atomic(path: str | Path, obj: Any) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=1))


def lock_path(path: str | Path) -> Path:
    """The lock file of an output: `.NAME.lock` next to it (left in place: removing it would race)."""
    path = Path(path)
    return path.with_name(f".{path.name}.lock")


@contextlib.contextmanager
def exclusive(path: str | Path, what: str = "output") -> Iterator[None]:
    """Hold the lock of output `path` for the block; FileError at once if another process holds it.

    Every writer of a results file, sweep store (and its shard folder) or optimisation record takes this
    lock for its whole run, so a second process writing the same output is refused and the first one
    completes undisturbed. The lock is the OS's (fcntl), so a killed process releases it.
    """
    from filelock import FileLock, Timeout

    lock = FileLock(lock_path(path))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise FileError(f"{str(path)!r} is being written by another wormti process; wait for it to finish or "
                        f"choose another -o (the {what} is locked by {str(lock_path(path))!r})") from None
    try:
        yield
    finally:
        lock.release()
