"""calibrate_rig: missing views, joint refinement, uncertainties, result file, bad input, OpenCV."""

from __future__ import annotations

import glob
import os
from pathlib import Path

import cv2
import numpy as np
import pytest

from planecal import DegenerateGeometryError, FileFormatError, InputError, OutputExistsError
from planecal.geometry import Pose, R_from_rotvec, rotation_angle, rotvec_from_R
from planecal.observations import Observations, RigObservations, View
from planecal.sim.rig_scene import (
    paper_intrinsics,
    random_rig_scene,
    rig_crlb,
    synthesize,
    ueshiba_scene,
)
from planecal.solvers.rig import (
    DisconnectedRigError,
    RigResult,
    UnmatchedFramesError,
    _resect_from_planes,
    calibrate_rig,
    complete_block,
    initialize_rig,
    pose_covariance,
    visibility_components,
)
from planecal.solvers.single import calibrate

from conftest import DATA, confirm_equal


def _max_errors(res_K, res_pose, res_frames, sc):
    e = 0.0
    for c, n in enumerate(sc.names):
        e = max(e, np.abs(res_K[n] - sc.cameras[c].K).max() / sc.cameras[c].K[0, 0])
        e = max(e, np.abs(res_pose[n].R - sc.cam_from_ref[c].R).max())
        e = max(e, np.abs(res_pose[n].t - sc.cam_from_ref[c].t).max() / 1000.0)
    for j, f in enumerate(sc.frame_names):
        e = max(e, np.abs(res_frames[f].R - sc.frames[j].R).max())
        e = max(e, np.abs(res_frames[f].t - sc.frames[j].t).max() / 1000.0)
    return e


# ------------------------------------------------------------------ linear solution, missing views
@pytest.mark.parametrize("n_cameras", [3, 5])
@pytest.mark.parametrize("visibility", ["full", "partial"])
def test_noise_free_linear_solution_is_exact(n_cameras, visibility):
    rng = np.random.default_rng(100 + n_cameras + (visibility == "partial"))
    sc = random_rig_scene(n_cameras, 12, rng, visibility=visibility)
    obs = synthesize(sc, 0.0, rng)
    res = calibrate_rig(obs, distortion="none", refine=False)
    K = {n: res.cameras[n].K for n in sc.names}
    # the initial K keeps the linear skew; the result's camera too (skew free by default)
    assert _max_errors(K, res.cam_from_ref, res.frames, sc) < 1e-8
    assert res.init["factorization"]["sigma5_over_sigma4"] < 1e-9
    assert res.rms < 1e-8
    if visibility == "partial":
        assert not sc.visibility.all()
        assert len(res.init["block"]["cameras"]) < n_cameras or len(res.init["block"]["frames"]) < 12
        assert any(v != "factorisation" for v in res.init["how"]["frames"].values())
    # the joint refinement keeps the exact solution
    full = calibrate_rig(obs, distortion="none")
    assert _max_errors({n: full.cameras[n].K for n in sc.names}, full.cam_from_ref, full.frames, sc) < 1e-8


def test_missing_view_cameras_by_resection_and_zhang():
    """A camera with only 2 views (too few for Zhang with skew) is added by resection."""
    rng = np.random.default_rng(31)
    sc = random_rig_scene(3, 8, rng)
    sc.visibility[2, 2:] = False  # camera 2 sees frames 0 and 1 only
    obs = synthesize(sc, 0.0, rng)
    init = initialize_rig(obs)
    how = init.diagnostics["how"]["cameras"]["cam2"]
    assert how.startswith("resection from known planes")
    assert _max_errors(init.K, init.cam_from_ref, init.frames, sc) < 1e-8


def test_resection_from_known_planes_is_exact():
    rng = np.random.default_rng(32)
    sc = random_rig_scene(2, 4, rng)
    c = 1
    H, A = [], []
    for j in range(4):
        cb = sc.cam_from_ref[c] @ sc.frames[j]
        H.append(sc.cameras[c].K @ np.c_[cb.R[:, :2], cb.t] * rng.uniform(-3, 3))
        a = np.zeros((4, 3))
        a[:3, :2] = sc.frames[j].R[:, :2]
        a[:3, 2] = sc.frames[j].t
        a[3, 2] = 1.0
        A.append(a)
    K, R, t = _resect_from_planes(np.array(H), np.array(A), (640, 480))
    confirm_equal(K, sc.cameras[c].K, rtol=1e-9, atol=1e-7, what="K")
    confirm_equal(R, sc.cam_from_ref[c].R, atol=1e-10, what="R")
    confirm_equal(t, sc.cam_from_ref[c].t, atol=1e-8, what="t")


def test_complete_block_heuristic():
    vis = np.array(
        [
            [1, 1, 1, 1, 1, 0, 0],
            [1, 1, 1, 1, 0, 1, 0],
            [0, 1, 1, 1, 1, 1, 1],
            [0, 0, 0, 0, 1, 1, 1],
        ],
        dtype=bool,
    )
    cams, frames = complete_block(vis, prefer=0)
    # {0,1,2} x {1,2,3} (9) beats {0,1} x {0..3} (8) and {2,3} x {4,5,6} (6)
    assert cams.tolist() == [0, 1, 2] and frames.tolist() == [1, 2, 3]
    greedy = complete_block(vis, prefer=0, exhaustive_max=0)
    assert greedy[0].tolist() == [0, 1, 2]
    assert complete_block(np.eye(3, dtype=bool)) is None
    assert [c.tolist() for c in visibility_components(np.array([[1, 0], [1, 0], [0, 1]], bool))] == [[0, 1], [2]]


