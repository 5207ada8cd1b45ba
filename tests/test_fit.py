"""The fit recovers noise-free scenes exactly, for every way of fixing the scale."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from posefit.camera import project_pinhole
from posefit.errors import ConfigError, SolveError
from posefit.model import Camera, Config, Hint, ScaleSpec, Segment, Tracks
from posefit.pipeline import solve
from posefit.skeleton import make_skeleton
from posefit.solvers.fit import solve_fit
from posefit.solvers.hints import uninformative_hints
from posefit.solvers.init import ray_sphere
from posefit.synthetic import tilted_hints
from scenes import ARM, BODY17, TREE, directions, first_frame_hints, mpjpe, scene, signs_of

EXACT = 1e-6  # m
TINY = {"smoothness": 1e-9}  # the smoothness term biases toward less acceleration: ~0 here


def with_hints(config, xyz, frame=0):
    return dataclasses.replace(config, hints=first_frame_hints(xyz, config.skeleton, frame))


def in_plane_scene(segments=ARM, F=120, **kw):
    """All segments lie in the image plane at frame 0 (the seed's precondition 4)."""
    d = directions(F, len(segments), seed=3, in_plane_at_0=True)
    return scene(segments, F=F, d=d, **kw)


def test_given_scale_is_exact():
    tracks, config, xyz, _ = scene(TREE, F=150, scale=300.0)
    result = solve_fit(tracks, with_hints(config, xyz), **TINY)
    assert mpjpe(result.poses.xyz, xyz) < EXACT
    assert result.scale == 300.0 and result.scale_source == "given"
    assert result.status == ["ok"] * 150
    assert np.allclose(result.uv_fit, tracks.uv, atol=1e-4)


def test_default_smoothness_is_within_a_millimetre_on_noise_free_data():
    tracks, config, xyz, _ = scene(TREE, F=150, scale=300.0)
    result = solve_fit(tracks, with_hints(config, xyz))
    assert mpjpe(result.poses.xyz, xyz) < 1e-3
    assert result.info["smoothness_weight"] == 0.05


@pytest.mark.parametrize(
    "spec",
    [
        ScaleSpec("segment_in_plane", segment=("shoulder", "elbow"), frame=0),
        ScaleSpec("widest_segment", segment=("elbow", "wrist")),
    ],
)
def test_rules_on_a_segment_in_the_image_plane_are_exact(spec):
    tracks, config, xyz, _ = in_plane_scene(scale=250.0, spec=spec)
    config = dataclasses.replace(config, camera=Camera())
    # read raw (the seed's rule), the rule is exact noise-free
    result = solve_fit(tracks, with_hints(config, xyz, frame=8), scale_smoothing=0, **TINY)
    assert result.scale == pytest.approx(250.0, rel=1e-9)
    assert result.scale_source == spec.source
    assert mpjpe(result.poses.xyz, xyz) < EXACT
    # read on the smoothed length (the default), the widest frame's peak is lowered by what
    # noise would add to a max (noise-free, the smoothing's residual: 5e-5 here); within
    # the "exact", 1 mm
    result = solve_fit(tracks, with_hints(config, xyz, frame=8), **TINY)
    assert result.scale == pytest.approx(250.0, rel=1e-4)
    assert mpjpe(result.poses.xyz, xyz) < 1e-3


def test_the_widest_segment_rule_is_read_on_its_smoothed_length():
    # at 1 px the widest frame's raw length is a max over noisy frames, biased up (+3 to
    # +7 % on these draws), and a scale even 0.5 % too large hides plane passings from the
    # sign stage
    spec = ScaleSpec("widest_segment", segment=("elbow", "wrist"))
    for seed in range(4):
        tracks, config, _, _ = in_plane_scene(scale=250.0, noise=1.0, seed=seed)
        config = dataclasses.replace(config, camera=Camera(), scale=spec)
        raw = solve_fit(tracks, config, scale_smoothing=0, refine=False).scale
        smoothed = solve_fit(tracks, config, refine=False).scale
        assert raw / 250.0 - 1 > 0.03
        assert abs(smoothed / 250.0 - 1) < 0.015


def test_reference_distance_is_exact():
    spec = ScaleSpec("reference_distance", points=((10.0, 20.0), (10.0, 120.0)), distance=0.5)
    tracks, config, xyz, _ = scene(ARM, scale=200.0, spec=spec)
    config = dataclasses.replace(config, camera=Camera())
    result = solve_fit(tracks, with_hints(config, xyz), **TINY)
    assert result.scale == pytest.approx(200.0)
    assert mpjpe(result.poses.xyz, xyz) < EXACT


def test_min_feasible_where_the_true_scale_is_attained():
    tracks, config, xyz, _ = in_plane_scene(TREE, scale=250.0, spec=ScaleSpec("min_feasible"))
    config = dataclasses.replace(config, camera=Camera(), scale=ScaleSpec("min_feasible"))
    result = solve_fit(tracks, with_hints(config, xyz, frame=8), scale_smoothing=0, **TINY)
    assert result.scale == pytest.approx(250.0, rel=1e-9)
    assert mpjpe(result.poses.xyz, xyz) < EXACT
    assert any("lower bound" in w for w in result.warnings)
    # the default, temporally smoothed estimate keeps a smooth peak to 4th order
    smoothed = solve_fit(tracks, config, refine=False)
    assert smoothed.scale == pytest.approx(250.0, rel=2e-4)


def test_min_feasible_is_less_biased_by_noise_than_the_plain_max():
    tracks, config, _xyz, _ = in_plane_scene(TREE, F=200, scale=250.0, noise=1.0)
    config = dataclasses.replace(config, camera=Camera(), scale=ScaleSpec("min_feasible"))
    robust = solve_fit(tracks, config, refine=False)
    plain = robust.info["scale"]["plain_max"]
    assert plain > 250.0
    assert abs(robust.scale - 250.0) < abs(plain - 250.0)


PINHOLE = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=3.0)


