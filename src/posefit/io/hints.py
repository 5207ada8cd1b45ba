"""The hint requests file: ``[[hints]]`` tables a user checks against the video and gives
back with ``posefit solve --hints FILE``."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

from ..hint_requests import HintRequest
from .atomic import atomic_text

HEADER = """\
# posefit: frames where each segment is clearly out of the image plane in the fit, and
# which way the fit reads it there. Check each in the video: is the child nearer the camera
# than its parent ("toward") or farther ("away")? Correct the wrong ones, delete any you
# cannot tell, and solve again with `posefit solve ... --hints {name}`.
"""


def hint_requests_toml(requests: Sequence[HintRequest], name: str = "THIS_FILE") -> str:
    """The TOML text of ``requests`` as ``[[hints]]`` tables, each with a comment saying
    how far out of the plane the fit has the segment there."""
    lines = [HEADER.format(name=name)]
    if not requests:
        # not "no segment is out of the plane": with the config's hints already pinning every
        # tilted stretch the list is empty too (an arm hinted at its most tilted frames)
        lines.append(
            "# (nothing to check: every segment's 150-frame stretch and every run the fit "
            "carried across a weakly judged passing already has a hint where it is clearly "
            "out of the image plane, or it never is, or through the pinhole a hint there could "
            "not choose between the segment's two readings; not a proof that every sign is "
            "right)"
        )
    for r in requests:
        # (weak evidence includes a passing judged where the segment was unseen: the prior's)
        why = ", its sign carried across a plane passing judged on weak evidence" if r.weak else ""
        lines += [
            "",
            "[[hints]]",
            f"frame = {r.frame}",
            f"child = {json.dumps(r.child, ensure_ascii=False)}",
            f'depth = "{r.depth}"'
            f"    # {r.parent} -> {r.child}: {r.tilt:.2f} of its length out of the plane{why}",
        ]
    return "\n".join(lines) + "\n"


def write_hint_requests(path: str | Path, requests: Sequence[HintRequest]) -> None:
    """Write ``requests`` to ``path`` atomically (:func:`hint_requests_toml`)."""
    path = Path(path)
    with atomic_text(path) as fh:
        fh.write(hint_requests_toml(requests, path.name))