def test_the_frames_on_which_alone_a_rig_is_linked():
    from planecal.solvers.rig.data import single_frame_links

    def links(rows):
        return [(f, [c.tolist() for c in comps]) for f, comps in single_frame_links(np.array(rows, bool))]

    assert links([[1, 1, 0], [1, 1, 1]]) == []  # two shared frames: no single one carries the link
    assert links([[1, 1, 0, 0], [0, 1, 1, 1], [0, 0, 1, 1]]) == [(1, [[0], [1, 2]])]  # cam0 hangs on frame 1
    # a chain: 0-1 by frame 0 only, 1-2 by frames 1 and 2: only frame 0 is critical
    assert links([[1, 0, 0], [1, 1, 1], [0, 1, 1]]) == [(0, [[0], [1, 2]])]
    # one frame seen by three cameras links three groups; a frame two pairs share is tried once
    assert links([[1, 1, 1, 0, 0], [1, 1, 0, 1, 0], [0, 0, 1, 1, 1], [0, 0, 0, 0, 1]]) == [(4, [[0, 1, 2], [3]])]
    assert links([[1, 1, 0], [1, 0, 1], [1, 0, 0]]) == [(0, [[0], [1], [2]])]
    # a cycle of single links: no one frame splits it
    assert links([[1, 0, 1], [1, 1, 0], [0, 1, 1]]) == []


def test_fallback_when_the_factorisation_fails():
    """Near-parallel poses + noise: non-PD IAC -> per-camera Zhang + plane-pose chaining, recorded."""
    sc = ueshiba_scene(theta_deg=1.5)
    rng = np.random.default_rng(33)
    seen = None
    for _ in range(40):
        obs = synthesize(sc, 1.0, rng)
        try:
            init = initialize_rig(obs)
        except DegenerateGeometryError as exc:
            assert "Zhang" in exc.message  # fallback tried and failed too: clear message
            continue
        if "fallback" in init.diagnostics:
            seen = init
            break
    assert seen is not None
    assert "positive definite" in seen.diagnostics["fallback"]
    assert "Zhang" in seen.diagnostics["fallback"]


# ------------------------------------------------------------------ joint refinement
def test_noisy_rig_std_matches_crlb_and_errors_are_plausible():
    sc = ueshiba_scene()
    sigma = 0.5
    rng = np.random.default_rng(34)
    obs = synthesize(sc, sigma, rng)
    res = calibrate_rig(obs, distortion="none")
    assert res.converged
    confirm_equal(res.sigma0, sigma, rtol=0.1, what="sigma0")
    cr = rig_crlb(sc, sigma)
    s = res.cameras["cam1"].std
    # covariance at the estimate ~ CRLB at the truth (scaled by sigma0/sigma)
    scale = res.sigma0 / sigma
    confirm_equal(s["fy"], cr.intrinsics_std[0]["k"] * scale, rtol=0.05, what="std fy vs CRLB")
    confirm_equal(s["cx"], cr.intrinsics_std[0]["u0"] * scale, rtol=0.05, what="std cx vs CRLB")
    confirm_equal(np.linalg.norm(res.std["cam3"]["center"]), cr.position_rms(2) * scale, rtol=0.05,
                  what="centre std vs CRLB")
    assert res.std["cam1"]["t"] == [0.0, 0.0, 0.0]
    for n in ("cam2", "cam3"):
        assert all(v > 0 for v in res.std[n]["rotvec_deg"] + res.std[n]["t"] + res.std[n]["center"])
    # errors within 4 sigma
    k_err = paper_intrinsics(res.cameras["cam1"].camera.params)[0] - 900
    assert abs(k_err) < 4 * cr.intrinsics_std[0]["k"]
    # per camera / per frame RMS and outliers fields
    assert set(res.frame_rms) == set(sc.frame_names) and set(res.camera_rms) == set(sc.names)
    confirm_equal(res.rms, sigma * np.sqrt(2), rtol=0.1, what="rms (2-D)")
    assert len(res.outliers) < 0.01 * sum(c.n_points for c in res.cameras.values())


def test_pose_covariance_jacobians_against_finite_differences():
    rng = np.random.default_rng(35)
    pose = Pose(R_from_rotvec([0.3, -0.5, 0.2]), np.array([40.0, -10.0, 15.0]))
    cov = np.diag(rng.uniform(0.5, 2.0, 6))
    pc = pose_covariance(pose, cov)
    eps = 1e-6
    J_r = np.zeros((6, 6))
    J_c = np.zeros((3, 6))
    for k in range(6):
        d = np.zeros(6)
        d[k] = eps
        plus = Pose(R_from_rotvec(d[:3]) @ pose.R, pose.t + d[3:])
        d[k] = -eps
        minus = Pose(R_from_rotvec(d[:3]) @ pose.R, pose.t + d[3:])
        J_r[:3, k] = (rotvec_from_R(plus.R) - rotvec_from_R(minus.R)) / (2 * eps)
        J_r[3:, k] = (plus.t - minus.t) / (2 * eps)
        J_c[:, k] = (plus.centre - minus.centre) / (2 * eps)
    confirm_equal(pc.rotvec_t, J_r @ cov @ J_r.T, atol=1e-8, what="rotvec/t covariance")
    confirm_equal(pc.centre, J_c @ cov @ J_c.T, atol=1e-6, what="centre covariance")