def test_pinhole_with_given_root_depth():
    tracks, config, xyz, _extra = scene(TREE, F=120, camera=PINHOLE)
    result = solve_fit(tracks, with_hints(config, xyz), **TINY)
    assert np.allclose(result.root_depth, 3.0, atol=1e-6)
    assert result.scale is None and result.info["scale"]["depth"] == "pinned"
    assert np.abs(result.uv_fit - tracks.uv).max() < 1e-3
    # not exact: the branch labels (depth order) and the ray intersections disagree in a few
    # frames of segments nearly perpendicular to the ray (see init.perspective_chain)
    assert mpjpe(result.poses.xyz, xyz) < 5e-3
    assert (result.signs == signs_of(xyz, config.skeleton)).all()


def test_pinhole_with_free_root_depth_fits_the_image():
    camera = dataclasses.replace(PINHOLE, root_depth=None)
    tracks, config, xyz, _extra = scene(TREE, F=120, camera=camera, depth_motion=0.3)
    config = dataclasses.replace(config, scale=ScaleSpec("min_feasible"))
    result = solve_fit(tracks, with_hints(config, xyz), depth_prior=0.0, **TINY)
    assert result.info["scale"]["depth"] == "free per frame (smooth)"
    assert np.isfinite(result.root_depth).all() and (result.root_depth > 0).all()
    assert np.abs(result.uv_fit - tracks.uv).max() < 0.5
    # perspective barely pins the depth: it is not recovered (reported, not asserted)


def test_pipeline_dispatches_to_the_fit():
    tracks, config, xyz, _ = scene(ARM)
    result = solve(tracks, with_hints(config, xyz), smoothness=1e-9)
    assert result.method == "optimize"
    assert mpjpe(result.poses.xyz, xyz) < EXACT


def test_windows_join_without_seams():
    tracks, config, xyz, _ = scene(ARM, F=260)
    result = solve_fit(tracks, with_hints(config, xyz), window=60, overlap=10, **TINY)
    assert len(result.info["windows"]) == 5
    assert mpjpe(result.poses.xyz, xyz) < EXACT


