"""One reader/writer per format; no reader knows a solver."""

from .poses import read_poses, write_poses
from .tracks import read_tracks, write_tracks

__all__ = ["read_poses", "read_tracks", "write_poses", "write_tracks"]
