"""Biovision hierarchy (BVH) motion files: HIERARCHY + MOTION -> joint positions.

A BVH file describes a joint tree (each joint an OFFSET from its parent in the parent's
frame, and its CHANNELS) followed by one line of channel values per frame. Rotation channels
are Euler angles in degrees, applied in the order listed as intrinsic rotations: channels
``Zrotation Xrotation Yrotation`` with values (a, b, c) give the local rotation
R = Rz(a) Rx(b) Ry(c) (scipy's upper-case, intrinsic ``"ZXY"``). Position channels add to the
joint's OFFSET (the usual reading; for the root, whose OFFSET is normally zero, they are its
position). Forward kinematics: R_j = R_parent R_local_j and
p_j = p_parent + R_parent (offset_j + translation_j).

``End Site`` blocks become joints named ``<parent>_End`` without channels, so that the tip of
the head, a toe or a finger has a position too.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from ..errors import InputError
from .files import read_input

_ROTATIONS = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POSITIONS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}


@dataclass(frozen=True)
class Bvh:
    """A parsed BVH file.

    ``names`` (J,) joint names in file order (parents before children); ``parents`` (J,) int,
    -1 for the root; ``offsets`` (J, 3) in the file's units times ``scale`` (metres for the
    CMU scaled release); ``channels`` per joint, as named in the file; ``motion`` (F, C) raw
    channel values in file order; ``frame_time`` seconds per frame.
    """

    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    motion: np.ndarray
    frame_time: float
    source: str | None = None

    @property
    def n_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        return self.names.index(name)

    def positions(self) -> np.ndarray:
        """(F, J, 3) global joint positions in the file's world axes (metres for CMU scaled)."""
        return forward_kinematics(self)


def read_bvh(path: str | Path, *, scale: float = 1.0) -> Bvh:
    """Read a BVH file; lengths (OFFSETs and positions) are multiplied by ``scale``.

    Raises :class:`InputError` naming the file and line for anything malformed.
    """
    path = Path(path)
    try:
        text = read_input(path, what="BVH file").decode("utf-8")
    except UnicodeDecodeError:
        raise InputError("not a text file (BVH must be ASCII/UTF-8)", path=path) from None
    return parse_bvh(text, source=str(path), scale=scale)


class _Tokens:
    """The HIERARCHY's whitespace-separated words with their 1-based line numbers."""

    def __init__(self, lines: list[str], source: str | None):
        self.items: list[tuple[str, int]] = []
        self.source = source
        self.motion_line: int | None = None
        for n, line in enumerate(lines, start=1):
            words = line.split()
            if words and words[0] == "MOTION":
                self.motion_line = n
                break
            self.items.extend((w, n) for w in words)
        self.pos = 0
        self.last_line = len(lines)

    def fail(self, message: str, line: int | None = None) -> InputError:
        if line is None:
            if self.pos < len(self.items):
                line = self.items[self.pos][1]
            else:
                line = self.motion_line or self.last_line
        return InputError(message, path=self.source, where=str(line))

    def next(self, what: str) -> tuple[str, int]:
        if self.pos >= len(self.items):
            raise self.fail(f"the hierarchy ends early: expected {what}")
        item = self.items[self.pos]
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        got, line = self.next(repr(word))
        if got != word:
            raise self.fail(f"expected {word!r}, got {got!r}", line)
        return line

    def number(self, what: str, scale: float = 1.0) -> float:
        got, line = self.next(what)
        try:
            value = float(got)
        except ValueError:
            raise self.fail(f"expected a number ({what}), got {got!r}", line) from None
        if not np.isfinite(value):
            raise self.fail(f"{what} must be finite, got {got!r}", line)
        return value * scale

    def peek(self) -> str | None:
        return self.items[self.pos][0] if self.pos < len(self.items) else None