def test_frame_gaps_are_allowed():
    tracks, config, xyz, _ = scene(ARM, F=150)
    keep = np.r_[0:60, 70:150]
    gapped = Tracks(tracks.markers, tracks.frames[keep], tracks.uv[keep], tracks.weight[keep])
    result = solve_fit(gapped, with_hints(config, xyz), **TINY)
    assert mpjpe(result.poses.xyz, xyz[keep]) < EXACT


def test_unknown_option_and_bad_values_are_config_errors():
    tracks, config, _, _ = scene(ARM, F=20)
    with pytest.raises(ConfigError, match="unknown fit option"):
        solve_fit(tracks, config, smoothnes=1.0)
    bad = dataclasses.replace(config, options={"fit": {"loss": "cauchy"}}, source="arm.toml")
    with pytest.raises(ConfigError, match=r"arm\.toml:fit\.loss"):
        solve_fit(tracks, bad)


def test_nothing_seen_is_a_solve_error():
    tracks, config, _, _ = scene(ARM, F=10)
    empty = Tracks(tracks.markers, tracks.frames, np.full_like(tracks.uv, np.nan), tracks.weight)
    with pytest.raises(SolveError, match="no marker"):
        solve_fit(empty, config)


def _close_arm_errors(seeds=range(6)) -> list[float]:
    """MPJPE (m) of the arm 1.5 m from a pinhole camera (segments 0.2 and 0.17 of the depth),
    0.5 px noise, root depth given, frame-0 hints."""
    from posefit.camera import project_pinhole
    from posefit.model import Config
    from posefit.skeleton import forward_kinematics
    from scenes import skeleton_of

    cam = Camera(model="pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=1.5)
    sk = skeleton_of(ARM)
    out = []
    for seed in seeds:
        xyz = forward_kinematics(sk, directions(120, 2, seed))
        noise = 0.5 * np.random.default_rng(seed).standard_normal((120, 3, 2))
        uv = project_pinhole(xyz + np.array([0.0, 0.0, 1.5]), cam) + noise
        tracks = Tracks(sk.markers, np.arange(120), uv, np.ones((120, 3)))
        config = Config(sk, cam, ScaleSpec("given"), first_frame_hints(xyz, sk), {})
        out.append(mpjpe(solve_fit(tracks, config).poses.xyz, xyz))
    return out


def _video_arm_error() -> float:
    """MPJPE (m) of posefit.video.scenes.arm, 1.6 m from a pinhole camera, 0.5 px noise,
    root depth given, hinted toward at frame 0."""
    from posefit.camera import project_pinhole
    from posefit.model import Config, Hint
    from posefit.video.scenes import arm

    sk, pts = arm(120, 30.0)
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=pts[0, 0, 2])
    uv = project_pinhole(pts, cam) + 0.5 * np.random.default_rng(0).standard_normal((120, 3, 2))
    tracks = Tracks(sk.markers, np.arange(120), uv, np.ones((120, 3)))
    hints = (Hint(0, "elbow", "toward"), Hint(0, "wrist", "toward"))
    result = solve_fit(tracks, Config(sk, cam, ScaleSpec("given"), hints, {}))
    return mpjpe(result.poses.xyz, pts - pts[:, :1])


def test_segments_long_against_their_depth_are_read_exactly():
    # at 1.5 m weak perspective at the parent's depth misreads a tilted forearm's tilt (its
    # wrist is 10 % nearer or farther than its elbow, 106 mm so); read on the child's pixel
    # ray, every seed within 5 mm
    assert max(_close_arm_errors()) < 0.005
    assert _video_arm_error() < 0.005