def test_model_options_per_camera_and_distortion():
    rng = np.random.default_rng(36)
    sc = random_rig_scene(3, 10, rng, model="opencv5")
    obs = synthesize(sc, 0.0, rng)
    dist = {"cam0": ("k1", "k2", "p1", "p2"), "cam1": ("k1", "k2", "p1", "p2"), "cam2": ("k1", "k2", "p1", "p2")}
    res = calibrate_rig(obs, distortion=dist, skew=True)
    for c, n in enumerate(sc.names):
        confirm_equal(res.cameras[n].camera.params[:9], sc.cameras[c].params[:9], rtol=1e-7, atol=1e-9,
                      what=f"params {n}")
        confirm_equal(res.cam_from_ref[n].t, sc.cam_from_ref[c].t, atol=1e-6, what=f"t {n}")
    # per camera options: fixed principal point / aspect on one camera only
    res2 = calibrate_rig(obs, distortion="k1,k2,p1,p2", fix_principal_point={"cam1": True},
                         fix_aspect={"cam2": True}, skew={"cam0": False})
    assert "cx" not in res2.cameras["cam1"].free_names and "cx" in res2.cameras["cam0"].free_names
    assert "fy" not in res2.cameras["cam2"].free_names
    assert res2.cameras["cam0"].camera.params[4] == 0.0
    p = res2.cameras["cam1"].camera.params
    assert (p[2], p[3]) == ((640 - 1) / 2.0, (480 - 1) / 2.0)
    with pytest.raises(InputError, match="unknown camera"):
        calibrate_rig(obs, distortion="none", skew={"nope": False})


def test_robust_loss_reports_outliers():
    sc = ueshiba_scene()
    rng = np.random.default_rng(37)
    obs = synthesize(sc, 0.3, rng, outliers=0.01, outlier_px=15.0)
    plain = calibrate_rig(obs, distortion="none")
    robust = calibrate_rig(obs, distortion="none", loss="huber", loss_scale=1.0)
    e_p = abs(plain.cameras["cam1"].camera.params[1] - 900)
    e_r = abs(robust.cameras["cam1"].camera.params[1] - 900)
    assert e_r < e_p
    assert len(robust.outliers) >= 0.5 * 0.01 * 3 * 3 * 140
    cam, frame, idx, norm = robust.outliers[0]
    assert cam in sc.names and frame in sc.frame_names and norm > 3 * robust.sigma0


def test_board_refinement_runs_and_reports_board_std():
    rng = np.random.default_rng(38)
    sc = random_rig_scene(2, 8, rng)
    obs = synthesize(sc, 0.2, rng)
    res = calibrate_rig(obs, distortion="none", refine_board=0.05)
    assert res.board is not None and res.board.shape == (54, 3)
    assert np.all(res.board_std > 0) and np.all(res.board_std < 0.05)
    with pytest.raises(InputError, match="full joint refinement"):
        calibrate_rig(obs, distortion="none", refine_board=0.05, refine="poses")


def test_board_refinement_with_a_view_left_out():
    """The board index follows the views the bundle uses: a view check_views leaves out (too few
    points) once shifted the index of every later view (IndexError)."""
    rng = np.random.default_rng(38)
    sc = random_rig_scene(2, 8, rng)
    obs = synthesize(sc, 0.2, rng)
    cams = dict(obs.cameras)
    o = cams["cam0"]
    v0 = o.views[0]
    few = View(v0.name, object_points=v0.object_points[:4], image_points=v0.image_points[:4])
    cams["cam0"] = Observations(o.image_size, [few, *o.views[1:]], o.target, o.units)
    res = calibrate_rig(RigObservations(cams), distortion="none", refine_board=0.05)
    full = calibrate_rig(obs, distortion="none", refine_board=0.05)
    assert res.board.shape == full.board.shape == (54, 3)
    assert len(res.cameras["cam0"].view_names) == len(full.cameras["cam0"].view_names) - 1
    assert res.rms < 0.3 and res.options["rigorous"]["board_sigma"] == [0.05, 0.05, 0.05]
    confirm_equal(res.board, full.board, atol=0.05, what="board points")


def test_reference_camera_choice():
    rng = np.random.default_rng(39)
    sc = random_rig_scene(3, 8, rng)
    obs = synthesize(sc, 0.0, rng)
    res = calibrate_rig(obs, distortion="none", reference="cam2")
    assert res.reference == "cam2"
    confirm_equal(res.cam_from_ref["cam2"].R, np.eye(3), atol=0, what="reference R")
    expect = sc.cam_from_ref[0] @ sc.cam_from_ref[2].inverse()
    confirm_equal(res.cam_from_ref["cam0"].t, expect.t, atol=1e-8, what="cam0 in cam2's frame")
    confirm_equal(res.relative_pose("cam0", "cam2").R, expect.R, atol=1e-10, what="relative pose")
    with pytest.raises(InputError, match="reference camera"):
        calibrate_rig(obs, reference="cam9")


