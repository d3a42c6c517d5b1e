"""planecal.solvers.rig.orient: the point order of a symmetric board made the same in every camera of a rig."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from planecal.geometry.pose import Pose
from planecal.geometry.rotation import Rz
from planecal.observations import Observations, RigObservations
from planecal.sim.rig_scene import random_rig_scene
from planecal.sim.rig_scene import synthesize as rig_synthesize
from planecal.sim.scene import planar_grid
from planecal.solvers.rig import calibrate_rig
from planecal.solvers.rig.orient import board_symmetries

from conftest import confirm_equal


def test_the_turns_that_map_a_board_onto_itself():
    assert [k for k, _ in board_symmetries(planar_grid(8, 6, 30.0)[:, :2])] == [2]
    assert [k for k, _ in board_symmetries(planar_grid(7, 7, 30.0)[:, :2])] == [1, 2, 3]
    xy = planar_grid(8, 6, 30.0)[:, :2]
    for k, p in board_symmetries(xy):
        d = xy - xy.mean(0)
        a = 0.5 * np.pi * k
        turned = d @ np.array([[np.cos(a), np.sin(a)], [-np.sin(a), np.cos(a)]])
        confirm_equal(d[p], turned, atol=1e-12, what=f"xy[p] is the turn by {k} x 90 deg")
    acircles = np.array([[(2 * i + j % 2) * 10.0, j * 10.0] for j in range(5) for i in range(4)])  # rows odd
    assert board_symmetries(acircles) == []
    assert board_symmetries(xy[:-1]) == []  # a partial view of it


def _rolled_rig(seed: int, cols: int, rows: int, roll_deg: float):
    """3 cameras, camera cam1 rolled about its axis; returns the scene and the observations with cam1's
    views in the order a detector gives a symmetric board (following the image), and the true ones."""
    scene = random_rig_scene(3, 10, np.random.default_rng(seed), skew=False, cols=cols, rows=rows, model="opencv5")
    roll = Pose(Rz(np.deg2rad(roll_deg)), np.zeros(3))
    scene = dataclasses.replace(scene, cam_from_ref=[scene.cam_from_ref[0], roll @ scene.cam_from_ref[1],
                                                     scene.cam_from_ref[2]])
    true = rig_synthesize(scene, 0.2, np.random.default_rng(seed + 10))
    k = int(round(roll_deg / 90.0)) % 4
    p = dict(board_symmetries(scene.board[:, :2]))[k]
    o = true.cameras["cam1"]
    # the detector labels point i with the image of the board point the turn puts there: u_det[i] = u[p[i]]
    views = [dataclasses.replace(v, image_points=v.image_points[p].copy()) for v in o.views]
    detected = RigObservations(dict(true.cameras) | {"cam1": Observations(o.image_size, views, o.target, o.units)})
    return scene, true, detected


@pytest.mark.parametrize("seed, cols, rows, roll", [(0, 8, 6, 180.0), (2, 8, 6, 180.0), (4, 7, 5, 180.0),
                                                    (1, 7, 7, 90.0), (3, 7, 7, 270.0)])
def test_a_rolled_camera_of_a_symmetric_board_gives_the_calibration_of_the_true_order(seed, cols, rows, roll):
    """Without the turn the rig did not converge (RMS 5.6 px) or stopped at singular normal equations."""
    scene, true, detected = _rolled_rig(seed, cols, rows, roll)
    ref = calibrate_rig(true)
    r = calibrate_rig(detected)
    assert r.init["turned_views"] == {"cam1": [v.name for v in detected.cameras["cam1"].views]}
    assert "turned_views" not in ref.init
    for n in ref.cameras:
        confirm_equal(r.cameras[n].camera.params, ref.cameras[n].camera.params, rtol=1e-7, atol=1e-9, what=n)
    rel, truth = r.relative_pose("cam1", "cam0"), scene.cam_from_ref[1] @ scene.cam_from_ref[0].inverse()
    assert np.degrees(np.arccos(np.clip((np.trace(rel.R.T @ truth.R) - 1) / 2, -1, 1))) < 2.0
    assert r.rms < 0.35
    for v, w in zip(r.observations.cameras["cam1"].views, true.cameras["cam1"].views):
        confirm_equal(v.image_points, w.image_points, atol=0, what=f"view {v.name} in its true order")


def test_a_board_with_a_physical_order_is_never_turned():
    """9 x 6 inner corners (cols + rows odd): the detector orders it by its colours; its points are
    symmetric, yet every camera agrees with the first and nothing is turned."""
    scene = random_rig_scene(3, 10, np.random.default_rng(5), skew=False, cols=9, rows=6)
    r = calibrate_rig(rig_synthesize(scene, 0.3, np.random.default_rng(6)))
    assert "turned_views" not in r.init


def test_the_summary_says_which_views_were_turned():
    from planecal.report.summary import format_rig

    _, _, detected = _rolled_rig(0, 8, 6, 180.0)
    text = format_rig(calibrate_rig(detected))
    assert "note: the board looks the same turned, so its point order follows each image; turned to agree with " \
           "the other cameras: camera cam1: 10 view(s)" in text


def test_outlier_rejection_removes_the_displaced_point_of_a_turned_view():
    """The flags of the rejection index the points of the views the solve used, which a rig turns: they
    must be removed from those, not from the views as given (it removed the image of another point)."""
    scene, true, detected = _rolled_rig(0, 8, 6, 180.0)
    v = detected.cameras["cam1"].views[3]
    v.image_points[5] += [12.0, -9.0]  # detector index 5: the image of board point p[5] in the true order
    p = dict(board_symmetries(scene.board[:, :2]))[2]
    r = calibrate_rig(detected, reject_outliers=4.0)
    assert [(c, f, i) for c, f, i, _, _ in r.removed_points] == [("cam1", v.name, int(p[5]))]
    assert r.rms < 0.35
    assert r.init["turned_views"] == {"cam1": [w.name for w in detected.cameras["cam1"].views]}  # (kept)


def test_a_camera_of_few_views_does_not_decide_the_orders():
    """The reviewer's case: camera cam0 sees 3 frames; with its orders as the boards' and a plain count
    of agreeing candidates, the camera that was not rolled (cam2) was turned and the rig diverged."""
    scene, true, detected = _rolled_rig(0, 8, 6, 180.0)
    o = detected.cameras["cam0"]
    cut = RigObservations(dict(detected.cameras) | {"cam0": Observations(o.image_size, list(o.views[:3]), o.target,
                                                                            o.units)})
    t = true.cameras["cam0"]
    ref = calibrate_rig(RigObservations(dict(true.cameras) | {"cam0": Observations(t.image_size, list(t.views[:3]),
                                                                                   t.target, t.units)}))
    r = calibrate_rig(cut)
    # the camera of most views keeps its orders (cam1, the first of the two with 10): the others are turned
    assert r.init["turned_views"] == {"cam0": ["000", "001", "002"], "cam2": [f"{i:03d}" for i in range(10)]}
    for n in ref.cameras:
        confirm_equal(r.cameras[n].camera.params, ref.cameras[n].camera.params, rtol=1e-7, atol=1e-9, what=n)


def test_a_camera_linked_by_one_frame_is_recorded_as_untested():
    """Both orders fit a single shared frame: the camera keeps its own order and the record names it
    (cam1 sees frames 004, 008, 009; the others see 004 but not 008, 009)."""
    _, _, detected = _rolled_rig(0, 8, 6, 180.0)

    def only(n, keep):
        o = detected.cameras[n]
        return Observations(o.image_size, [v for v in o.views if keep(v.name)], o.target, o.units)

    obs = RigObservations({"cam0": only("cam0", lambda f: f not in ("008", "009")),
                           "cam1": only("cam1", lambda f: f in ("004", "008", "009")),
                           "cam2": only("cam2", lambda f: f not in ("008", "009"))})
    r = calibrate_rig(obs)
    assert r.init["orders_untested"] == {"cam1": ["004"]}


def test_a_camera_linked_by_one_frame_is_warned_of_a_pose_that_may_be_turned():
    """The case above is confidently wrong when cam1 was rolled: its pose is 180 degrees off about the
    board with the RMS of the true rig (both orders fit one frame). Nothing can tell them apart, so the
    warning says so; with two shared frames the order is tested and the warning is not given."""
    scene, true, detected = _rolled_rig(0, 8, 6, 180.0)

    def only(src, n, keep):
        o = src.cameras[n]
        return Observations(o.image_size, [v for v in o.views if keep(v.name)], o.target, o.units)

    def rig(src, frames_of_cam1):
        return RigObservations({"cam0": only(src, "cam0", lambda f: f not in ("008", "009")),
                                "cam1": only(src, "cam1", lambda f: f in frames_of_cam1),
                                "cam2": only(src, "cam2", lambda f: f not in ("008", "009"))})

    r = calibrate_rig(rig(detected, ("004", "008", "009")))
    link = [w for w in r.warnings if w.startswith("frame '004' alone links the cameras [cam0, cam2] and [cam1]")]
    assert len(link) == 1 and "180 degrees off about the board" in link[0], r.warnings
    rel, truth = r.relative_pose("cam1", "cam0"), scene.cam_from_ref[1] @ scene.cam_from_ref[0].inverse()
    assert np.degrees(np.arccos(np.clip((np.trace(rel.R.T @ truth.R) - 1) / 2, -1, 1))) > 170.0  # (why)
    r2 = calibrate_rig(rig(detected, ("003", "004", "008", "009")))
    assert not [w for w in r2.warnings if "alone links" in w]
    assert "turned_views" in r2.init  # two shared frames: tested and turned


def test_a_link_warning_of_views_with_ids_does_not_speak_of_turned_orders():
    """Points with ids are numbered by the board (ChArUco, AprilGrid): the warning keeps to the frame."""
    _, true, _ = _rolled_rig(0, 8, 6, 180.0)

    def only(n, keep):
        o = true.cameras[n]
        views = [dataclasses.replace(v, ids=np.arange(len(v.object_points))) for v in o.views if keep(v.name)]
        return Observations(o.image_size, views, o.target, o.units)

    r = calibrate_rig(RigObservations({"cam0": only("cam0", lambda f: f not in ("008", "009")),
                                       "cam1": only("cam1", lambda f: f in ("004", "008", "009"))}))
    link = [w for w in r.warnings if "alone links" in w]
    assert len(link) == 1 and "turned" not in link[0] and "frame '004'" in link[0], r.warnings
