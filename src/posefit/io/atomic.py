"""Atomic output: write to a temporary file beside the target, then rename over it."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import OutputError

_DISK_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM}
# How Rust's std::io::Error reads inside the RuntimeError of a native writer (rerun's):
# "Failed to encode LogMsg: Failed to write: No space left on device (os error 28)"
_NATIVE_IO_ERROR = re.compile(r"(?:.*: )?(.+?) \(os error (\d+)\)\s*$", re.S)


def native_io_error(exc: BaseException, path: str | Path) -> OutputError | None:
    """The :class:`OutputError` for a native writer's I/O failure (a RuntimeError carrying
    Rust's "(os error N)"), or None if ``exc`` is not one (then it is a bug, not the disk)."""
    if not isinstance(exc, RuntimeError):
        return None
    match = _NATIVE_IO_ERROR.match(str(exc))
    if match is None:
        return None
    return OutputError(f"cannot write: {match.group(1)}", path=path)


def check_output(path: str | Path) -> None:
    """Raise :class:`OutputError` now if ``path`` can clearly not be written as a file (it is
    a folder, or one of its parents is a file), so a long job does not fail at its end."""
    path = Path(path)
    if path.is_dir():
        raise OutputError("is a directory: give a file name for this output", path=path)
    for parent in path.parents:
        if parent.exists():
            if not parent.is_dir():
                raise OutputError(f"cannot create the folder: {parent} is a file", path=path)
            break


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    On any exception the temporary file is removed and ``path`` is left as it was, so a failed
    write never leaves half a file.
    """
    path = Path(path)
    check_output(path)
    if path.exists() and not path.is_file():
        # a device or a pipe (-o /dev/stdout, /dev/null): written in place. Renaming over
        # it replaced the device with a regular file (as root, /dev/full became one).
        try:
            yield path
        except OSError as exc:
            if exc.errno in _DISK_ERRORS or exc.filename == str(path):
                raise OutputError(f"cannot write: {exc.strerror}", path=path) from None
            raise
        except RuntimeError as exc:
            native = native_io_error(exc, path)
            if native is None:
                raise
            raise native from None
        return
    if path.is_symlink():
        # the link's target is the output (renaming over the link would replace the link)
        path = Path(os.path.realpath(path))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the folder: {exc.strerror}", path=path) from None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"cannot write here: {exc.strerror}", path=path) from None
    os.close(fd)
    # mkstemp makes the file private (0600); an output should get the usual permissions.
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    try:
        try:
            yield Path(tmp)
            os.replace(tmp, path)
        except OSError as exc:
            # The disk, not posefit: a full disk or quota, a folder that went read-only.
            if exc.errno in _DISK_ERRORS or exc.filename in (tmp, str(path)):
                raise OutputError(f"cannot write: {exc.strerror}", path=path) from None
            raise
        except RuntimeError as exc:
            native = native_io_error(exc, path)
            if native is None:
                raise
            raise native from None
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_text(path: str | Path) -> Iterator[IO[str]]:
    """Open a text file for writing that appears at ``path`` only once fully written."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        yield fh
