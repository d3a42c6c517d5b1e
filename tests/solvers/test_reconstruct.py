"""Rebuilding the bundle problem of a saved result (src/planecal/solvers/reconstruct.py): the saved
observations reproduce the residuals and the covariance of every kind of bundle-adjusted result."""

from __future__ import annotations

import json

import numpy as np
import pytest

import planecal
from planecal.models import Camera
from planecal.optim.lm import schur_covariance
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers.reconstruct import NoObservationsError, rebuild_bundle

from conftest import confirm_equal

CAM = Camera("opencv5", np.array([600.0, 602.0, 330.0, 245.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.0]), (640, 480))
BOARD = planar_grid(8, 6, 30.0)


@pytest.fixture(scope="module")
def obs():
    rng = np.random.default_rng(2)
    poses = random_views(rng, 8, CAM, BOARD, distance=(400.0, 600.0))
    return synthesize(CAM, poses, BOARD, 0.2, rng)


def _reloaded(result, tmp_path):
    path = result.save(tmp_path / "r.json")
    return planecal.load(path)


def _covariance(rb):
    cov, _, ok, _ = schur_covariance(rb.problem.linearize(rb.state))
    assert ok
    return cov * rb.sigma0**2


@pytest.mark.parametrize("kw", [{}, {"fix_aspect": True}, {"refine_board": 0.05}, {"loss": "huber", "loss_scale": 1.0},
                                {"skew": True, "fix": ["k3"]}])
def test_single_camera_covariance_is_recomputed(obs, tmp_path, kw):
    res = planecal.calibrate(obs, **kw)
    back = _reloaded(res, tmp_path)
    rb = rebuild_bundle(back)
    cols = rb.problem.cam_cols[0]
    cov = _covariance(rb)[np.ix_(cols, cols)]
    confirm_equal(cov, res.covariance, rtol=1e-6, atol=1e-9 * np.abs(res.covariance).max(),
                  what=f"intrinsics covariance {kw}")


def test_classic_covariance_is_recomputed(tmp_path):
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica
    from planecal.solvers.classic import classic

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    res = classic(rep.observations["left"])
    rb = rebuild_bundle(_reloaded(res, tmp_path))
    assert not rb.problem.frames_free and rb.problem.camera_free[0]
    cols = rb.problem.cam_cols[0]
    confirm_equal(_covariance(rb)[np.ix_(cols, cols)], res.covariance, rtol=1e-6,
                  atol=1e-9 * np.abs(res.covariance).max(), what="classic intrinsics covariance")


@pytest.mark.parametrize("refine", ["full", "poses"])
def test_rig_covariance_is_recomputed(tmp_path, refine):
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene

    sc = ueshiba_scene(n_cameras=3)
    rig = planecal.calibrate_rig(rig_synthesize(sc, 0.3, np.random.default_rng(1)), distortion="k1",
                                 refine=refine)
    back = _reloaded(rig, tmp_path)
    rb = rebuild_bundle(back)
    cov = _covariance(rb)
    for c, n in enumerate(rb.camera_names):
        cols = rb.problem.cam_cols[c]
        confirm_equal(cov[np.ix_(cols, cols)], rig.cameras[n].covariance, rtol=1e-6,
                      atol=1e-9 * max(np.abs(rig.cameras[n].covariance).max(initial=0), 1e-30), what=f"camera {n}")
        ext = rb.problem.ext_cols[c]
        if ext is not None:  # the increment covariance, as the solver's pose_covariance receives it
            from planecal.solvers.rig import pose_covariance

            pc = pose_covariance(back.cam_from_ref[n], cov[np.ix_(ext, ext)])
            confirm_equal(pc.rotvec_t, rig.extrinsic_cov[n], rtol=1e-5, atol=1e-12, what=f"extrinsics {n}")


def test_observations_round_trip_exactly(obs, tmp_path):
    res = planecal.calibrate(obs)
    back = _reloaded(res, tmp_path)
    for a, b in zip(res.observations.views, back.observations.views):
        assert np.array_equal(a.image_points, b.image_points) and np.array_equal(a.object_points, b.object_points)
        assert np.array_equal(a.ids, b.ids)
    # one line per view in the file: the coordinates are not spread over one line each
    text = (tmp_path / "r.json").read_text()
    block = text[text.index('"observations"'):]
    assert block.count("\n") < len(obs) + 20