def test_segments_off_the_optical_axis_are_read_exactly():
    # an arm hanging below the optical axis at 3 m, noise-free: read by weak perspective at
    # the elbow's depth, the forearm's depth component shifts the wrist's pixel along the arm
    # and a 0.25 L tilt read as cos > 1 (in the plane); two crossings became none, 63.5 mm
    from posefit.camera import project_pinhole
    from posefit.model import Config
    from posefit.synthetic import arm_motion

    pts, sk = arm_motion((0.30, 0.25), n_frames=150, depth=3.0)
    cam = Camera("pinhole", fx=1400.0, fy=1400.0, cx=960.0, cy=540.0, root_depth=3.0)
    tracks = Tracks(sk.markers, np.arange(150), project_pinhole(pts, cam), np.ones((150, 3)))
    rel = pts - pts[:, :1]
    config = Config(sk, cam, ScaleSpec("given"), tilted_hints(rel, sk, tracks.frames), {})
    assert mpjpe(solve_fit(tracks, config).poses.xyz, rel) < 1e-3


def _pinhole_scene(segments, seed: int, noise: float):
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640, cy=360)
    tracks, config, xyz, extra = scene(segments, F=150, seed=seed, camera=cam, noise=noise)
    depth = float(np.median(extra["root"][:, 2]))  # about 3 m
    config = dataclasses.replace(
        config,
        camera=dataclasses.replace(cam, root_depth=depth),
        hints=first_frame_hints(xyz, config.skeleton),
    )
    return tracks, config, xyz


def test_a_noise_free_pinhole_arm_is_exact_whatever_its_motion():
    # weak perspective at the parent's depth has an error of its own (a tilted segment's far
    # end looks smaller): taken for exact on noise-free tracks, it misjudged plane passings
    # on 3 of these 6 seeds (54-121 mm)
    errors = []
    for s in range(6):
        tracks, config, xyz = _pinhole_scene(ARM, s, 0.0)
        errors.append(mpjpe(solve_fit(tracks, config).poses.xyz, xyz))
    assert max(errors) < 1e-3, errors


def test_pinhole_sign_passes_settle_the_parents_depths():
    # a parent's depth comes from the signs of the segments above it: two passes left body17
    # at 3 m at 73 mm over these seeds, passes until the signs settle at 36 mm
    errors = []
    for s in range(4):
        tracks, config, xyz = _pinhole_scene(BODY17, s, 1.0)
        errors.append(mpjpe(solve_fit(tracks, config).poses.xyz, xyz))
    assert np.mean(errors) < 0.045, errors


def test_a_near_arm_read_on_its_rays_stays_exact_with_little_noise():
    # posefit.video.scenes' arm at 1.6 m (both segments read on their children's rays) with
    # 0.005 px of noise: a weak-perspective noise floor put on such segments too took it from
    # 0.2 to 40 mm (bench/tracking.py's video -> 3D rows)
    from posefit.camera import project_pinhole
    from posefit.model import Config, Hint
    from posefit.video.scenes import arm

    skeleton, pts = arm(240, 30.0)
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=643.5, cy=357.5)
    uv = project_pinhole(pts, cam) + np.random.default_rng(0).normal(0, 0.005, (*pts.shape[:2], 2))
    tracks = Tracks(skeleton.markers, np.arange(len(pts)), uv, np.ones(uv.shape[:2]))
    hints = (Hint(0, "elbow", "toward"), Hint(0, "wrist", "toward"))
    camera = dataclasses.replace(cam, root_depth=float(pts[0, 0, 2]))
    config = Config(skeleton, camera, ScaleSpec("given"), hints, {})
    assert mpjpe(solve_fit(tracks, config).poses.xyz, pts - pts[:, :1]) < 1e-3


def test_pinhole_with_hints_where_the_segments_are_tilted():
    # frame-0 hints near the image plane are ambiguous through a pinhole (both mirror points
    # of the child's ray can be nearer than the parent): these scenes at 3 m score 36.6 mm
    # (tree, noise-free) and 44.5 mm (body17, 1 px) so; with the hints where each segment is
    # most tilted, 0.8 and 10.0 mm
    errors = {"tree": [], "body17": []}
    for name, segs, noise, seeds in (
        ("tree", TREE, 0.0, range(6)),
        ("body17", BODY17, 1.0, range(4)),
    ):
        for s in seeds:
            tracks, config, xyz = _pinhole_scene(segs, s, noise)
            hints = tilted_hints(xyz, config.skeleton, tracks.frames)
            config = dataclasses.replace(config, hints=hints)
            errors[name].append(mpjpe(solve_fit(tracks, config).poses.xyz, xyz))
    assert np.mean(errors["tree"]) < 0.002, errors
    assert np.mean(errors["body17"]) < 0.015, errors


