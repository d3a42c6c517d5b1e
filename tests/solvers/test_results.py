"""CalibrationResult file round trip, including "not estimated" (NaN) values."""

from __future__ import annotations

import json
import math

import numpy as np

from planecal.solvers.mmatrix import mmatrix
from planecal.solvers.results import CalibrationResult, nan_to_none


def test_nan_to_none_is_recursive():
    d = nan_to_none({"a": float("nan"), "b": [1.0, np.nan, {"c": np.float64("inf")}], "e": np.array([np.nan, 2.0])})
    assert d == {"a": None, "b": [1.0, None, {"c": None}], "e": [None, 2.0]}
    json.dumps(d, allow_nan=False)


def test_linear_result_with_nan_std_round_trips(tmp_path, rng):
    from planecal import Observations, Pose, get_model
    from planecal.geometry import R_from_rotvec

    # two parallel planes at known depths seen by a pinhole camera (M-matrix needs 3-D points)
    gx, gy = np.meshgrid(np.arange(8) * 20.0 - 70, np.arange(6) * 20.0 - 50)
    board = np.c_[gx.ravel(), gy.ravel(), np.zeros(48)]
    m = get_model("pinhole")
    p = [900.0, 1200.0, 330.0, 330.0, 0.0]  # every point inside the 512 x 512 image
    cam = Pose(R_from_rotvec([0.1, -0.15, 0.02]), np.array([10.0, -5.0, 0.0]))
    views = []
    for z in (400.0, 600.0):
        wb = Pose(np.eye(3), np.array([0.0, 0.0, z]))
        uv = m.project(p, (cam @ wb).apply(board)) + rng.normal(0, 0.05, (48, 2))
        views.append((board, uv, wb))
    obs = Observations.from_arrays([v[0] for v in views], [v[1] for v in views], (512, 512))
    for v, (_, _, wb) in zip(obs.views, views):
        v.world_from_board = wb
    res = mmatrix(obs)
    assert any(math.isnan(s) for s in res.std.values())
    path = res.save(tmp_path / "m.json")
    back = CalibrationResult.from_dict(json.loads(path.read_text()))
    for k, s in res.std.items():
        assert (math.isnan(s) and math.isnan(back.std[k])) or s == back.std[k]
    np.testing.assert_array_equal(back.camera.params, res.camera.params)
    assert back.cam_from_world is not None and back.method == res.method
