"""Robust pose averaging over a rig's visibility graph (the planar PnP: tests/solvers/test_pnp.py)."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError
from planecal.geometry import Pose, R_from_rotvec, rotation_angle
from planecal.sim.rig_scene import random_rig_scene
from planecal.solvers.pose_graph import (
    average_rig_poses,
    geometric_median,
    robust_pose_mean,
    robust_rotation_mean,
)

from conftest import confirm_equal


def test_rotation_and_translation_means_resist_outliers():
    rng = np.random.default_rng(2)
    R0 = R_from_rotvec([0.3, -0.2, 0.5])
    R = np.stack([R_from_rotvec(rng.normal(0, 1e-3, 3)) @ R0 for _ in range(20)]
                 + [R_from_rotvec([2.0, 0.0, 0.0]) @ R0] * 3)  # three far-off samples (wrong planar pose)
    l2 = R_from_rotvec(np.zeros(3))
    from planecal.geometry import nearest_rotation

    l2 = nearest_rotation(R.sum(0))
    l1 = robust_rotation_mean(R)
    assert np.degrees(rotation_angle(l1, R0)) < 0.1 < np.degrees(rotation_angle(l2, R0))
    x = np.r_[rng.normal(0, 1, (20, 3)), np.full((3, 3), 500.0)]
    assert np.linalg.norm(geometric_median(x)) < 1.5 < np.linalg.norm(x.mean(0))
    p = robust_pose_mean(R[:20], x[:20])
    assert isinstance(p, Pose)
    # exact for identical samples
    assert rotation_angle(robust_rotation_mean(np.stack([R0] * 4)), R0) < 1e-12


def _view_poses(sc):
    return {n: {f: sc.cam_from_ref[c] @ sc.frames[j] for j, f in enumerate(sc.frame_names) if sc.visibility[c, j]}
            for c, n in enumerate(sc.names)}


def test_average_rig_poses_is_exact_on_a_partial_graph_and_needs_connection():
    rng = np.random.default_rng(3)
    sc = random_rig_scene(4, 16, rng, visibility="partial")
    cams, frames, diag = average_rig_poses(_view_poses(sc), "cam0")
    for c, n in enumerate(sc.names):
        assert rotation_angle(cams[n].R, sc.cam_from_ref[c].R) < 1e-9
        confirm_equal(cams[n].t, sc.cam_from_ref[c].t, atol=1e-6, what=n)
    for j, f in enumerate(sc.frame_names):
        confirm_equal(frames[f].t, sc.frames[j].t, atol=1e-6, what=f)
    assert len(diag["tree"]) == 3
    vp = _view_poses(sc)
    vp["lonely"] = {"no-such-frame": Pose.identity()}
    with pytest.raises(DegenerateGeometryError, match="lonely"):
        average_rig_poses(vp, "cam0")


def test_average_rig_poses_closes_loops_robustly():
    """One grossly wrong view pose: the tree start may take it, the rounds of averaging do not."""
    rng = np.random.default_rng(4)
    sc = random_rig_scene(3, 12, rng)
    vp = _view_poses(sc)
    noisy = {n: {f: Pose(R_from_rotvec(rng.normal(0, 2e-3, 3)) @ p.R, p.t + rng.normal(0, 0.5, 3))
                 for f, p in d.items()} for n, d in vp.items()}
    f0 = sc.frame_names[0]
    noisy["cam1"][f0] = Pose(R_from_rotvec([0.0, 1.0, 0.0]) @ noisy["cam1"][f0].R, noisy["cam1"][f0].t + 300.0)
    cams, _, _ = average_rig_poses(noisy, "cam0")
    for c, n in enumerate(sc.names):
        assert np.degrees(rotation_angle(cams[n].R, sc.cam_from_ref[c].R)) < 0.3
        assert np.linalg.norm(cams[n].t - sc.cam_from_ref[c].t) < 3.0
