"""Errors a user can cause and fix: each names the file, line or key at fault.

The CLI turns any :class:`PosefitError` into one line on standard error and exit status 2;
anything else is a bug in posefit and keeps its traceback.
"""

from __future__ import annotations

from pathlib import Path


class PosefitError(Exception):
    """A problem with the user's input or settings, with a message fit to print as is."""

    def __init__(self, message: str, *, path: str | Path | None = None, where: str | None = None):
        self.path = None if path is None else str(path)
        self.where = where
        self.detail = message
        prefix = ""
        if self.path is not None:
            prefix = self.path + (f":{where}" if where else "") + ": "
        elif where:
            prefix = f"{where}: "
        super().__init__(prefix + message)


class InputError(PosefitError):
    """A tracks, video or result file that cannot be read as the contract says."""


class ConfigError(PosefitError):
    """A skeleton/camera TOML that does not parse or does not describe a valid setup."""


class OutputError(PosefitError):
    """An output path that cannot be written (a folder, a parent that is a file, no space)."""


class SolveError(PosefitError):
    """A solve that cannot go on with these data (e.g. nothing fixes the scale)."""