# ------------------------------------------------------------------ result file
def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(40)
    sc = random_rig_scene(3, 6, rng, visibility="partial", see_fraction=0.8)
    obs = synthesize(sc, 0.3, rng)
    res = calibrate_rig(obs, distortion="k1,k2")
    # a one-line repr (the generated one printed every pose and covariance: f5-api's left item)
    assert repr(res).startswith("RigResult(3 cameras: ") and "\n" not in repr(res) and len(repr(res)) < 300
    path = tmp_path / "rig.json"
    res.save(path)
    with pytest.raises(OutputExistsError):
        res.save(path)
    res.save(path, force=True)
    back = RigResult.load(path)
    assert back.camera_names == res.camera_names and back.frame_names == res.frame_names
    for n in res.cameras:
        confirm_equal(back.cameras[n].camera.params, res.cameras[n].camera.params, atol=0, what="params")
        confirm_equal(back.cameras[n].covariance, res.cameras[n].covariance, atol=0, what="covariance")
        assert back.cameras[n].std == res.cameras[n].std
        assert back.cameras[n].image_size == res.cameras[n].image_size
        confirm_equal(back.cam_from_ref[n].t, res.cam_from_ref[n].t, atol=0, what="t")
        confirm_equal(back.extrinsic_cov[n], res.extrinsic_cov[n], atol=0, what="extrinsic cov")
    for f in res.frames:
        confirm_equal(back.frames[f].R, res.frames[f].R, atol=0, what="frame R")
    assert back.rms == res.rms and back.std == res.std and back.init == res.init
    d = back.to_dict()
    assert d["format"] == "planecal-rig" and d["version"] == 1
    d2 = dict(d, version=99)
    with pytest.raises(FileFormatError, match="version"):
        RigResult.from_dict(d2)
    with pytest.raises(FileFormatError, match="format"):
        RigResult.from_dict(dict(d, format="planecal-camera"))
    broken = dict(d)
    del broken["cam_from_ref"]
    with pytest.raises(FileFormatError, match="malformed"):
        RigResult.from_dict(broken)
    # an unrefined (linear) result is saved too: sigma0 is NaN in memory, null in the file
    lin = calibrate_rig(obs, distortion="none", refine=False)
    lin.save(tmp_path / "linear.json")
    back = RigResult.load(tmp_path / "linear.json")
    assert np.isnan(back.sigma0) and back.stop_reason.startswith("not refined")
    confirm_equal(back.cameras["cam1"].K, lin.cameras["cam1"].K, atol=0, what="linear K")


# ------------------------------------------------------------------ bad input
def _paper_obs():
    return synthesize(ueshiba_scene(), 0.0, np.random.default_rng(0))


def test_camera_that_never_sees_the_board():
    obs = _paper_obs()
    cams = dict(obs.cameras)
    cams["cam4"] = Observations((512, 512), [], skipped=["a.png", "b.png"])
    with pytest.raises(InputError, match="camera 'cam4' never sees the board") as exc:
        calibrate_rig(cams)
    assert exc.value.hint


def test_frame_names_that_match_nothing():
    obs = _paper_obs()
    cams = {}
    for n, o in obs.cameras.items():
        cams[n] = Observations(o.image_size, [View(f"{n}_{v.name}.png", v.object_points, v.image_points)
                                              for v in o.views])
    with pytest.raises(UnmatchedFramesError, match="no frame name is shared") as exc:
        calibrate_rig(cams)
    assert isinstance(exc.value, InputError) and "frame id" in exc.value.hint


def test_disconnected_rig():
    rng = np.random.default_rng(41)
    sc = random_rig_scene(4, 8, rng)
    sc.visibility[:2, 4:] = False
    sc.visibility[2:, :4] = False
    obs = synthesize(sc, 0.0, rng)
    with pytest.raises(DisconnectedRigError, match="disconnected") as exc:
        calibrate_rig(obs, distortion="none")
    assert exc.value.components == [["cam0", "cam1"], ["cam2", "cam3"]]
    assert isinstance(exc.value, DegenerateGeometryError)


def test_too_few_poses_and_bad_arguments():
    rng = np.random.default_rng(42)
    sc = random_rig_scene(3, 6, rng)
    sc.visibility[2, 1:] = False  # camera 2 sees one pose only
    obs = synthesize(sc, 0.0, rng)
    with pytest.raises(DegenerateGeometryError, match="camera cam2 could not be initialised: it sees too few") as exc:
        calibrate_rig(obs, distortion="none")
    assert "with that camera" in exc.value.hint
    sc.visibility[1, 1:] = False  # two such cameras: the plural
    with pytest.raises(DegenerateGeometryError, match="cameras cam1, cam2 could not be initialised: they see"):
        calibrate_rig(synthesize(sc, 0.0, rng), distortion="none")
    with pytest.raises(InputError, match="unknown rig method"):
        calibrate_rig(_paper_obs(), method="magic")
    with pytest.raises(InputError, match="refine"):
        calibrate_rig(_paper_obs(), refine="some")
    with pytest.raises(InputError, match="expected Observations"):
        calibrate_rig({"a": 3})
    with pytest.raises(InputError, match="RigObservations"):
        calibrate_rig([1, 2])


