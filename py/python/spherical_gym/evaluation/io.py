"""Atomic file writing: a result file is either the old one or the complete new one, never a mix."""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["atomic_write", "atomic_write_json", "atomic_write_text", "read_json"]

# O_NOFOLLOW and O_CLOEXEC as in tempfile.mkstemp (absent on some platforms).
_TEMP_FLAGS = (
    os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
)


def _create_temp(target: Path) -> tuple[int, Path]:
    """Creates a new hidden temporary file beside ``target``; returns its descriptor and path.

    The file is created with mode 0o666, which the kernel reduces by the process umask (or by the
    directory's default ACL), so the renamed result has the same mode as a file written with
    ``open(path, "w")``. ``tempfile.mkstemp`` creates 0o600 files instead, and reading the umask
    to chmod afterwards is not thread-safe (``os.umask`` can only be read by setting it).
    """
    for _ in range(100):
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}.tmp")
        try:
            return os.open(tmp, _TEMP_FLAGS, 0o666), tmp
        except FileExistsError:
            continue
    raise FileExistsError(f"no free temporary file name beside {target}")


def atomic_write(path: str | os.PathLike[str], write: Callable[[Any], None], mode: str = "w") -> None:
    """Writes ``path`` through ``write(file)`` into a temporary file beside it, then renames.

    The rename is atomic on POSIX, so an interruption (exception, signal, power loss after fsync)
    leaves the previous file intact. The temporary file is removed on failure. The new file's
    mode honours the umask (0o644 under the usual umask 0o022), like any file the user writes.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = _create_temp(target)
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"encoding": "utf-8"})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Atomically replaces ``path`` with ``text``."""
    atomic_write(path, lambda fh: fh.write(text))


def atomic_write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Atomically replaces ``path`` with ``data`` as indented, key-sorted JSON."""
    atomic_write_text(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


def read_json(path: str | os.PathLike[str]) -> Any:
    """Reads a JSON file.

    Raises:
        ValueError: the file is not valid JSON (the message names the file).
    """
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except json.JSONDecodeError as err:
        raise ValueError(f"{path} is not a valid results file: {err}") from None
