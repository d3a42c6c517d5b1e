"""calibrate_rig with intrinsics known beforehand, partial-view rigs, the start's plausibility check."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import (
    InputError,
    calibrate,
    calibrate_rig,  # (the public name: it loads the camera-file readers)
)
from planecal.models import Camera
from planecal.observations import Observations, RigObservations, View
from planecal.sim.rig_scene import pose_errors, random_rig_scene, synthesize
from planecal.sim.ring import ring_rig
from planecal.solvers.bundle import BundleProblem, BundleState, camera_block
from planecal.solvers.known_intrinsics import KnownIntrinsics, PriorBundleProblem
from planecal.solvers.rig import initialise as rig_module  # the module whose names calibrate_rig calls

from conftest import confirm_equal


@pytest.fixture(scope="module")
def partial_scene():
    rng = np.random.default_rng(11)
    sc = random_rig_scene(4, 18, rng, visibility="partial", model="opencv5", skew=False)
    return sc, rng


def test_known_intrinsics_noise_free_rig_is_exact(partial_scene):
    sc, rng = partial_scene
    obs = synthesize(sc, 0.0, rng)
    known = {n: sc.cameras[c] for c, n in enumerate(sc.names)}
    for refine in (False, True):  # the PnP + averaging start alone, and after the bundle
        res = calibrate_rig(obs, intrinsics=known, refine=refine)
        pos, ang = pose_errors([res.cam_from_ref[n] for n in sc.names], sc)
        assert pos.max() < 1e-6 and ang.max() < 1e-8, (pos, ang)
        for c, n in enumerate(sc.names):  # fixed: exactly the given parameters
            assert np.array_equal(res.cameras[n].camera.params, sc.cameras[c].params)
    assert res.fixed_intrinsics == sc.names
    assert res.init["method"].startswith("known intrinsics")
    assert all(h == "PnP with the known intrinsics" for h in res.init["how"]["cameras"].values())


def test_one_known_camera_and_the_others_calibrated(partial_scene):
    sc, rng = partial_scene
    obs = synthesize(sc, 0.2, rng)
    res = calibrate_rig(obs, intrinsics={"cam1": sc.cameras[1]}, skew=False, distortion="k1,k2,p1,p2")
    assert res.fixed_intrinsics == ["cam1"]
    assert np.array_equal(res.cameras["cam1"].camera.params, sc.cameras[1].params)
    assert res.cameras["cam1"].free_names == []
    assert res.cameras["cam0"].free_names[:4] == ["fx", "fy", "cx", "cy"]
    pos, ang = pose_errors([res.cam_from_ref[n] for n in sc.names], sc)
    assert pos.max() < 5.0 and ang.max() < 0.3, (pos, ang)
    assert res.rms < 0.3


@pytest.fixture(scope="module")
def ring():
    return ring_rig(3, n_frames=70)


def test_ring_rig_partial_views_all_used(ring):
    """Different corner ids per camera in one frame, frames seen by one camera: all in the bundle."""
    sc, obs = ring.scene, ring.observations
    vis = sc.visibility
    assert (vis.sum(0) == 1).any() and (vis.sum(0) >= 2).any()
    partial = [v for o in obs.cameras.values() for v in o.views if len(v) < len(sc.board)]
    assert partial
    res = calibrate_rig(obs, intrinsics=ring.closeup)
    seen = [sc.frame_names[j] for j in np.flatnonzero(vis.any(0))]
    assert sorted(res.frames) == sorted(seen)
    assert sum(c.n_points for c in res.cameras.values()) == sum(len(v) for o in obs.cameras.values() for v in o.views)
    pos, ang = pose_errors([res.cam_from_ref[n] for n in sc.names], sc)
    assert pos.max() < 60.0 and ang.max() < 1.5, (pos, ang)  # the close-up intrinsics' errors dominate


def test_refine_intrinsics_with_the_close_up_prior(ring):
    sc, obs = ring.scene, ring.observations
    fixed = calibrate_rig(obs, intrinsics=ring.closeup)
    res = calibrate_rig(obs, intrinsics=ring.closeup, refine_intrinsics=True)
    assert res.fixed_intrinsics == []
    for n, info in res.options["intrinsics"].items():
        assert info["covariance"] and info["prior"] == ring.closeup[n].free_names
    # the prior's sigma is the rig's image sigma with the intrinsics fixed (0.3 px simulated)
    assert 0.25 < res.options["intrinsics_prior_sigma"] < 0.35
    assert 0.25 < res.sigma0 < 0.35
    p_fix, _ = pose_errors([fixed.cam_from_ref[n] for n in sc.names], sc)
    p_ref, _ = pose_errors([res.cam_from_ref[n] for n in sc.names], sc)
    assert np.sqrt(np.mean(p_ref**2)) < np.sqrt(np.mean(p_fix**2))
    # the refined focal lengths are nearer the truth than the close-up ones, on average
    e_close = [abs(ring.closeup[n].K[0, 0] - sc.cameras[c].K[0, 0]) for c, n in enumerate(sc.names)]
    e_rig = [abs(res.cameras[n].K[0, 0] - sc.cameras[c].K[0, 0]) for c, n in enumerate(sc.names)]
    assert np.mean(e_rig) < np.mean(e_close)
    # and their sigma is below the close-up's (the prior plus the rig's views)
    for n in sc.names:
        assert res.cameras[n].std["fx"] < ring.closeup[n].std["fx"]


def test_prior_gradient_and_normal_matrix_against_central_differences():
    rng = np.random.default_rng(5)
    sc = random_rig_scene(2, 6, rng, model="opencv5", skew=False)
    obs = synthesize(sc, 0.3, rng)
    lens = sc.cameras[0].lens
    p0 = sc.cameras[0].params.copy()
    blocks = [camera_block(lens, p0 + 0.0, ("k1", "k2"), skew=False, fix_aspect=False, fix_principal_point=False),
              camera_block(sc.cameras[1].lens, sc.cameras[1].params, (), skew=False, fix_aspect=False,
                           fix_principal_point=False, free_intrinsics=False)]
    views = [(c, j, v) for c, n in enumerate(sc.names) for j, v in enumerate(obs.cameras[n].views)]
    P = len(sc.board)
    img = np.stack([v.image_points for _, _, v in views])
    obj = np.stack([v.object_points for _, _, v in views])
    A = rng.normal(size=(6, 6))
    cov = A @ A.T + 6 * np.eye(6)
    names = ["fx", "fy", "cx", "cy", "k1", "k2"]
    known = KnownIntrinsics(sc.cameras[0], cov, names, "test")
    keep, L = known.prior(names)
    assert keep == names
    confirm_equal(L.T @ L, np.linalg.inv(cov), atol=1e-12, rtol=1e-9, what="L^T L")
    pos = np.array([lens.index(n) for n in names])
    prior_mean = p0[pos] + rng.normal(size=6)
    problem = PriorBundleProblem(blocks, [c for c, _, _ in views], [j for _, j, _ in views], img,
                                 np.ones((len(views), P), bool), obj, camera_free=np.array([False, True]),
                                 priors={0: (pos, prior_mean, L)}, prior_sigma=0.4)
    state = BundleState([p0.copy(), sc.cameras[1].params.copy()], np.stack([p.R for p in sc.cam_from_ref]),
                        np.stack([p.t for p in sc.cam_from_ref]), np.stack([f.R for f in sc.frames]),
                        np.stack([f.t for f in sc.frames]), np.zeros((0, 3)))
    sys = problem.linearize(state)
    assert abs(sys.cost - problem.cost(state)) <= 1e-9 * sys.cost
    cols = problem.cam_cols[0]
    h = 1e-4 * np.maximum(np.abs(p0[blocks[0].free_idx]), 1e-2)
    for k, col in enumerate(cols):  # gradient of the cost w.r.t. camera 0's free parameters
        d = np.zeros(problem.n_r)
        d[col] = h[k]
        ne = np.zeros((problem.n_e, 6))
        num = (problem.cost(problem.retract(state, d, ne)) - problem.cost(problem.retract(state, -d, ne))) / (2 * h[k])
        confirm_equal(sys.g_r[col], num, atol=1e-6 * max(abs(num), 1.0), rtol=1e-5, what=f"gradient {k}")
    # the prior's own normal-matrix block is (s L)^T (s L), constant
    plain = BundleProblem(blocks, [c for c, _, _ in views], [j for _, j, _ in views], img,
                                     np.ones((len(views), P), bool), obj, camera_free=np.array([False, True]))
    diff = sys.H_rr - plain.linearize(state).H_rr
    ix = cols[np.searchsorted(blocks[0].free_idx, pos)]
    confirm_equal(diff[np.ix_(ix, ix)], 0.16 * (L.T @ L), atol=1e-9, rtol=1e-9, what="prior block")
    assert problem.redundancy == plain.redundancy + 6


def test_implausible_linear_start_falls_back_to_the_per_camera_start(monkeypatch, partial_scene):
    """Issue 10: a start with fx = 0 for one camera ended in singular normal equations."""
    sc, rng = partial_scene
    full = random_rig_scene(3, 10, np.random.default_rng(2), model="pinhole", skew=False)
    obs = synthesize(full, 0.2, rng)
    original = rig_module._initialize_factorization

    def broken(*args, **kwargs):
        init = original(*args, **kwargs)
        init.K["cam1"] = np.diag([0.0, 0.0, 1.0])
        return init

    good = calibrate_rig(obs, skew=False)
    assert "fallback" not in good.init
    monkeypatch.setattr(rig_module, "_initialize_factorization", broken)
    res = calibrate_rig(obs, skew=False)
    assert "cam1 (fx = 0" in res.init["fallback"]
    assert abs(res.rms - good.rms) < 1e-6 * good.rms  # the same optimum, from another start
    for n in full.names:
        confirm_equal(res.cam_from_ref[n].t, good.cam_from_ref[n].t, atol=1e-4, what=f"{n} t")


def test_bad_known_intrinsics(partial_scene, tmp_path):
    sc, rng = partial_scene
    obs = synthesize(sc, 0.0, rng)
    cam = sc.cameras[0]
    with pytest.raises(InputError, match="'nope', which is not a camera of the rig"):
        calibrate_rig(obs, intrinsics={"nope": cam})
    other = Camera(cam.model, cam.params, (1280, 720))
    with pytest.raises(InputError, match="images of 1280x720 px, but its observations are 640x480 px"):
        calibrate_rig(obs, intrinsics={"cam0": other})
    with pytest.raises(InputError, match="expected a Camera"):
        calibrate_rig(obs, intrinsics={"cam0": 3.0})
    with pytest.raises(InputError, match="refine_intrinsics refines"):
        calibrate_rig(obs, refine_intrinsics=True)
    with pytest.raises(InputError, match="needs the full joint refinement"):
        calibrate_rig(obs, intrinsics={"cam0": cam}, refine_intrinsics=True, refine="poses")
    with pytest.raises(InputError, match="option 'distortion' is given for camera 'cam0', whose intrinsics"):
        calibrate_rig(obs, intrinsics={"cam0": cam}, distortion={"cam0": "k1"})
    with pytest.raises(InputError, match="intrinsics must be a dict"):
        calibrate_rig(obs, intrinsics=[cam])
    obsf = Observations((640, 480), [View("a", [[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.zeros((4, 2)))])
    with pytest.raises(InputError, match="holds no camera"):  # a file that is no camera
        p = obsf.save(tmp_path / "obs.json")
        calibrate_rig(obs, intrinsics={"cam0": p})


def test_known_intrinsics_from_a_result_carry_its_covariance(ring, tmp_path):
    close = ring.closeup["cam0"]
    path = close.save(tmp_path / "cam0.json")
    res = calibrate_rig(RigObservations(dict(ring.observations.cameras)), intrinsics={"cam0": str(path)},
                        skew=False, distortion="k1,k2,p1,p2")
    info = res.options["intrinsics"]["cam0"]
    assert info == {"source": str(path), "fixed": True, "covariance": True, "propagated": True}
    held = res.options["held_covariance"]["cam0"]  # (the file's covariance, propagated into the poses')
    assert held["names"] == close.free_names
    confirm_equal(np.array(held["covariance"]), close.covariance, atol=0, rtol=1e-12, what="held covariance")
    confirm_equal(res.cameras["cam0"].camera.params, close.camera.params, atol=1e-12, rtol=1e-12, what="params")


def test_a_camera_file_is_read_after_a_plain_import(tmp_path):
    """``import planecal`` loads nothing eagerly; ``planecal.calibrate_rig(intrinsics={name: path})``
    still reads the file (a fresh interpreter, as a user's script)."""
    import subprocess
    import sys

    code = ("import planecal, sys; "
            "from planecal.solvers.known_intrinsics import as_known_intrinsics; "
            "planecal.calibrate_rig; "
            f"k = as_known_intrinsics({str(tmp_path / 'cam.json')!r}, 'cam0'); print(k.camera.params[0])")
    cam = Camera("opencv5", np.array([700.0, 701.0, 320.0, 240.0, 0, 0.1, 0, 0, 0, 0]), (640, 480))
    from planecal.io.writers import export

    export(cam, "json", tmp_path / "cam.json")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert float(out.stdout) == 700.0


def test_intrinsics_of_a_telescope_for_a_webcam_are_refused_not_a_cv2_error():
    """A focal length of 1e7 px: every ray of a view has one direction and OpenCV's planar PnP raises. The
    focal-length check (test_known_intrinsics.py) refuses it first: 1.4e4 times what the views imply."""
    scene = random_rig_scene(2, 6, np.random.default_rng(3), skew=False)
    ro = synthesize(scene, 0.1, np.random.default_rng(4))
    n = list(ro.cameras)[0]
    w, h = ro.cameras[n].image_size
    with pytest.raises(InputError, match=f"the given intrinsics of camera {n!r} .* do not fit its views"):
        calibrate_rig(ro, intrinsics={n: Camera("pinhole", [1e7, 1e7, w / 2, h / 2, 0], (w, h))})


def test_options_that_hold_parameters_apply_to_refined_known_intrinsics(partial_scene):
    """skew=False, fix_aspect, fix_principal_point and fewer distortion terms hold the parameters of
    a refined known camera as they do for the others, and the record says so (they were ignored,
    while the record said skew False, distortion [])."""
    sc, rng = partial_scene
    obs = synthesize(sc, 0.2, rng)
    from planecal import calibrate

    c0 = calibrate(obs.cameras["cam0"], skew=True)  # the file: skew and five terms estimated
    assert "skew" in c0.free_names and "k3" in c0.free_names
    res = calibrate_rig(obs, intrinsics={"cam0": c0}, refine_intrinsics=True, skew=False, fix_aspect=True,
                fix_principal_point=True, distortion="k1,k2")
    cam = res.cameras["cam0"]
    assert cam.free_names == ["fx", "k1", "k2"]
    p = dict(zip(cam.camera.param_names, cam.camera.params))
    W, H = obs.cameras["cam0"].image_size
    assert p["skew"] == 0.0 and p["fy"] == p["fx"] and (p["cx"], p["cy"]) == ((W - 1) / 2, (H - 1) / 2)
    assert p["p1"] == p["p2"] == p["k3"] == 0.0
    assert cam.options == {"model": "opencv5", "distortion": ["k1", "k2"], "skew": False, "fix_aspect": True,
                           "fix_principal_point": True, "fix": []}
    info = res.options["intrinsics"]["cam0"]
    assert info["refined"] == ["fx", "k1", "k2"] and info["prior"] == ["fx", "k1", "k2"]
    assert set(info["held_by_options"]) == {"cx", "cy", "skew", "p1", "p2", "k3"}
    # the other cameras get the same options
    assert res.cameras["cam1"].free_names == ["fx", "k1", "k2"]


def test_known_prior_conditioned_on_the_held_parameters():
    """The prior on the parameters left free is the source's Gaussian conditioned on the held values:
    its covariance is the inverse of the free block of the source's information matrix, and its mean
    moves with the correlations (checked here against the information form)."""
    from planecal.solvers.rig.refine import _known_block

    rng = np.random.default_rng(8)
    cam = Camera("opencv5", np.array([800.0, 801.0, 330.0, 250.0, 0.0, -0.2, 0.05, 0.0, 0.0, 0.01]), (640, 480))
    names = ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    A = rng.normal(size=(9, 9))
    S = A @ A.T * 1e-3 + np.diag([0.5, 0.5, 0.3, 0.3, 1e-4, 1e-4, 1e-6, 1e-6, 1e-3])
    known = KnownIntrinsics(cam, S, names, "test")
    block, (pos, mean, L), record = _known_block(known, cam.params, skew=False, fix_principal_point=True,
                                                 distortion="k1,k2")
    kept = [names.index(q) for q in ("fx", "fy", "k1", "k2")]
    held = [names.index(q) for q in ("cx", "cy", "p1", "p2", "k3")]
    assert [cam.param_names[i] for i in pos] == ["fx", "fy", "k1", "k2"]
    Lam = np.linalg.inv(S)
    cov = np.linalg.inv(Lam[np.ix_(kept, kept)])
    confirm_equal(np.linalg.inv(L.T @ L), cov, rtol=1e-8, atol=1e-14, what="conditional covariance")
    mu = cam.params[[0, 1, 2, 3, 5, 6, 7, 8, 9]]
    d = np.array([319.5, 239.5, 0.0, 0.0, 0.0]) - mu[held]
    confirm_equal(mean, mu[kept] - cov @ Lam[np.ix_(kept, held)] @ d, rtol=1e-10, atol=1e-10, what="conditional mean")
    assert record["prior_covariance"] and record["held"]["k3"] == 0.0
    with pytest.raises(InputError, match="camera 'x': distortion applies .* has no term"):
        _known_block(known, cam.params, distortion="k4", where="camera 'x': ")


def test_a_refined_known_camera_keeps_its_model_under_the_rigs_global_options():
    """The reviewer's cases: a distortion given once for all cameras (the command line's only form) was
    applied to a refined known camera of another model by term name (a known pinhole camera was refused, a
    kb4 camera had k3, k4 held at 0; an opencv5 camera takes it: the test above), and fix was checked
    against the rig's default model (fix k4 of a known opencv8 camera was refused)."""
    from planecal import calibrate
    from planecal.sim.rig_scene import random_rig_scene, synthesize

    rng = np.random.default_rng(11)
    obs = synthesize(random_rig_scene(3, 18, rng, visibility="partial", model="opencv5", skew=False), 0.2, rng)
    kb4_free = ["fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"]
    for model, free in (("pinhole", ["fx", "fy", "cx", "cy"]), ("kb4", kb4_free)):
        c0 = calibrate(obs.cameras["cam0"], model=model)
        r = calibrate_rig(obs, intrinsics={"cam0": c0}, refine_intrinsics=True, skew=False, distortion="k1,k2")
        assert r.cameras["cam0"].free_names == free, model
        assert r.cameras["cam1"].free_names == ["fx", "fy", "cx", "cy", "k1", "k2"]
    r = calibrate_rig(obs, intrinsics={"cam0": c0}, refine_intrinsics=True, skew=False, fix="k3")  # (kb4: has k3)
    assert "k3" not in r.cameras["cam0"].free_names and "k3" not in r.cameras["cam1"].free_names
    rng = np.random.default_rng(11)
    obs = synthesize(random_rig_scene(4, 18, rng, visibility="partial", model="opencv5", skew=False), 0.2, rng)
    c8 = calibrate(obs.cameras["cam0"], model="opencv8", distortion="k1,k2,p1,p2,k3,k4")
    r = calibrate_rig(obs, intrinsics={"cam0": c8}, refine_intrinsics=True, skew=False, fix={"cam0": "k4"})
    assert "k4" not in r.cameras["cam0"].free_names and "k3" in r.cameras["cam0"].free_names


def test_options_holding_a_known_camera_far_from_its_intrinsics_are_refused():
    """The reviewer's case: fix_aspect on a known camera whose fy/fx is 0.72 (with its covariance as the prior)
    ended in 'did not converge' with a hint about the target size; it is refused naming the option."""
    from planecal import calibrate
    from planecal.sim.rig_scene import ueshiba_scene

    sc = ueshiba_scene(n_cameras=3)
    obs = synthesize(sc, 0.3, np.random.default_rng(3))
    n0 = sc.names[0]
    alone = calibrate(obs.cameras[n0], skew=True, distortion="k1,k2")
    with pytest.raises(InputError, match=rf"camera '{n0}': the options \(fix_aspect\) hold fy = fx, which its known "
                                         r"intrinsics .* put [0-9]+ standard deviations away"):
        calibrate_rig(obs, distortion="k1,k2", fix_aspect=True, intrinsics={n0: alone}, refine_intrinsics=True)


def _held_scene():
    """Two pinhole cameras, 8 frames, 0.3 px; the intrinsics of each from its own 10 other views."""
    sc = random_rig_scene(2, 8, np.random.default_rng(11), model="pinhole", skew=False)
    calib = random_rig_scene(2, 10, np.random.default_rng(11), model="pinhole", skew=False)
    assert np.allclose(calib.cameras[1].params, sc.cameras[1].params)
    return sc, calib


def test_held_intrinsics_covariance_is_propagated_into_the_poses():
    """Intrinsics given with a covariance and kept fixed (sigma #3: the poses' std left it out, rotation
    13 sigma off in rms): the poses' covariance is the bundle's (exact intrinsics) plus ``G Sigma_k G^T``;
    ``G = d poses / d k`` checked against central differences of the re-solved rig."""
    sc, calib = _held_scene()
    rng = np.random.default_rng([21, 0])
    cal = synthesize(calib, 0.3, rng)
    obs = synthesize(sc, 0.3, rng)
    intr = {n: calibrate(cal.cameras[n], distortion="none") for n in sc.names}
    res = calibrate_rig(obs, intrinsics=intr, skew=False)
    assert res.options["intrinsics"]["cam1"]["propagated"] and not res.warnings
    bare = {n: r.camera for n, r in intr.items()}  # (the same intrinsics without a covariance: exact)
    cond = calibrate_rig(obs, intrinsics=bare, skew=False)
    assert [w for w in cond.warnings if "carry no covariance" in w and "refine_intrinsics=True" in w]

    def pose(cams):  # cam1's (rotvec [rad], t) and every frame's t, as a vector
        r = calibrate_rig(obs, intrinsics=cams, skew=False)
        p = r.cam_from_ref["cam1"]
        return np.concatenate([p.rotvec, p.t] + [r.frames[f].t for f in sc.frame_names])

    cols, Sig = [], []
    for n in sc.names:  # d pose / d k by central differences, one column per held parameter
        k = intr[n]
        for q in k.free_names:
            h = 1e-4 * max(1.0, abs(k.camera.params[k.camera.param_names.index(q)]))
            d = {}
            for s in (1, -1):
                p = k.camera.params.copy()
                p[k.camera.param_names.index(q)] += s * h
                d[s] = pose(dict(bare, **{n: Camera(k.camera.model, p, k.camera.image_size)}))
            cols.append((d[1] - d[-1]) / (2 * h))
        Sig.append(k.covariance)
    G = np.array(cols).T
    S = np.zeros((G.shape[1], G.shape[1]))
    S[:4, :4], S[4:, 4:] = Sig
    extra = G @ S @ G.T
    got = res.extrinsic_cov["cam1"] - cond.extrinsic_cov["cam1"]
    confirm_equal(got, extra[:6, :6], atol=1e-3 * np.abs(extra[:6, :6]).max(), rtol=1e-3, what="cam1 pose cov")
    ft = np.array([res.frame_std[f][3:] ** 2 - cond.frame_std[f][3:] ** 2 for f in sc.frame_names]).ravel()
    confirm_equal(ft, np.diag(extra)[6:], atol=1e-3 * np.diag(extra)[6:].max(), rtol=1e-3, what="frame t var")
    assert np.max(np.sqrt(np.diag(got) / np.diag(cond.extrinsic_cov["cam1"]))) > 3  # (tz: 5 mm for 0.18 mm)


def test_held_intrinsics_pose_std_are_honest_by_monte_carlo():
    """The report's Monte Carlo, smaller: new intrinsics (each camera's own views) and new rig views per
    draw; z of cam1's rotation vector and translation over 16 draws: rms near 1 (was 13 for rx). With 16
    draws rms(z) of an honest sigma lies in [0.55, 1.5] at > 99 %; 0 draws warned."""
    sc, calib = _held_scene()
    truth = sc.cam_from_ref[1]
    z = []
    for i in range(16):
        rng = np.random.default_rng([21, i])
        cal = synthesize(calib, 0.3, rng)
        intr = {n: calibrate(cal.cameras[n], distortion="none") for n in sc.names}
        r = calibrate_rig(synthesize(sc, 0.3, rng), intrinsics=intr, skew=False)
        assert not r.warnings
        p = r.cam_from_ref["cam1"]
        z.append(np.concatenate([(np.degrees(p.rotvec - truth.rotvec)) / r.std["cam1"]["rotvec_deg"],
                                 (p.t - truth.t) / r.std["cam1"]["t"]]))
    rms = np.sqrt(np.mean(np.square(z), 0))
    assert np.all(rms > 0.55) and np.all(rms < 1.5), rms


def test_refined_known_pinhole_intrinsics_take_the_distortion_terms_asked_for_them():
    """A file of zero distortion reads as a pinhole camera (the smallest model of its numbers); refined
    with distortion={cam: "k1,k2,p1,p2,k3"} it was refused ('model pinhole has no term(s) k1, ...'),
    which the same file read as opencv5 zeros had calibrated. It is now that opencv5 camera, exactly."""
    from planecal.models import Camera
    from planecal.sim.rig_scene import synthesize as rig_synthesize
    from planecal.sim.rig_scene import ueshiba_scene

    sc = ueshiba_scene(n_cameras=2)
    obs = rig_synthesize(sc, 0.1, np.random.default_rng(3))
    n1 = list(obs.cameras)[0]
    truth = sc.cameras[0]
    guess = Camera("pinhole", np.r_[truth.params[:4] * [0.99, 0.99, 1.0, 1.0], 0.0], truth.image_size)
    r = calibrate_rig(obs, intrinsics={n1: guess}, refine_intrinsics=True, distortion={n1: "k1,k2,p1,p2,k3"})
    cam = r.cameras[n1].camera
    assert cam.model == "opencv5" and r.rms < 0.2, (cam.model, r.rms)
    assert r.cameras[n1].free_names == ["fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"]
    for distortion in (None, "k1,k2"):  # (given for all cameras: a known camera keeps its own model, the rule above)
        r = calibrate_rig(obs, intrinsics={n1: guess}, refine_intrinsics=True, distortion=distortion)
        assert r.cameras[n1].camera.model == "pinhole"
