"""posefit: 3D motion of an articulated body from one camera's 2D marker tracks.

Typical use::

    import posefit
    tracks = posefit.load_tracks("tracks.csv")
    config = posefit.load_config("arm.toml")
    result = posefit.solve(tracks, config)           # or method="naive"
    result.poses.xyz                                  # (F, M, 3) metres, root-relative
    posefit.save_poses("out.csv", result.poses)
"""

from .config import add_hints_file, load_config, parse_config
from .errors import ConfigError, InputError, PosefitError, SolveError
from .io import read_poses, read_tracks, write_poses, write_tracks
from .model import Camera, Config, Hint, Poses, Result, ScaleSpec, Segment, Skeleton, Tracks
from .pipeline import prepare_tracks, solve
from .skeleton import make_skeleton

load_tracks = read_tracks
save_poses = write_poses
load_poses = read_poses

__all__ = [
    "Camera",
    "Config",
    "ConfigError",
    "Hint",
    "InputError",
    "PosefitError",
    "Poses",
    "Result",
    "ScaleSpec",
    "Segment",
    "Skeleton",
    "SolveError",
    "Tracks",
    "add_hints_file",
    "load_config",
    "load_poses",
    "load_tracks",
    "make_skeleton",
    "parse_config",
    "prepare_tracks",
    "read_poses",
    "read_tracks",
    "save_poses",
    "solve",
    "write_poses",
    "write_tracks",
]
__version__ = "0.1.0"
