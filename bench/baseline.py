"""The usual baseline the fit is measured against: least squares per frame, warm-started.

Each frame is its own Ipopt problem (the fit's own casadi problem with one frame and no
smoothness, at most 50 iterations: its last iterate is the frame's answer, since with no frame
to tie it the depth of a near-plane segment converges slowly), started from the previous
frame's answer; the first frame starts from its image
directions tilted out of the plane the way the frame-0 hints say (away from the camera where
there is no hint). The scale (orthographic) or the root depth (pinhole, pinned) must be given:
this is the per-frame solver of the issue's comparison, not a way to find them.
"""

from __future__ import annotations

import numpy as np

from posefit.camera import backproject_pinhole
from posefit.model import Config, Tracks
from posefit.skeleton import forward_kinematics
from posefit.solvers import nlp
from posefit.solvers.fit import PIN
from posefit.solvers.refine import start_prior_weights

TILT = 0.3  # |z| of the first frame's start directions (unit vectors), the hint's side


def per_frame_fit(tracks: Tracks, config: Config) -> np.ndarray:
    """(F, M, 3) m root-relative positions, camera axes; NaN where the root is unseen or an
    evaluation fails. ``config.camera`` carries ``scale`` (orthographic) or ``root_depth``
    (pinhole)."""
    sk = config.skeleton
    cam = config.camera
    pinhole = cam.model == "pinhole"
    if (cam.root_depth if pinhole else cam.scale) is None:
        raise ValueError("per_frame_fit needs [camera] scale (or root_depth for a pinhole)")
    K = len(sk.segments)
    parents = np.asarray(sk.parents)
    # the constrained form, not the fit's chart: the baseline's numbers stay those of record
    layout = nlp.Layout(1, tuple(int(p) for p in parents), pinhole, False, chart=False)
    prob = nlp.get_problem(layout, 50, 1e-8)
    s = cam.fx / cam.root_depth if pinhole else cam.scale  # px per metre at the root
    uv = tracks.uv
    seg = uv[0, 1:] - uv[0, parents]
    start = np.concatenate([np.nan_to_num(seg, nan=0.0) / s, np.full((K, 1), TILT)], axis=1)
    sign = np.ones(K)  # +1: z > 0, away from the camera
    for h in config.hints:
        if h.frame == int(tracks.frames[0]):
            sign[sk.segment_of(h.child)] = -1.0 if h.depth == "toward" else 1.0
    start[:, 2] *= sign
    v = (start / np.linalg.norm(start, axis=1, keepdims=True))[None]
    out = np.full((tracks.n_frames, sk.n_markers, 3), np.nan)
    pw = start_prior_weights(layout, s, sk.lengths)  # the fit's own, tiny
    for i in range(tracks.n_frames):
        if not np.isfinite(uv[i, 0]).all():
            continue
        root = backproject_pinhole(uv[i, 0], cam.root_depth, cam) if pinhole else uv[i, 0]
        x0 = nlp.pack_x(root[None], v)
        p = nlp.pack_p(
            layout,
            uv=np.nan_to_num(uv[i : i + 1]),
            w=np.where(np.isfinite(uv[i, :, 0]), tracks.weight[i], 0.0)[None],
            L=sk.lengths,
            s=s,
            cam=[cam.fx, cam.fy, cam.cx, cam.cy] if pinhole else [1.0, 1.0, 0.0, 0.0],
            lam=0.0,
            coef=np.zeros(0),
            ws=np.zeros(0),
            zp=np.full(1, cam.root_depth if pinhole else 0.0),
            wp=np.full(1, PIN if pinhole else 0.0),
            xref=x0,
            pw=pw,
            delta=5.0,
            d0=np.zeros((1, K, 3)),  # the chart's parameters, unused without it
            e1=np.zeros((1, K, 3)),
            e2=np.zeros((1, K, 3)),
        )
        try:
            x = np.asarray(prob.solver(x0=x0, p=p, lbg=0.0, ubg=0.0)["x"]).ravel()
        except RuntimeError:  # an evaluation error: the frame stays empty
            continue
        if not np.isfinite(x).all():
            continue
        _, vv = nlp.unpack_x(x, layout)
        v = vv / np.linalg.norm(vv, axis=-1, keepdims=True)
        out[i] = forward_kinematics(sk, v[0])
    return out
