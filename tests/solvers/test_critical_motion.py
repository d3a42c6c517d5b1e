"""Critical and near-critical view sets of a single camera (Sturm & Maybank 1999): parallel principal lines
are refused only where the bundle does not determine the camera either (docs/methods/planar_dlt_bundle.md 1.3)."""

import numpy as np
import pytest

from planecal import CriticalMotionError, Observations, Pose, calibrate, get_model
from planecal.geometry import R_from_rotvec
from planecal.models import Camera

from conftest import confirm_equal

W, H = 1280, 960
TRUE = np.array([1000.0, 1005.0, 650.0, 470.0])  # fx fy cx cy, cx, cy 10 px off the image centre


def _board():
    gx, gy = np.meshgrid(np.arange(10) * 30.0 - 135.0, np.arange(7) * 30.0 - 90.0)
    return np.c_[gx.ravel(), gy.ravel(), np.zeros(70)]


def _views(tilts, axis, sigma, seed, shifts=None, model="opencv5"):
    """The board tilted by ``tilts`` (deg) about the camera axis ``axis`` (and turned in its plane), 700 mm away
    (``model`` opencv5: k1 -0.1, k2 0.05; pinhole: no distortion)."""
    m = get_model(model)
    p = m.default_params(*TRUE)
    if model == "opencv5":
        p[m.index("k1")], p[m.index("k2")] = -0.1, 0.05
    board = _board()
    rng = np.random.default_rng(seed)
    rolls = np.radians([0.0, 20.0, -10.0, 40.0, -30.0, 60.0, -50.0, 15.0])
    shifts = np.zeros((len(tilts), 3)) if shifts is None else np.asarray(shifts, float)
    img = []
    for k, a in enumerate(tilts):
        R = R_from_rotvec(np.radians(a) * np.asarray(axis, float)) @ R_from_rotvec([0.0, 0.0, rolls[k]])
        uv = m.project(p, Pose(R, np.array([0.0, 0.0, 700.0]) + shifts[k]).apply(board))
        img.append(uv + sigma * rng.standard_normal(uv.shape))
    return Observations.from_arrays([board] * len(tilts), img, (W, H))


SIX_TILTS = [-35.0, -20.0, 0.0, 20.0, 35.0, 10.0]


@pytest.mark.parametrize("axis", [(0, 1, 0), (1, 0, 0), (np.cos(0.7), np.sin(0.7), 0)])
def test_tilts_about_one_axis_at_several_angles_determine_the_principal_point(axis):
    """Their principal lines coincide (the paper's closed form cannot locate the principal point), but three or
    more plane orientations about one axis are not critical: noise-free views give the true camera, and with
    noise its sigma hold (they were refused as a critical motion sequence, while cv2.calibrateCamera returned
    cx 639.6 +- 3.5 px for the true 650 from the same views)."""
    exact = calibrate(_views(SIX_TILTS, axis, 0.0, 0), distortion="k1,k2")
    confirm_equal(exact.camera.params[:4], TRUE, rtol=1e-7, what="fx fy cx cy from noise-free views")
    rec = exact.init["principal_lines_parallel"]
    assert len(rec["views"]) >= 5 and "paper's closed form" in rec["note"]
    for seed in (1, 2):
        r = calibrate(_views(SIX_TILTS, axis, 0.3, seed), distortion="k1,k2")
        z = (r.camera.params[:4] - TRUE) / np.array([r.std[n] for n in ("fx", "fy", "cx", "cy")])
        assert np.all(np.abs(z) < 4.0), z  # (a 4-sigma bound on 8 Gaussian draws)
        assert r.std["cx"] < 0.01 * W and r.std["cy"] < 0.01 * H
        assert not any("critical" in w for w in r.warnings)


def test_the_decision_fades_with_the_tilt_instead_of_flipping():
    """Two degrees more of tilt about the other axis spread the lines past the test's 10 degrees and the set was
    accepted (at 0 and 1 degree it was refused), while the views determine the camera as well with or without
    it: all three calibrate now, with the same sigma of cx within 5 %."""
    std = [calibrate(_near_views(eps), distortion="k1,k2").std["cx"] for eps in (0.0, 1.0, 3.0)]
    confirm_equal(np.array(std) / std[0], np.ones(3), rtol=0.05, what="sigma of cx against the extra tilt")