def test_cameras_that_disagree_on_the_board_are_refused():
    """Issue 7: the same point ids with different object coordinates in two cameras (here
    the board of camera cam2 described at twice its size) calibrated with exit 0 and a wrong
    rig; now refused, naming the id, the cameras and the views (one check with the single
    camera's board_index)."""
    obs = _paper_obs()
    cams = {}
    for n, o in obs.cameras.items():
        s = 2.0 if n == "cam2" else 1.0
        cams[n] = Observations(o.image_size, [View(v.name, s * v.object_points, v.image_points, np.arange(len(v)))
                                              for v in o.views])
    with pytest.raises(InputError, match=r"board point id 0 has object coordinates .* in camera 'cam1', "
                       r"view '001' but .* in camera 'cam2', view '001'") as exc:
        calibrate_rig(cams)
    assert "same board" in exc.value.hint
    for method in ("smz",):
        with pytest.raises(InputError, match="board point id"):
            calibrate_rig(cams, method=method)
    # consistent ids are accepted (and give the same result as coordinates without ids)
    same = {n: Observations(o.image_size, [View(v.name, v.object_points, v.image_points, np.arange(len(v)))
                                           for v in o.views]) for n, o in obs.cameras.items()}
    a = calibrate_rig(same, distortion="none", refine=False)
    b = calibrate_rig(obs, distortion="none", refine=False)
    confirm_equal(a.cameras["cam2"].K, b.cameras["cam2"].K, atol=0, what="ids or coordinates")


def test_rig_result_with_far_too_large_residuals_carries_warnings(tmp_path):
    """Issue 7: 8 px noise (RMS ~11 px) is not detector noise; every camera's result says so,
    in the result, its file and the summary. The noise-free rig has no warning."""
    from planecal.report.summary import format_rig

    obs = _paper_obs()
    assert calibrate_rig(obs, distortion="none", refine=False).warnings == []
    rng = np.random.default_rng(5)
    cams = {}
    for n, o in obs.cameras.items():
        views = []
        for v in o.views:
            img = v.image_points + rng.normal(0, 8.0, v.image_points.shape)
            keep = np.all((img > 0) & (img < 511), axis=1)
            views.append(View(v.name, v.object_points[keep], img[keep]))
        cams[n] = Observations(o.image_size, views)
    res = calibrate_rig(cams, distortion="none")
    rms_warn = [w for w in res.warnings if "reprojection RMS" in w]
    assert [w.split(":")[0] for w in rms_warn] == ["camera 'cam1'", "camera 'cam2'", "camera 'cam3'"]
    assert format_rig(res).count("WARNING: ") == len(res.warnings)
    back = RigResult.load(res.save(tmp_path / "rig.json"))
    assert back.warnings == res.warnings


def test_accepts_dict_and_rig_observations():
    obs = _paper_obs()
    a = calibrate_rig(obs, distortion="none", refine=False)
    b = calibrate_rig(dict(obs.cameras), distortion="none", refine=False)
    assert isinstance(obs, RigObservations)
    confirm_equal(a.cameras["cam2"].K, b.cameras["cam2"].K, atol=0, what="same result")


# ------------------------------------------------------------------ peers
def test_skew_free_model_is_unbiased_where_zero_skew_is_not():
    """The paper's camera has skew s k = 1.09 px. Without noise, planecal with skew free is exact;
    a zero-skew model (OpenCV, mrcal) is biased."""
    sc = ueshiba_scene()
    obs = synthesize(sc, 0.0, np.random.default_rng(0))
    ours = calibrate_rig(obs, distortion="none", skew=True)
    confirm_equal(ours.cameras["cam1"].K, sc.cameras[0].K, rtol=1e-9, atol=1e-8, what="K with skew free")
    op = [sc.board.astype(np.float32)] * 3
    ip = [v.image_points.astype(np.float32) for v in obs.cameras["cam1"].views]
    flags = cv2.CALIB_FIX_K1 | cv2.CALIB_FIX_K2 | cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST
    _, K, *_ = cv2.calibrateCamera(op, ip, (512, 512), None, None, flags=flags)
    assert np.abs(K - sc.cameras[0].K).max() > 0.5  # biased by the missing skew, even without noise
    zero = calibrate_rig(obs, distortion="none", skew=False)
    assert np.abs(zero.cameras["cam1"].K - sc.cameras[0].K).max() > 0.5
    assert zero.rms > 1e-3 and ours.rms < 1e-8


def _stereo_dir() -> Path | None:
    for d in (DATA / "opencv_stereo_chessboard", Path("/work/shared/datasets/opencv_stereo_chessboard")):
        if d.is_dir() and glob.glob(str(d / "left*.jpg")):
            return d
    return None


def _detect_stereo(d: Path):
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    objp = np.zeros((54, 3))
    objp[:, :2] = np.mgrid[0:9, 0:6].T.reshape(-1, 2) * 30.0
    views = {}
    for side in ("left", "right"):
        vs = []
        for p in sorted(glob.glob(str(d / f"{side}*.jpg"))):
            img = cv2.imread(p, cv2.IMREAD_GRAYSCALE)
            ok, c = cv2.findChessboardCorners(img, (9, 6))
            assert ok, p
            c = cv2.cornerSubPix(img, c, (11, 11), (-1, -1), crit)
            vs.append(View(os.path.basename(p)[len(side):-4], objp, c.reshape(-1, 2).astype(np.float64)))
        views[side] = Observations((640, 480), vs, target="chessboard:9x6:30mm", units="mm")
    return views, objp