def parse_bvh(text: str, *, source: str | None = None, scale: float = 1.0) -> Bvh:
    """Parse the text of a BVH file (see :func:`read_bvh`)."""
    lines = text.splitlines()
    tok = _Tokens(lines, source)
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []

    if tok.peek() != "HIERARCHY":
        raise tok.fail(
            "not a BVH file: expected 'HIERARCHY' first", tok.items[0][1] if tok.items else 1
        )
    tok.expect("HIERARCHY")
    tok.expect("ROOT")

    def joint(parent: int, end_site: bool) -> None:
        if end_site:
            tok.expect("Site")
            name = f"{names[parent]}_End"
        else:
            name, line = tok.next("a joint name")
            if name in names:
                raise tok.fail(f"joint name {name!r} used twice", line)
            if name in ("{", "}"):
                raise tok.fail("expected a joint name", line)
        index = len(names)
        names.append(name)
        parents.append(parent)
        tok.expect("{")
        tok.expect("OFFSET")
        offsets.append([tok.number(f"OFFSET of {name}", scale) for _ in range(3)])
        chans: tuple[str, ...] = ()
        if not end_site:
            word, line = tok.next("CHANNELS")
            if word != "CHANNELS":
                raise tok.fail(f"expected 'CHANNELS' for joint {name!r}, got {word!r}", line)
            count, line = tok.next("the channel count")
            if not count.isdigit():
                raise tok.fail(f"expected the number of channels, got {count!r}", line)
            found = []
            for _ in range(int(count)):
                ch, line = tok.next("a channel name")
                if ch not in _ROTATIONS and ch not in _POSITIONS:
                    raise tok.fail(
                        f"unknown channel {ch!r} (expected X/Y/Z rotation or position)", line
                    )
                if ch in found:
                    raise tok.fail(f"channel {ch!r} listed twice for {name!r}", line)
                found.append(ch)
            chans = tuple(found)
        channels.append(chans)
        while True:
            word, line = tok.next(f"'}}' closing {name!r}")
            if word == "}":
                return
            if end_site:
                raise tok.fail(f"an End Site holds only an OFFSET, got {word!r}", line)
            if word == "JOINT":
                joint(index, end_site=False)
            elif word == "End":
                joint(index, end_site=True)
            else:
                raise tok.fail(f"expected JOINT, End Site or '}}' in {name!r}, got {word!r}", line)

    joint(-1, end_site=False)
    if tok.peek() is not None:
        word, line = tok.next("")
        hint = "posefit reads one ROOT per file" if word == "ROOT" else "expected MOTION"
        raise tok.fail(f"unexpected {word!r} after the hierarchy ({hint})", line)
    if tok.motion_line is None:
        raise tok.fail("no MOTION section", len(lines))
    motion, frame_time = _motion(lines, tok.motion_line, sum(map(len, channels)), source)
    motion = motion.copy()
    col = 0
    for chans in channels:
        for ch in chans:
            if ch in _POSITIONS:
                motion[:, col] *= scale
            col += 1
    return Bvh(
        tuple(names),
        np.array(parents, dtype=int),
        np.array(offsets, dtype=float).reshape(-1, 3),
        tuple(channels),
        motion,
        frame_time,
        source,
    )


def _motion(
    lines: list[str], start: int, n_channels: int, source: str | None
) -> tuple[np.ndarray, float]:
    """The MOTION section from the line after ``start`` (1-based line of 'MOTION')."""

    def fail(message: str, line: int) -> InputError:
        return InputError(message, path=source, where=str(line))

    header: list[tuple[str, int]] = []
    n = start
    while len(header) < 2:
        if n >= len(lines):
            raise fail("the MOTION section needs 'Frames:' and 'Frame Time:' lines", n)
        n += 1
        if lines[n - 1].strip():
            header.append((lines[n - 1].strip(), n))
    (frames_line, ln1), (time_line, ln2) = header
    if not frames_line.startswith("Frames:"):
        raise fail(f"expected 'Frames: N', got {frames_line!r}", ln1)
    try:
        n_frames = int(frames_line.split(":", 1)[1])
    except ValueError:
        raise fail(f"expected 'Frames: N' with an integer N, got {frames_line!r}", ln1) from None
    if n_frames < 0:
        raise fail("the number of frames cannot be negative", ln1)
    if not time_line.startswith("Frame Time:"):
        raise fail(f"expected 'Frame Time: seconds', got {time_line!r}", ln2)
    try:
        frame_time = float(time_line.split(":", 1)[1])
    except ValueError:
        raise fail(f"expected 'Frame Time: seconds', got {time_line!r}", ln2) from None
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise fail(f"the frame time must be positive seconds, got {frame_time!r}", ln2)
    data = np.empty((n_frames, n_channels))
    row = 0
    for k in range(n, len(lines)):
        words = lines[k].split()
        if not words:
            continue
        if row >= n_frames:
            raise fail(f"more frame lines than 'Frames: {n_frames}' says", k + 1)
        if len(words) != n_channels:
            raise fail(
                f"{len(words)} values on a frame line; the hierarchy has {n_channels} channels",
                k + 1,
            )
        try:
            data[row] = [float(w) for w in words]
        except ValueError:
            bad = next(w for w in words if not _is_float(w))
            raise fail(f"not a number: {bad!r}", k + 1) from None
        if not np.isfinite(data[row]).all():
            raise fail("a channel value is not finite", k + 1)
        row += 1
    if row < n_frames:
        raise fail(f"the file ends after {row} frames; 'Frames:' says {n_frames}", len(lines))
    return data, frame_time


def _is_float(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def forward_kinematics(bvh: Bvh) -> np.ndarray:
    """(F, J, 3) global joint positions of every frame (file units times the read scale)."""
    F = bvh.n_frames
    J = len(bvh.names)
    pos = np.zeros((F, J, 3))
    if F == 0:
        return pos
    rot: list[Rotation] = []
    col = 0
    for j, chans in enumerate(bvh.channels):
        seq = ""
        angle_cols: list[int] = []
        translation = np.zeros((F, 3))
        for ch in chans:
            if ch in _ROTATIONS:
                seq += _ROTATIONS[ch]
                angle_cols.append(col)
            else:
                translation[:, _POSITIONS[ch]] = bvh.motion[:, col]
            col += 1
        if seq:
            local = Rotation.from_euler(seq, bvh.motion[:, angle_cols], degrees=True)
        else:
            local = Rotation.identity(F)
        local_pos = bvh.offsets[j] + translation
        p = bvh.parents[j]
        if p < 0:
            pos[:, j] = local_pos
            rot.append(local)
        else:
            pos[:, j] = pos[:, p] + rot[p].apply(local_pos)
            rot.append(rot[p] * local)
    return pos