def _near_views(eps):
    m = get_model("opencv5")
    p = m.default_params(*TRUE)
    p[m.index("k1")], p[m.index("k2")] = -0.1, 0.05
    board = _board()
    rng = np.random.default_rng(1)
    rolls = np.radians([0.0, 20.0, -10.0, 40.0, -30.0, 60.0])
    img = []
    for a, e, roll in zip(SIX_TILTS, [-eps, eps, 0.0, eps, -eps, eps], rolls):
        R = R_from_rotvec([np.radians(e), 0, 0]) @ R_from_rotvec([0, np.radians(a), 0]) @ R_from_rotvec([0, 0, roll])
        uv = m.project(p, Pose(R, np.array([0.0, 0.0, 700.0])).apply(board))
        img.append(uv + 0.3 * rng.standard_normal(uv.shape))
    return Observations.from_arrays([_board()] * 6, img, (W, H))


SHIFTS = [(-150, -100, 0), (150, -100, 50), (0, 0, 100), (-150, 100, -50), (150, 120, 0), (0, -80, 200)]


@pytest.mark.parametrize("tilts, what", [
    ([45.0] * 6, "all boards parallel"),
    ([-30.0, 30.0, -30.0, 30.0, -30.0, 30.0], "two orientations about one axis"),
])
def test_critical_sets_are_still_refused_naming_what_the_bundle_leaves_free(tilts, what):
    """All boards parallel, or tilted about one axis to two orientations only, leave a direction of fx, fy, cx, cy
    free (with the test bypassed the parallel set gave fx 1274 +- 40 px for the true 1000)."""
    axis = (1, 0, 0) if what.startswith("all") else (0, 1, 0)
    with pytest.raises(CriticalMotionError, match="nor does the bundle adjustment determine the camera") as info:
        calibrate(_views(tilts, axis, 0.3, 1, SHIFTS), distortion="k1,k2")
    msg = str(info.value)
    assert "view000" in msg and "view005" in msg and "+-" in msg and "hint: add views" in msg
    assert "fix_aspect" not in msg  # (it recommended fix_aspect, on which such a set then rests unchecked: review 8)


def test_a_held_principal_point_is_not_refused_for_parallel_principal_lines():
    """The principal-line test refused parallel boards also where the user holds the principal point (``fix`` with
    ``start``, or a known camera held whole): nothing it tests was estimated. The bundle's own sigma decide now."""
    obs = _views([45.0] * 6, (1, 0, 0), 0.3, 1, SHIFTS)
    r = calibrate(obs, distortion="k1,k2", start={"cx": TRUE[2], "cy": TRUE[3]}, fix="cx,cy", fix_aspect=True)
    assert "principal_lines_parallel" in r.init
    confirm_equal(r.camera.params[2:4], TRUE[2:4], what="the held centre")
    # (fy/fx is held at 1 against the true 1.005: fx is pulled towards the mean of the two, by 0.25 %)
    assert abs(r.camera.params[0] - TRUE[:2].mean()) < 4 * r.std["fx"] + 0.003 * TRUE[0]
    # ... which neither sigma nor residuals show: the first warning says the result rests on the holds (review 8)
    assert r.init["principal_lines_parallel"]["rests_on"] == ["cx", "cy", "fy/fx"]
    assert r.warnings[0].startswith("critical motion sequence: the principal lines of views view000")
    assert "the result rests on the held cx, cy, fy/fx, which the views cannot check" in r.warnings[0]
    m = get_model("opencv5")
    p = m.default_params(*TRUE)
    p[m.index("k1")], p[m.index("k2")] = -0.1, 0.05
    known = calibrate(obs, distortion="k1,k2", initial_camera=Camera("opencv5", p, (W, H)), fix="fx,fy,cx,cy")
    confirm_equal(known.camera.params[:4], TRUE, what="the held camera")
    assert abs(known.camera.params[m.index("k1")] + 0.1) < 4 * known.std["k1"]