def test_a_pinhole_hint_both_readings_satisfy_is_not_used():
    # the noise-free tree at 3 m, seed 4: at frame 0 both points where the neck's and the
    # elbow's pixel rays meet their segment's sphere lie nearer the camera than the parent,
    # so "toward" cannot choose; read as "the nearer point" it mirrored them (219 mm)
    tracks, config, xyz = _pinhole_scene(TREE, 4, 0.0)
    result = solve_fit(tracks, config)
    vague = [w for w in result.warnings if "cannot choose between them" in w]
    assert [w.split(":")[0] for w in vague] == [
        "hint at frame 0 (neck)",
        "hint at frame 0 (elbow_r)",
    ]
    assert mpjpe(result.poses.xyz, xyz) < 0.01
    # and not using them is all that happens: the fit without them in the config is the same
    kept = tuple(h for h in config.hints if h.child not in ("neck", "elbow_r"))
    assert solve_fit(tracks, dataclasses.replace(config, hints=kept)).poses.xyz == pytest.approx(
        result.poses.xyz, abs=1e-6
    )


def test_a_pinhole_hint_where_the_segment_lies_across_its_ray_is_not_used():
    # 0.9 m off the optical axis, the upper arm starts across its elbow's pixel ray (one
    # reading, the elbow 0.11 L nearer the camera than the shoulder from where it is in the
    # image alone) and then turns away along the ray. The true "toward" at frame 0 was read
    # as "the nearer point" for the whole run and mirrored it (386 mm), reported as decided
    # by the hint; the CMU walk's shoulders so, docs/method.md stage 2 (session 11).
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0, root_depth=3.0)
    F, L = 60, 0.30
    root = np.array([0.9, 0.1, 3.0])
    tilt = 0.35 * (1 - np.cos(np.pi * np.arange(F) / (F - 1)))  # rad, out of the ray's normal
    xyz = np.zeros((F, 2, 3))
    xyz[:, 0] = root
    for f in range(F):
        across = np.array([1.0, 0.3, 0.0]) / np.linalg.norm([1.0, 0.3, 0.0])
        child = root + L * across
        for _ in range(30):  # the child's own ray, found by iteration
            ray = child / np.linalg.norm(child)
            across = across - (across @ ray) * ray
            across /= np.linalg.norm(across)
            child = root + L * (np.cos(tilt[f]) * across + np.sin(tilt[f]) * ray)
        xyz[f, 1] = child
    uv = project_pinhole(xyz, cam)
    skeleton = make_skeleton("shoulder", [Segment("shoulder", "elbow", 0.998 * L)])
    tracks = Tracks(skeleton.markers, np.arange(F), uv, np.ones((F, 2)))
    assert xyz[0, 1, 2] < root[2]  # the hint is true in camera Z
    config = Config(skeleton, cam, ScaleSpec("given"), (Hint(0, "elbow", "toward"),), {})
    result = solve_fit(tracks, config)
    assert result.info["signs"]["shoulder-elbow"]["decided_by"] == "unresolved"
    assert any(w.startswith("hint at frame 0 (elbow)") and "not used" in w for w in result.warnings)
    assert any("not fixed by [[hints]]" in w for w in result.warnings)


