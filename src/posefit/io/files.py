"""Reading a user's input file, with the one-line errors the CLI prints."""

from __future__ import annotations

from pathlib import Path

from ..errors import InputError, PosefitError


def read_input(path: Path, *, what: str, error: type[PosefitError] = InputError) -> bytes:
    """The bytes of ``path``; a missing, unreadable or directory path raises ``error``
    naming the file (``what`` names the expected kind, e.g. "tracks CSV")."""
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise error("no such file", path=path) from None
    except IsADirectoryError:
        raise error(f"is a directory, not a {what}", path=path) from None
    except OSError as exc:
        raise error(f"cannot read: {exc.strerror}", path=path) from None