@pytest.mark.skipif(_stereo_dir() is None, reason="OpenCV stereo images not available")
def test_opencv_stereo_pairs_agree_with_stereo_calibrate():
    obs, objp = _detect_stereo(_stereo_dir())
    L, R = obs["left"], obs["right"]
    assert L.names == R.names
    for a, b in zip(L.views, R.views):  # the same corner order in both images of a pair
        assert np.dot(a.image_points[-1] - a.image_points[0], b.image_points[-1] - b.image_points[0]) > 0
    dist = ("k1", "k2", "p1", "p2", "k3")
    single = {s: calibrate(obs[s], distortion=dist) for s in obs}
    ours = calibrate_rig(obs, distortion=dist, skew=False)
    crit = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)
    n = len(L)
    ret = cv2.stereoCalibrate(
        [objp.astype(np.float32)] * n,
        [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in L.views],
        [v.image_points.astype(np.float32).reshape(-1, 1, 2) for v in R.views],
        single["left"].K.copy(), single["left"].dist.copy(), single["right"].K.copy(), single["right"].dist.copy(),
        (640, 480), flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=crit,
    )
    rms_cv, K1, D1, K2, D2, Rcv, Tcv = ret[:7]
    rel = ours.relative_pose("right", "left")  # X_right = R X_left + T, as stereoCalibrate
    assert abs(np.linalg.norm(rel.t) / np.linalg.norm(Tcv) - 1) < 0.005
    assert np.degrees(rotation_angle(rel.R, Rcv)) < 0.1
    for mine, K, D in (("left", K1, D1), ("right", K2, D2)):
        confirm_equal(ours.cameras[mine].K, K, rtol=1e-3, atol=0.5, what=f"K {mine}")
        confirm_equal(ours.cameras[mine].dist[:5], D.ravel()[:5], atol=5e-3, what=f"dist {mine}")
    # the same quantity: sqrt(sum |r|^2 / number of image points of both cameras)
    assert ours.rms <= rms_cv * (1 + 1e-9)
    assert 0.3 < ours.rms < 0.6
    # every extrinsic has a standard deviation
    assert np.linalg.norm(ours.std["right"]["t"]) > 0


def test_zero_skew_rig_with_two_common_poses():
    """With the zero-skew prior two board poses suffice (IAC with B12 = 0, Zhang with 2 views)."""
    rng = np.random.default_rng(43)
    sc = random_rig_scene(3, 2, rng, skew=False)
    obs = synthesize(sc, 0.0, rng)
    res = calibrate_rig(obs, distortion="none", skew=False, refine=False)
    assert "fallback" not in res.init
    assert _max_errors({n: res.cameras[n].K for n in sc.names}, res.cam_from_ref, res.frames, sc) < 1e-8
    with pytest.raises(DegenerateGeometryError):
        calibrate_rig(obs, distortion="none", skew=True)  # 2 poses cannot give the skew


def test_a_replaced_camera_whose_factorisation_puts_points_behind_it_is_written(tmp_path, monkeypatch):
    """The factorised camera's RMS is inf when it puts board points behind it (the exploratory test: a
    camera's frames renumbered by a lost frame); init["repaired_cameras"] held the inf and saving the
    result failed with 'Out of range float values are not JSON compliant'. It holds null now."""
    import planecal.solvers.rig.initialise as ini

    rng = np.random.default_rng(4)
    obs = synthesize(random_rig_scene(3, 10, rng), 0.2, rng)
    real = ini._reproj_rms
    calls = []

    def behind_once(data, c, *args):  # the first camera checked by the repair: its points behind it
        calls.append(c)
        return np.inf if len(calls) == 1 else real(data, c, *args)

    monkeypatch.setattr(ini, "_reproj_rms", behind_once)
    res = calibrate_rig(obs)
    monkeypatch.undo()
    (name, rec), = res.init["repaired_cameras"].items()
    assert rec["factorisation_rms"] is None and np.isfinite(rec["replacement_rms"])
    assert "board points behind it" in res.init["how"]["cameras"][name]
    res.save(tmp_path / "rig.json")
    assert RigResult.load(tmp_path / "rig.json").init["repaired_cameras"][name]["factorisation_rms"] is None


def test_a_rig_result_writes_non_finite_init_values_as_null(tmp_path):
    rng = np.random.default_rng(5)
    res = calibrate_rig(synthesize(random_rig_scene(2, 8, rng), 0.2, rng))
    res.init["extra"] = {"inf": float("inf"), "nan": [float("nan"), 1.0]}
    res.save(tmp_path / "rig.json")
    assert RigResult.load(tmp_path / "rig.json").init["extra"] == {"inf": None, "nan": [None, 1.0]}


def test_the_api_records_the_board_unit_as_the_command_does():
    """planecal.calibrate_rig dropped the unit (only the command line recorded it), so the opencv-stereo and
    Kalibr exports of an API result said its target size had no unit."""
    from planecal.sim.rig_scene import random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.solvers.rig import calibrate_rig

    obs = rig_synthesize(random_rig_scene(2, 6, np.random.default_rng(3), skew=False), 0.1, np.random.default_rng(4))
    assert {o.units for o in obs.cameras.values()} == {"mm"}
    assert calibrate_rig(obs).options["units"] == "mm"
    assert calibrate_rig(obs, refine=False).options["units"] == "mm"


