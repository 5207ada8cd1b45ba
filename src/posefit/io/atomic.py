"""Atomic output: write to a temporary file beside the target, then rename over it.

Inside :func:`output_batch` every such write keeps its temporary file until the batch ends,
and then all are renamed into place together, or (on an error) all are removed: a command
with several outputs leaves all of them or none.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import re
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import OutputError

_DISK_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM}
# How Rust's std::io::Error reads inside the RuntimeError of a native writer (rerun's):
# "Failed to encode LogMsg: Failed to write: No space left on device (os error 28)"
_NATIVE_IO_ERROR = re.compile(r"(?:.*: )?(.+?) \(os error (\d+)\)\s*$", re.S)


class OutputBatch:
    """The outputs of one command: temporary files waiting for their rename, files of an
    earlier run to remove, and the folders the batch created (removed again if it fails)."""

    def __init__(self) -> None:
        self.pending: dict[Path, Path] = {}  # final path -> temporary file
        self.stale: list[Path] = []
        self.made_dirs: list[Path] = []

    def remove_stale(self, path: str | Path) -> None:
        """Remove ``path`` (a regular file) when the batch succeeds: an output of an earlier
        run that this one does not write, so it is not taken for one of this run's."""
        self.stale.append(Path(path))

    def _add(self, path: Path, tmp: Path) -> None:
        old = self.pending.pop(path, None)
        if old is not None:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(old)
        self.pending[path] = tmp

    def _commit(self) -> None:
        pending = list(self.pending.items())
        for i, (path, tmp) in enumerate(pending):
            try:
                os.replace(tmp, path)
            except OSError as exc:
                for _, rest in pending[i:]:
                    with contextlib.suppress(FileNotFoundError):
                        os.unlink(rest)
                raise OutputError(f"cannot write: {exc.strerror}", path=path) from None
        self.pending.clear()
        for path in self.stale:
            if path.is_file() or path.is_symlink():
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(path)

    def _abort(self) -> None:
        for tmp in self.pending.values():
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
        self.pending.clear()
        for folder in reversed(self.made_dirs):
            with contextlib.suppress(OSError):
                folder.rmdir()  # only if empty: never a file that was there before


_BATCH: contextvars.ContextVar[OutputBatch | None] = contextvars.ContextVar(
    "posefit_output_batch", default=None
)


@contextlib.contextmanager
def output_batch() -> Iterator[OutputBatch]:
    """Hold back every :func:`atomic_path` write inside the block and rename them all into
    place when it ends; if it raises, remove them all (and the folders it created).

    A device or pipe output (``/dev/stdout``) is written in place as it comes, so it cannot
    be held back. Nested batches join the outermost one.
    """
    outer = _BATCH.get()
    if outer is not None:
        yield outer
        return
    batch = OutputBatch()
    token = _BATCH.set(batch)
    try:
        yield batch
    except BaseException:
        _BATCH.reset(token)
        batch._abort()
        raise
    _BATCH.reset(token)
    try:
        batch._commit()
    except BaseException:
        batch._abort()
        raise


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


def is_stdout(path: str | Path) -> bool:
    """Whether writing ``path`` writes this process's standard output (``-o /dev/stdout``,
    or the file stdout is redirected to); not for /dev/null, where both may go."""
    try:
        fd = sys.stdout.fileno()
        here = os.fstat(fd)
        there = os.stat(path)
    except (OSError, ValueError, AttributeError):
        return False
    if os.path.realpath(path) == os.devnull:
        return False
    return (here.st_dev, here.st_ino) == (there.st_dev, there.st_ino)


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
    batch = _BATCH.get()
    missing = [p for p in path.parents if not p.exists()]
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"cannot create the folder: {exc.strerror}", path=path) from None
    if batch is not None:
        batch.made_dirs += [p for p in reversed(missing) if p not in batch.made_dirs]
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
            if batch is None:
                os.replace(tmp, path)
            else:
                batch._add(path, Path(tmp))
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
