"""Tree crowns hiding the intruder, by geometry (flightsim.render.line_of_sight): against the
renderer's own depth test, and in the simulated onboard tracker."""

from __future__ import annotations

import math

import numpy as np
import pytest

from flightsim.render.frames import body_to_world
from flightsim.render.line_of_sight import BROADLEAF_ELLIPSOID, CONIFER_CONES, CrownOcclusion, outline_points
from flightsim.render.scene import SceneConfig, Trees, build_scene
from flightsim.render.truth import IntruderProjector
from flightsim.state import Pose


@pytest.fixture(scope="module")
def scene():
    return build_scene(SceneConfig(seed=0))


def _outline(position: tuple[float, float, float], yaw: float = 0.0) -> np.ndarray:
    return body_to_world(outline_points(IntruderProjector.iris().points_body), position, (0.0, 0.0, yaw))


def _one_tree(conifer: bool) -> Trees:
    # a 10 m tree, 10 m wide, on flat ground at the origin
    return Trees(np.zeros((1, 2)), np.zeros(1), np.full(1, 10.0), np.full(1, 3.0), np.array([conifer]))


@pytest.mark.parametrize("conifer", [True, False])
def test_a_crown_between_hides_and_the_open_sky_does_not(conifer: bool) -> None:
    occ = CrownOcclusion(_one_tree(conifer))
    mid = -(0.45 if conifer else 0.68) * 10.0 + 0.3  # a height inside the crown (NED down)
    assert occ.hidden_share((-8.0, 0.0, mid), _outline((8.0, 0.0, mid))) == 1.0
    assert occ.hidden_share((-8.0, 0.0, -15.0), _outline((8.0, 0.0, -15.0))) == 0.0  # above the tree
    assert occ.hidden_share((-8.0, 6.0, mid), _outline((8.0, 6.0, mid))) == 0.0  # beside it
    # half behind the crown's edge: some points hidden, not all
    (z0, z1, r0), (_, _, r2) = CONIFER_CONES
    edge = (max(r0 * (z1 - 0.45) / (z1 - z0), r2) if conifer else BROADLEAF_ELLIPSOID[1]) * 10.0
    share = occ.hidden_share((-8.0, edge, mid), _outline((8.0, edge, mid)))
    assert 0.0 < share < 1.0


def test_the_eye_inside_a_crown_sees_through_it_as_the_renderer_does() -> None:
    occ = CrownOcclusion(_one_tree(False))
    mid = -6.8 + 0.3
    assert occ.hidden_share((0.5, 0.0, mid), _outline((12.0, 0.0, mid))) == 0.0
    assert occ.hidden_share((-12.0, 0.0, mid), _outline((0.5, 0.0, mid))) == 1.0  # the intruder inside: hidden


def test_bad_input_is_not_hidden_and_bad_settings_refused(scene) -> None:
    occ = CrownOcclusion(scene.trees)
    assert occ.hidden_share((0.0, 0.0, float("nan")), _outline((5.0, 0.0, -10.0))) == 0.0
    assert occ.hidden_share((0.0, 0.0, -10.0), np.zeros((0, 3))) == 0.0
    with pytest.raises(ValueError):
        CrownOcclusion(scene.trees, step_m=0.0)


def test_the_geometry_agrees_with_the_renderers_depth_test(scene) -> None:
    """Lines of sight past the scene's own trees, at crown height, judged both ways; the renderer's
    probe (chase losses) is the reference. Lines whose eye is inside a crown are left out (both treat
    them alike by design, but the probe's narrow camera can clip the crown at its near plane)."""
    from chase.losses import OcclusionProbe

    probe = OcclusionProbe(scene_seed=0)
    occ = CrownOcclusion(scene.trees)
    trees = scene.trees
    rng = np.random.default_rng(1)
    agree = judged = hidden = 0
    near = np.flatnonzero(np.hypot(trees.ne[:, 0], trees.ne[:, 1]) < 150.0)
    while judged < 120:
        k = int(rng.choice(near))
        ground_up, h = -float(trees.base_down[k]), float(trees.height[k])
        a, offset = rng.uniform(0, 2 * math.pi), rng.uniform(-1.5, 1.5) * float(trees.radius[k])
        u, v = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
        eye_ne = trees.ne[k] - rng.uniform(3, 15) * u + offset * v
        target_ne = trees.ne[k] + rng.uniform(3, 15) * u + offset * v
        eye = (*eye_ne, -(ground_up + rng.uniform(0.2, 1.2) * h))
        target = (*target_ne, -(ground_up + rng.uniform(0.2, 1.2) * h))
        if occ._inside(np.asarray(eye)[None], np.arange(len(trees.height))).any():
            continue
        geometric = occ.hidden_share(eye, _outline(target)) > 0.5
        rendered = probe.hidden_share(eye, target, 0.0) > 0.5
        judged += 1
        agree += geometric == rendered
        hidden += rendered
    assert hidden > 20  # the sample holds both kinds of line
    assert agree / judged >= 0.9, f"agreement {agree}/{judged}"


def test_the_tracker_misses_an_intruder_behind_a_crown_only_when_asked(scene) -> None:
    from autopilot_bridge.mavlink.camera import CameraComponent, CameraComponentConfig
    from autopilot_bridge.tracker_model import TrackerModel

    trees = scene.trees
    k = int(np.argmin(np.hypot(trees.ne[:, 0], trees.ne[:, 1])))
    n, e = (float(x) for x in trees.ne[k])
    down = float(trees.base_down[k] - 0.45 * trees.height[k])
    u = np.array([n, e]) / math.hypot(n, e)
    chaser = Pose((n - 9 * u[0], e - 9 * u[1], down), (0.0, 0.0, math.atan2(u[1], u[0])))
    intruder = Pose((n + 9 * u[0], e + 9 * u[1], down))
    exact = TrackerModel(miss_probability=0.0, false_alarm_probability=0.0)
    reports = {}
    for occlusion in (False, True):
        cam = CameraComponent(CameraComponentConfig(mode="tracker", tracker=exact, tracker_occlusion=occlusion),
                              lambda: (chaser, intruder))
        reports[occlusion] = cam._report(0.0)
        assert cam.hidden_share(chaser, intruder) > 0.5
    assert reports[False] is not None and reports[True] is None
