"""SMZ baseline (docs/methods/baselines.md §B1 + §B2): per-camera Zhang + bundle, Sturm relative poses, chaining."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError, InputError
from planecal.geometry import Pose
from planecal.observations import Observations, View
from planecal.sim.rig_scene import random_rig_scene, synthesize, ueshiba_scene
from planecal.solvers.smz import average_poses, ideal_plane_poses, smz_initialize, spanning_tree, zhang_camera

from conftest import confirm_equal


def _opts(names, **kw):
    base = dict(distortion="none", skew=True)
    base.update(kw)
    return {n: dict(base) for n in names}


def test_noise_free_smz_is_exact_with_chaining():
    rng = np.random.default_rng(21)
    sc = random_rig_scene(4, 10, rng, visibility="partial", see_fraction=0.5)
    obs = synthesize(sc, 0.0, rng)
    out = smz_initialize(obs.cameras, sc.names[0], camera_options=_opts(sc.names))
    for c, n in enumerate(sc.names):
        confirm_equal(out.calibrations[n].K, sc.cameras[c].K, rtol=1e-9, atol=1e-7, what=f"K {n}")
        confirm_equal(out.cam_from_ref[n].R, sc.cam_from_ref[c].R, atol=1e-9, what=f"R {n}")
        confirm_equal(out.cam_from_ref[n].t, sc.cam_from_ref[c].t, atol=1e-7, what=f"t {n}")
    for j, f in enumerate(sc.frame_names):
        confirm_equal(out.frames[f].R, sc.frames[j].R, atol=1e-9, what=f"frame R {f}")
        confirm_equal(out.frames[f].t, sc.frames[j].t, atol=1e-7, what=f"frame t {f}")
    assert len(out.tree) == 3


def test_b2_poses_with_distortion_are_exact():
    rng = np.random.default_rng(22)
    sc = random_rig_scene(2, 6, rng, model="opencv5")
    obs = synthesize(sc, 0.0, rng)
    cam = zhang_camera(obs.cameras["cam1"], distortion=("k1", "k2", "p1", "p2"), skew=True)
    confirm_equal(cam.camera.params[:9], sc.cameras[1].params[:9], rtol=1e-7, atol=1e-8, what="params")
    poses = ideal_plane_poses(cam, obs.cameras["cam1"])
    for j, f in enumerate(sc.frame_names):
        truth = sc.cam_from_ref[1] @ sc.frames[j]
        confirm_equal(poses[f].R, truth.R, atol=1e-8, what=f"B2 rotation {f}")
        confirm_equal(poses[f].t, truth.t, atol=1e-6, what=f"B2 translation {f}")


def test_spanning_tree_prefers_strong_edges_and_reports_disconnection():
    frames_of = {"a": {"1", "2", "3"}, "b": {"1", "2", "3", "4"}, "c": {"4", "5"}, "d": {"3", "4", "5", "6"}}
    tree = spanning_tree(list(frames_of), frames_of, "a")
    assert tree[0] == ("a", "b", 3)
    assert {e[1] for e in tree} == {"b", "c", "d"}
    assert ("b", "d", 2) in tree or ("a", "d", 1) not in tree
    with pytest.raises(DegenerateGeometryError, match="share no board pose"):
        spanning_tree(["a", "x"], {"a": {"1"}, "x": {"2"}}, "a")


def test_average_poses_of_identical_poses_is_that_pose():
    p = Pose.from_rotvec([0.1, -0.2, 0.3], [1.0, 2.0, 3.0])
    q = average_poses([p, p, p])
    confirm_equal(q.R, p.R, atol=1e-15, what="R")
    confirm_equal(q.t, p.t, atol=1e-15, what="t")


def test_smz_failure_names_the_camera():
    sc = ueshiba_scene(theta_deg=0.0)  # parallel planes: the IAC is undetermined
    obs = synthesize(sc, 0.0, np.random.default_rng(0))
    with pytest.raises(DegenerateGeometryError, match="SMZ, camera 'cam1'"):
        smz_initialize(obs.cameras, "cam1", camera_options=_opts(sc.names))


def test_smz_too_few_views_and_bad_reference():
    sc = ueshiba_scene()
    obs = synthesize(sc, 0.0, np.random.default_rng(0))
    cams = dict(obs.cameras)
    o = cams["cam2"]
    cams["cam2"] = Observations(o.image_size, [View(v.name, v.object_points, v.image_points) for v in o.views[:2]])
    with pytest.raises(DegenerateGeometryError, match="too few"):
        smz_initialize(cams, "cam1", camera_options=_opts(sc.names))
    with pytest.raises(InputError, match="reference camera"):
        smz_initialize(obs.cameras, "nope")


def test_smz_is_less_accurate_than_the_joint_fit_on_camera_positions():
    """The reason for the paper: per-camera + pairwise poses vs the joint refinement (E2)."""
    from planecal.solvers.rig import calibrate_rig

    sc = ueshiba_scene()
    rng = np.random.default_rng(23)
    e_smz, e_nl = [], []
    for _ in range(8):
        obs = synthesize(sc, 0.5, rng)
        smz = calibrate_rig(obs, method="smz", distortion="none")
        nl = calibrate_rig(obs, distortion="none")
        e_smz.append(np.linalg.norm(smz.cam_from_ref["cam3"].centre - sc.cam_from_ref[2].centre))
        e_nl.append(np.linalg.norm(nl.cam_from_ref["cam3"].centre - sc.cam_from_ref[2].centre))
        assert smz.options["refine"] == "poses"
        # SMZ keeps each camera's own intrinsics (fixed in the pose refinement)
        assert smz.cameras["cam1"].free_names == []
    assert np.mean(e_smz) > 2 * np.mean(e_nl)