def test_auto_distortion_names_the_held_out_split_when_the_training_views_are_critical():
    """Nine views tilted +-30 degrees about the image y axis and one (the held-out img03) about x: all ten determine
    the camera, the nine do not. distortion='auto' listed 'failed (critical motion ...)' once per candidate under
    'no candidate could be calibrated' and a hint to check the target and the detections."""
    m = get_model("opencv5")
    p = m.default_params(*TRUE)
    p[m.index("k1")], p[m.index("k2")] = -0.1, 0.05
    board = _board()
    rng = np.random.default_rng(1)
    shifts = SHIFTS + [(50, 50, 0), (-50, -50, 0), (100, 0, 0), (0, 100, 0)]
    img = []
    for k, (rx, ry) in enumerate([(0, -30), (0, 30), (25, 0), (0, 30), (0, -30),
                                  (0, -30), (0, 30), (0, -30), (0, 30), (0, -30)]):
        R = R_from_rotvec([np.radians(rx), 0, 0]) @ R_from_rotvec([0, np.radians(ry), 0]) \
            @ R_from_rotvec([0, 0, np.radians(20.0 * k)])
        uv = m.project(p, Pose(R, np.array([0.0, 0.0, 700.0]) + shifts[k]).apply(board))
        img.append(uv + 0.3 * rng.standard_normal(uv.shape))
    obs = Observations.from_arrays([board] * 10, img, (W, H), names=[f"img{i + 1:02d}" for i in range(10)])
    r = calibrate(obs, distortion="k1,k2")
    assert abs(r.camera.params[0] - TRUE[0]) < 4 * r.std["fx"]
    with pytest.raises(CriticalMotionError) as info:
        calibrate(obs, distortion="auto")
    msg = str(info.value)
    assert "without the held-out ones (img03, img08)" in msg and msg.count("critical motion sequence") == 1
    assert "name the distortion terms" in msg and "check the target" not in msg


def test_one_tilted_view_among_fronto_parallel_ones():
    """Critical for a pinhole camera (singular, now said as the critical motion with the bundle's failure), but
    the radial distortion about the principal point locates it where the lens has some (sigma honest)."""
    tilts = [0.0, 0.0, 30.0, 0.0, 0.0, 0.0]
    exact = _views(tilts, (1, 0, 0), 0.0, 0, SHIFTS, model="pinhole")
    with pytest.raises(CriticalMotionError, match=r"only 1 view\(s\).*the bundle adjustment fails on them too"):
        calibrate(exact, distortion="none")
    for seed in (1, 2):
        r = calibrate(_views(tilts, (1, 0, 0), 0.3, seed, SHIFTS), distortion="k1,k2")
        z = (r.camera.params[:4] - TRUE) / np.array([r.std[n] for n in ("fx", "fy", "cx", "cy")])
        assert np.all(np.abs(z) < 4.0), z


@pytest.mark.parametrize("hold", ["fix_aspect", "centre", "fix_principal_point"])
def test_a_critical_set_solved_only_through_held_values_says_so_and_strict_refuses_it(hold):
    """Review 8: two orientations about one axis with fy/fx held (at 1, the truth 1.005) gave fx 2 % off at 25
    sigma, and with cx, cy held 14 px off fx 1638 +- 61 for 1000, with no word of the critical motion: the holds'
    own checks free them and see nothing where the freed problem is singular. The warning comes first, names the
    holds and the sigma without them; strict refuses; the same views with the holds freed are still refused."""
    shifts = [(s * 40, t * 30, u * 60) for s, t, u in [(0, 0, 0), (1, 0, 1), (-1, 1, -1), (1, -1, 0), (-1, -1, 1),
                                                       (0, 1, -1)]]
    model, dist = ("pinhole", "none") if hold == "fix_aspect" else ("opencv5", "k1,k2")
    obs = _views([30.0, -30.0] * 3, (0, 1, 0), 0.1, 0, shifts, model=model)
    opts = {"fix_aspect": {"fix_aspect": True},
            "centre": {"start": {"cx": 640.0, "cy": 480.0}, "fix": "cx,cy"},
            "fix_principal_point": {"fix_principal_point": True}}[hold]
    held = {"fix_aspect": "fy/fx", "centre": "cx, cy", "fix_principal_point": "cx, cy"}[hold]
    r = calibrate(obs, distortion=dist, **opts)
    assert r.warnings[0].startswith("critical motion sequence: the principal lines of views view000"), r.warnings
    assert f"without the held {held} these views do not determine" in r.warnings[0]
    assert "with them free: f" in r.warnings[0] or "with them free: c" in r.warnings[0]
    with pytest.raises(CriticalMotionError, match=f"strict: .*the result rests on the held {held}"):
        calibrate(obs, distortion=dist, strict=True, **opts)
    with pytest.raises(CriticalMotionError, match="nor does the bundle adjustment determine the camera"):
        calibrate(obs, distortion=dist)
