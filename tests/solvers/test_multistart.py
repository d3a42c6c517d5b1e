"""Several starts of the single-camera bundle (issue 10 item 1)."""

from __future__ import annotations

import numpy as np

from planecal import calibrate
from planecal.models.camera import Camera
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.sim.weak import weak_dataset
from planecal.solvers.multistart import SEARCH_LABEL, focal_by_search


def test_good_data_cost_one_bundle(rng):
    cam = Camera("opencv5", np.array([1100.0, 1098.0, 652.0, 471.0, 0, -0.28, 0.09, 8e-4, -6e-4, -0.012]),
                 (1280, 960))
    B = planar_grid(10, 7, 30.0)
    obs = synthesize(cam, random_views(rng, 20, cam, B, distance=(500, 900), tilt_deg=(5, 45)), B, 0.3, rng)
    r = calibrate(obs)
    rows = r.init["starts"]
    assert r.init["start"] == rows[0]["start"] == "principal-lines"
    assert sum("cost" in s for s in rows) == 1  # the others lie in its basin (closed forms biased by k1 = -0.28)
    assert all(s["status"].startswith("in the basin of") for s in rows[1:])


def test_a_start_in_a_worse_minimum_loses_to_a_closed_form():
    """The issue's case: a start at fx = 430, cx = 1178 (what one start gave on a 12-corner ChArUco
    filmed by a 720p webcam) refined alone stops in a worse minimum; beside it the 1-D focal
    search reaches a lower cost, nearer the truth (weak set 22: 12 corners, 52 partial views)."""
    ds = weak_dataset(22)
    c = Camera("opencv5", np.array([430.0, 430.0, 1178.0, 360.0, 0, 0, 0, 0, 0, 0]), (1280, 720))
    r = calibrate(ds.observations, initial_camera=c)
    rows = {s["start"]: s for s in r.init["starts"]}
    assert rows["given"]["status"] == "refined" and r.init["start"] == SEARCH_LABEL
    assert rows[SEARCH_LABEL]["cost"] < rows["given"]["cost"] * (1 - 1e-3)
    given_alone = calibrate(ds.observations.subset(range(len(ds.observations))), initial_camera=c)
    assert given_alone.rms == r.rms  # (the same call: the record is what decides)
    assert abs(r.params["fx"] - ds.camera.params[0]) < 0.05 * ds.camera.params[0]


def test_a_user_start_competes_with_the_closed_forms():
    ds = weak_dataset(2)
    r = calibrate(ds.observations, start={"fx": 3000.0, "fy": 3000.0})
    rows = r.init["starts"]
    assert rows[0]["start"] == "start" and rows[0]["intrinsics"][:2] == [3000.0, 3000.0]
    plain = calibrate(ds.observations)
    assert r.rms <= plain.rms * (1 + 1e-6)  # a bad user start cannot make it worse


def test_focal_search_recovers_a_noise_free_focal_length():
    K = np.array([[800.0, 0, 639.5], [0, 800.0, 479.5], [0, 0, 1]])
    Hs = []
    for a in (0.3, -0.4, 0.5):
        c, s = np.cos(a), np.sin(a)
        R = np.array([[1, 0, 0], [0, c, -s], [0, s, c]]) @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        Hs.append(K @ np.c_[R[:, :2], [10.0, -5.0, 1000.0]])
    assert abs(focal_by_search(np.array(Hs), (639.5, 479.5), (1280, 960)) - 800.0) < 1e-3
    assert SEARCH_LABEL.startswith("focal length by a 1-D search")