@pytest.mark.skipif(_stereo_dir() is None, reason="OpenCV stereo images not available")
def test_smz_poses_carries_the_findings_of_the_intrinsics_it_holds():
    """method='smz' (refine='poses'): the intrinsics each camera's calibration alone estimated are held;
    what the views leave undetermined in them is named, recorded and refused by strict (the result
    had no warning and strict passed, while refine='full' refused the same views); their covariance is
    propagated into the poses' (no note that the poses' standard deviations hold them exact)."""
    from planecal.solvers.observability import UndeterminedError

    obs, _ = _detect_stereo(_stereo_dir())
    res = calibrate_rig(obs, method="smz")
    held = res.init["held_intrinsics"]
    assert set(held) == {"left", "right"}
    assert held["left"]["std"]["fx"] > 0 and held["left"]["std"]["skew"] > 0  # (the skew is free in a rig)
    named = [w for w in res.warnings if "(its intrinsics estimated from its views, held in the rig): the lens "
             "distortion is not determined" in w]
    assert named and all(q for n in held for q, _ in held[n]["findings"])
    assert not [w for w in res.warnings if "exact" in w]  # (their covariance is in the poses' std)
    assert set(res.options["held_covariance"]) == {"left", "right"}
    with pytest.raises(UndeterminedError, match=r"left\.k"):
        calibrate_rig(obs, method="smz", strict=True)


def _five_camera_rig(seed: int) -> RigObservations:
    """A 5-camera arc (camera k at (120k, 10k, 0) mm, yawed -8k deg, fx 900 + 30k px, k1 -0.2 - 0.02k)
    and 40 random poses of an 11 x 8 board of 25 mm, 0.2 px noise, whole views only: with seed 3 the
    last camera sees 3 frames (the tester's rig of rigs #1)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    W, H = 1280, 960

    def pose(rv_deg, centre):
        R = Rotation.from_rotvec(np.radians(rv_deg)).as_matrix()
        return Pose(R, -R @ np.asarray(centre, float))

    from planecal.models import Camera

    cams = {f"cam{k}": Camera("opencv5", np.array([900 + 30 * k, (900 + 30 * k) * 1.001, 640 + 5 * k, 480 - 4 * k, 0.0,
                                                   -0.2 - 0.02 * k, 0.05, 0, 0, 0.0]), (W, H)) for k in range(5)}
    truth = {f"cam{k}": pose([0, -8 * k, 0], [120 * k, 10 * k, 0]) for k in range(5)}
    obj = np.array([[i * 25.0, j * 25.0, 0] for j in range(8) for i in range(11)])
    views = {n: [] for n in cams}
    for f in range(40):
        rv = rng.normal(0, 20, 3)
        rv[2] = rng.uniform(-30, 30)
        R = Rotation.from_rotvec(np.radians(rv)).as_matrix()
        c = np.array([rng.uniform(-100, 600), rng.uniform(-150, 150), rng.uniform(700, 1100)])
        rfb = Pose(R, c - R @ np.array([125, 87.5, 0.0]))
        for n, cam in cams.items():
            P = truth[n] @ rfb
            uv = cam.project(obj @ P.R.T + P.t) + rng.normal(0, 0.2, (len(obj), 2))
            ok = np.isfinite(uv).all(1) & (uv[:, 0] > 0) & (uv[:, 0] < W - 1) & (uv[:, 1] > 0) & (uv[:, 1] < H - 1)
            if ok.all():
                views[n].append(View(f"f{f:02d}", obj, uv, np.arange(len(obj))))
    return RigObservations({n: Observations((W, H), v, units="mm") for n, v in views.items()})


def test_a_camera_grown_from_three_frames_is_restarted_from_its_calibration_alone():
    """rigs #1: the camera of 3 frames, grown by the closed form (5 px at the start), ended at cx 62 px
    for 660 and 270 mm off at 0.92 px (the others 0.28 px) without a word, while its views alone
    calibrate at 0.27 px; restarted from that calibration, the rig's cost is lower and it is right."""
    obs = _five_camera_rig(3)
    assert len(obs.cameras["cam4"]) == 3
    res = calibrate_rig(obs, skew=False)
    r = res.init["restarts"]["cam4"]
    assert r["kept"] and r["rig_rms"] > 3 * r["alone_rms"] and r["rig_rms_restarted"] < 0.35
    assert "restarted from its calibration alone" in res.init["how"]["cameras"]["cam4"]
    assert abs(res.cameras["cam4"].camera.params[2] - 660) < 30 and res.cameras["cam4"].rms < 0.35
    C = -res.cam_from_ref["cam4"].R.T @ res.cam_from_ref["cam4"].t
    assert np.linalg.norm(C - [480, 40, 0]) < 10, C
    assert not [w for w in res.warnings if "fit alone far better" in w]


def test_a_camera_left_in_a_wrong_minimum_is_named(monkeypatch):
    """When the restart does not win (here: it is started at a useless pose), the camera whose RMS in the
    rig is several times its calibration alone is named, with the local minimum as a cause (the fit alone
    from the rig's solution stays in the rig's minimum and could not see it)."""
    from planecal.solvers.rig import calibrate as rig_calibrate

    monkeypatch.setattr(rig_calibrate, "relative_pose_average", lambda *a: (np.eye(3), np.array([0.0, 0.0, -5e3])))
    res = calibrate_rig(_five_camera_rig(3), skew=False)
    assert not res.init["restarts"]["cam4"]["kept"]
    (w,) = [w for w in res.warnings if "fit alone far better" in w]
    assert "camera 'cam4' (RMS" in w and "wrong local minimum for camera 'cam4'" in w