def test_a_one_point_pinhole_reading_keeps_a_hint_it_does_not_satisfy():
    # the elbow's ray passes 1 mm beyond the sphere of the upper arm's length: one reading,
    # 0.02 m farther than the shoulder. "away" it satisfies: the hint cannot choose; "toward"
    # only a reading on the near side can meet (the true one, hidden by noise), so it holds
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    skeleton = make_skeleton("shoulder", [Segment("shoulder", "elbow", 0.30)])
    shoulder = np.array([-0.5, 0.0, 3.0])
    ray = np.array([-0.2, 0.0, 3.0]) / np.linalg.norm([-0.2, 0.0, 3.0])
    across = np.array([1.0, 0.0, 0.0]) - ray[0] * ray
    elbow = shoulder + 0.301 * across / np.linalg.norm(across)  # the ray's point nearest
    assert elbow[2] > shoulder[2]
    uv = project_pinhole(np.stack([shoulder, elbow])[None], cam)
    points = np.stack([shoulder, elbow])[None]
    seen = np.ones((1, 2), dtype=bool)
    why = uninformative_hints([(0, 0, -1), (0, 0, 1)], uv, seen, points, skeleton, cam)
    assert why == ["one", ""]


def test_a_pinhole_hint_must_choose_at_both_places_of_its_parent():
    # the elbow at the first pass's place E1, or at the other point of its pixel's ray E2 (its
    # own sign mirrored): at E1 the wrist's two readings lie either side of the elbow's depth,
    # at E2 both nearer. "toward" then chooses only if the first pass had the elbow right
    # (CMU walk: a knee it had mirrored made "toward" pick an ankle 0.55 L nearer where the
    # truth was 0.1 L farther); "away" can choose at both places (at E2 only the farther
    # reading can come to meet it)
    cam = Camera("pinhole", fx=1000.0, fy=1000.0, cx=640.0, cy=360.0)
    skeleton = make_skeleton(
        "shoulder", [Segment("shoulder", "elbow", 0.30), Segment("elbow", "wrist", 0.25)]
    )
    shoulder = np.array([0.7015, -0.5625, 3.0])
    e1 = shoulder + 0.3 * np.array([-0.5489, 0.8344, -0.0501]) / np.linalg.norm(
        [-0.5489, 0.8344, -0.0501]
    )
    wrist = e1 + 0.25 * np.array([0.5957, -0.5764, -0.5593]) / np.linalg.norm(
        [0.5957, -0.5764, -0.5593]
    )
    points = np.stack([shoulder, e1, wrist])[None]
    uv = project_pinhole(points, cam)
    q, near, far = ray_sphere(uv[0, 1], shoulder, 0.30, cam)
    e2 = q * (far if abs(near - e1[2]) < abs(far - e1[2]) else near)
    _, n1, f1 = ray_sphere(uv[0, 2], e1, 0.25, cam)
    _, _, f2 = ray_sphere(uv[0, 2], e2, 0.25, cam)
    assert n1 < e1[2] < f1 and f2 < e2[2]  # the geometry the test is about
    seen = np.ones((1, 3), dtype=bool)
    why = uninformative_hints([(0, 1, 1), (0, 1, -1)], uv, seen, points, skeleton, cam)
    assert why == ["parent", ""]


def test_the_segment_in_plane_rule_reads_its_frame_raw_even_at_a_sharp_peak():
    # a fast segment crossing the image plane at the reference frame: its image length
    # peaks sharply there, and a smoothed reading fell short (a double pendulum's second
    # link: 1.8 %, 196 mm against 67 read raw); one frame's length has unbiased noise, so it is kept
    F = 120
    t = np.arange(F)
    z = 0.9 * np.tanh(-0.5 * (t - 60))
    r = np.sqrt(1 - z**2)
    d = np.stack([r, 0 * t, z], axis=-1)[:, None, :]
    spec = ScaleSpec("segment_in_plane", segment=("a", "b"), frame=60)
    tracks, config, xyz, _ = scene([("a", "b", 0.5)], F=F, scale=300.0, d=d, spec=spec)
    config = dataclasses.replace(config, camera=Camera())
    assert solve_fit(tracks, with_hints(config, xyz), refine=False).scale == pytest.approx(
        300.0, rel=1e-9
    )
