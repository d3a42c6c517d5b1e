"""Degenerate views (fewer than 6 points, one board line) are left out with a reason, not fatal."""

from __future__ import annotations

import numpy as np

from planecal.models.camera import Camera
from planecal.observations import Observations, View
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers.rig import calibrate_rig
from planecal.solvers.single import check_views, view_problem

CAM = Camera("pinhole", np.array([800.0, 800.0, 320.0, 240.0, 0.0]), (640, 480))


def _obs(rng, n=6, names=None):
    board = planar_grid(8, 6, 30.0)
    poses = random_views(rng, n, CAM, board, distance=(700.0, 900.0))
    return synthesize(CAM, poses, board, 0.1, rng, names=names)


def _row_view(obs, name, k=8):
    """The first row of a view's board only: collinear plane points."""
    v = obs.views[0]
    return View(name, v.object_points[:k], v.image_points[:k], np.arange(k))


def test_view_problem():
    v = View("a", np.c_[np.arange(8.0), np.zeros(8), np.zeros(8)], np.c_[np.arange(8.0), np.arange(8.0)])
    assert "one line" in view_problem(v)
    w = View("b", np.c_[np.arange(5.0), np.arange(5.0) % 2, np.zeros(5)], np.zeros((5, 2)))
    assert "5 points" in view_problem(w)


def test_single_camera_goes_on_and_says_why(rng):
    from planecal.solvers.single import calibrate

    obs = _obs(rng)
    bad = Observations(obs.image_size, obs.views + [_row_view(obs, "row"),
                                                    View("few", obs.views[1].object_points[:4],
                                                         obs.views[1].image_points[:4])], target=obs.target)
    kept, dropped = check_views(bad)
    assert set(dropped) == {"row", "few"} and len(kept) == len(obs)
    assert kept.skipped_reasons == dropped and {"row", "few"} <= set(kept.skipped)
    res = calibrate(bad, distortion="none")
    assert res.init["skipped_views"].keys() == {"row", "few"}
    np.testing.assert_allclose(res.camera.params[:4], CAM.params[:4], rtol=5e-3)


def test_rig_calibration_is_not_lost_to_a_collinear_view():
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize

    scene = random_rig_scene(2, 6, np.random.default_rng(3), skew=False)
    rig = rig_synthesize(scene, 0.1, np.random.default_rng(4))
    name = list(rig.cameras)[1]
    o = rig.cameras[name]
    # that camera sees its last frame only as one row of the board (a partly seen board)
    v = o.views[-1]
    row = np.flatnonzero(np.abs(v.object_points[:, 1] - v.object_points[0, 1]) < 1e-9)
    views = o.views[:-1] + [View(v.name, v.object_points[row], v.image_points[row],
                                 None if v.ids is None else v.ids[row])]
    rig.cameras[name] = Observations(o.image_size, views, target=o.target)
    res = calibrate_rig(rig, distortion="none")
    assert res.rms < 1.0


def test_the_vectorised_view_check_agrees_with_an_svd_per_view():
    """``view_problems`` (closed-form 2x2 scatter per view) against the SVD of each view's centred
    board XY: random views, exactly collinear ones, repeated points, near-collinear (1e-9) and
    tiny (1e-290) coordinates."""
    from planecal.solvers.single import MIN_VIEW_POINTS, view_problems

    rng = np.random.default_rng(0)
    views = []
    for k in range(300):
        n = int(rng.integers(1, 20))
        xy = rng.normal(size=(n, 2)) * rng.uniform(0.001, 1000) * (1e-290 if k % 13 == 0 else 1.0)
        if k % 5 == 0:
            xy[:, 1] = 3 * xy[:, 0] + 1
        if k % 7 == 0:
            xy[:] = xy[0]
        if k % 11 == 0:
            xy[:, 1] = 2 * xy[:, 0] + rng.normal(size=n) * 1e-9 * np.abs(xy[:, 0]).max()
        views.append(xy)
    got = view_problems(np.concatenate(views), np.array([len(v) for v in views]))
    for xy, g in zip(views, got):
        if len(xy) < MIN_VIEW_POINTS:
            assert g == f"{len(xy)} points, at least {MIN_VIEW_POINTS} needed"
            continue
        sv = np.linalg.svd(xy - xy.mean(0), compute_uv=False)
        assert (g is None) == bool(sv[1] > 1e-6 * sv[0]), (xy, g, sv)


def _flatten(v):
    """A view whose image points all lie on one image row (plane points spanning the board): the
    homography refuses it."""
    img = v.image_points.copy()
    img[:, 1] = 200.0
    return View(v.name, v.object_points, img, v.ids)


def test_a_view_with_collinear_image_points_is_named_by_its_name(rng):
    """Sixth round: reached from calibrate / calibrate_rig the homography's refusal named the batch
    position (``views [3]``), not the view (``view 'v3'``) nor, in a rig, the camera."""
    import pytest

    from planecal import DegenerateGeometryError
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.single import calibrate

    obs = _obs(rng, names=[f"left{i:02d}.png" for i in range(6)])
    bad = Observations(obs.image_size, obs.views[:3] + [_flatten(obs.views[3])] + obs.views[4:])
    with pytest.raises(DegenerateGeometryError,
                       match=r"^homography: the image points of view 'left03.png' are collinear or coincident\nhint"):
        calibrate(bad, distortion="none")
    rig = rig_synthesize(random_rig_scene(2, 6, np.random.default_rng(3), skew=False), 0.1, np.random.default_rng(4))
    name = list(rig.cameras)[1]
    o = rig.cameras[name]
    rig.cameras[name] = Observations(o.image_size, o.views[:2] + [_flatten(o.views[2])] + o.views[3:])
    for method in ("factorization", "smz"):
        with pytest.raises(DegenerateGeometryError, match=rf"^camera {name!r}: homography: the image points of "
                           rf"view {o.views[2].name!r} are collinear"):
            calibrate_rig(rig, distortion="none", method=method)