def test_smz_poses_std_include_the_held_calibrations_covariance():
    """method='smz' (refine='poses') holds each camera's calibration alone; the poses' std now include
    that calibration's covariance (sigma #5: tz empirical sd 2.93 mm, reported 0.091). z of cam1's
    pose over 16 noise draws: rms in [0.55, 1.5] (an honest sigma at > 99 %), and no note that the std
    hold the intrinsics exact."""
    sc = random_rig_scene(2, 12, np.random.default_rng(11), model="pinhole")
    truth = sc.cam_from_ref[1]
    z = []
    for i in range(16):
        r = calibrate_rig(synthesize(sc, 0.3, np.random.default_rng([5, i])), method="smz", distortion="none")
        assert set(r.options["held_covariance"]) == {"cam0", "cam1"}
        assert not [w for w in r.warnings if "exact" in w]
        p = r.cam_from_ref["cam1"]
        z.append(np.concatenate([np.degrees(rotvec_from_R(p.R) - rotvec_from_R(truth.R)) / r.std["cam1"]["rotvec_deg"],
                                 (p.t - truth.t) / r.std["cam1"]["t"]]))
    rms = np.sqrt(np.mean(np.square(z), 0))
    assert np.all(rms > 0.55) and np.all(rms < 1.5), rms


def test_fewer_terms_advises_the_next_simpler_model_not_the_one_applied():
    """sigma #7: a rig camera estimating k1,k2 was advised "estimate fewer terms (e.g. distortion k1,k2)"."""
    from planecal.models.base import get_model
    from planecal.solvers.rig.results import fewer_terms

    cv, kb = get_model("opencv5"), get_model("kb4")
    base = ["fx", "fy", "cx", "cy", "skew"]
    assert fewer_terms(cv, base + ["k1", "k2"]) == "e.g. distortion k1"
    assert fewer_terms(cv, base + ["k1"]) == "e.g. distortion none"
    assert fewer_terms(cv, base + ["k1", "k2", "p1", "p2", "k3"]) == "e.g. distortion k1,k2,p1,p2"
    assert fewer_terms(cv, base + ["k1", "k2", "p1", "p2"]) == "e.g. distortion k1,k2"  # (p1, p2 as a pair)
    assert fewer_terms(kb, base + ["k1", "k2", "k3", "k4"]) == "e.g. distortion k1,k2,k3"
    # (for a camera of a rig: that camera alone, F2 of the fourth docs round; the terms for all would drop
    # the other cameras' terms too)
    assert fewer_terms(kb, base + ["k1", "k2", "k3", "k4"], "left") == "e.g. distortion left=k1,k2,k3"
    assert fewer_terms(cv, base + ["k1"], "right") == "e.g. distortion right=none"


def test_rig_distortion_advice_names_what_was_not_applied():
    """The finding of a rig camera whose k1,k2 the views leave undetermined advises k1 (it advised k1,k2, the
    option given), in the warning and in strict's refusal."""
    from planecal.solvers.observability import UndeterminedError

    obs = synthesize(random_rig_scene(2, 20, np.random.default_rng(11), model="opencv5"), 0.3,
                     np.random.default_rng([5, 0]))
    res = calibrate_rig(obs, distortion="k1,k2")
    (w,) = [w for w in res.warnings if "camera 'cam0': the lens distortion is not determined" in w]
    assert w.endswith("or estimate fewer terms (e.g. distortion cam0=k1)")
    with pytest.raises(UndeterminedError, match=r"estimate fewer terms \(e\.g\. distortion cam0=k1\)\)"):
        calibrate_rig(obs, distortion="k1,k2", strict=True)


def test_rig_results_compare_by_identity():
    """api #5 (third round): == and `in` on a RigResult raised numpy's ambiguous-truth error."""
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene
    from planecal.solvers.rig import calibrate_rig

    sc = ueshiba_scene(n_cameras=2, n_planes=5)
    a = calibrate_rig(rig_synthesize(sc, 0.3, np.random.default_rng(0)), distortion="k1")
    b = calibrate_rig(rig_synthesize(sc, 0.3, np.random.default_rng(0)), distortion="k1")
    assert a == a and a != b and a in [b, a] and [b, a].index(a) == 1
    name = next(iter(a.cameras))
    assert a.cameras[name] != b.cameras[name] and a.cameras[name] in [b.cameras[name], a.cameras[name]]


def test_a_rig_result_keeps_its_own_copy_of_the_observations():
    """``rig.observations.cameras[n]`` was the caller's object: moving a point after calibrating moved it
    in the result too (review, third round; single-camera results had been fixed)."""
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene
    from planecal.solvers.rig import calibrate_rig

    obs = rig_synthesize(ueshiba_scene(n_cameras=2, n_planes=5), 0.3, np.random.default_rng(0))
    rig = calibrate_rig(obs, distortion="k1")
    name = next(iter(obs.cameras))
    kept = rig.observations.cameras[name].views[0].image_points.copy()
    assert rig.observations.cameras[name] is not obs.cameras[name]
    obs.cameras[name].views[0].image_points[0] += 5.0
    np.testing.assert_array_equal(rig.observations.cameras[name].views[0].image_points, kept)