def test_edited_observations_are_refused(obs, tmp_path):
    d = planecal.calibrate(obs).to_dict()
    d["observations"]["views"][0]["image_points"][0][0] += 1.0
    with pytest.raises(planecal.InputError, match="do not reproduce its residuals"):
        rebuild_bundle(planecal.CalibrationResult.from_dict(d))


def test_files_without_observations_still_load(obs, tmp_path):
    d = planecal.calibrate(obs).to_dict()
    del d["observations"]
    p = tmp_path / "old.json"
    p.write_text(json.dumps(d))
    old = planecal.load(p)
    assert old.observations is None and old.rms > 0
    with pytest.raises(NoObservationsError, match="calibrate again"):
        rebuild_bundle(old)


def test_malformed_observations_block_is_a_file_error(obs):
    d = planecal.calibrate(obs).to_dict()
    d["observations"]["format"] = "something-else"
    with pytest.raises(planecal.FileFormatError, match="saved observations"):
        planecal.CalibrationResult.from_dict(d)


def test_methods_without_a_bundle_say_so(tmp_path):
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica
    from planecal.solvers.mmatrix import mmatrix

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    res = mmatrix(rep.observations["left"])
    with pytest.raises(planecal.InputError, match="no bundle adjustment"):
        rebuild_bundle(res)


@pytest.mark.parametrize("how", ["prior", "prior_held", "fixed", "free"])
def test_rig_with_known_intrinsics_covariance_is_recomputed(tmp_path, how):
    """Known intrinsics fixed, refined freely and refined under their covariance prior: the rebuilt
    problem is the solver's (the prior was left out, so a strong prior's covariance came back as
    the one without it)."""
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene
    from planecal.solvers.known_intrinsics import KnownIntrinsics

    sc = ueshiba_scene(n_cameras=3)
    obs = rig_synthesize(sc, 0.3, np.random.default_rng(3))
    n0 = sc.names[0]
    alone = planecal.calibrate(obs.cameras[n0], skew=True, distortion="none")
    strong = KnownIntrinsics(alone.camera, alone.covariance * 1e-3, alone.free_names, "strong")
    given = {"prior": strong, "prior_held": strong, "fixed": alone.camera, "free": alone.camera}[how]
    held = {"fix_principal_point": True} if how == "prior_held" else {}  # (the scene's cx, cy: 255 of 511 px)
    rig = planecal.calibrate_rig(obs, distortion="none", intrinsics={n0: given}, refine_intrinsics=how != "fixed",
                                 **held)
    assert bool(rig.options["intrinsics"][n0].get("prior")) == how.startswith("prior")
    if held:  # the prior on fx, fy, skew, conditioned on the held cx, cy
        assert rig.cameras[n0].free_names == ["fx", "fy", "skew"] == rig.options["intrinsics"][n0]["prior"]
    back = _reloaded(rig, tmp_path)
    rb = rebuild_bundle(back)
    cov = _covariance(rb)
    for c, n in enumerate(rb.camera_names):
        cols = rb.problem.cam_cols[c]
        saved = rig.cameras[n].covariance
        assert cov[np.ix_(cols, cols)].shape == saved.shape
        confirm_equal(cov[np.ix_(cols, cols)], saved, rtol=1e-6, atol=1e-9 * max(np.abs(saved).max(initial=0), 1e-30),
                      what=f"{how}: camera {n}")
    if how.startswith("prior"):  # the prior pins camera n0 far below what its views alone give
        assert rig.cameras[n0].std["fx"] < 0.1 * alone.std["fx"]


def test_rig_prior_the_file_does_not_hold_is_refused(tmp_path):
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene

    sc = ueshiba_scene(n_cameras=2)
    obs = rig_synthesize(sc, 0.3, np.random.default_rng(4))
    n0 = sc.names[0]
    alone = planecal.calibrate(obs.cameras[n0], skew=True, distortion="none")
    d = planecal.calibrate_rig(obs, distortion="none", intrinsics={n0: alone}, refine_intrinsics=True).to_dict()
    del d["options"]["intrinsics"][n0]["prior_covariance"]  # as in a file of an older planecal
    with pytest.raises(planecal.InputError, match="prior on its intrinsics that the file does not hold"):
        rebuild_bundle(planecal.RigResult.from_dict(d))
