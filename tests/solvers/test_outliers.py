"""The lower bound of reject_outliers (planecal.solvers.outliers, planecal.solvers.options.MIN_REJECT_OUTLIERS)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.stats import norm

from planecal import InputError, calibrate
from planecal.models.camera import Camera
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers.options import MIN_REJECT_OUTLIERS, check_common_options, check_reject_outliers
from planecal.solvers.outliers import MAX_ROUNDS

from conftest import confirm_equal


def _clean(seed: int):
    """12 views of a 10 x 7 board, 0.3 px Gaussian noise, no outlier."""
    rng = np.random.default_rng(seed)
    cam = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    B = planar_grid(10, 7, 30.0)
    poses = random_views(rng, 12, cam, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0)
    return synthesize(cam, poses, B, 0.3, rng)


def _shares(k: float) -> tuple[float, float]:
    """Share of sound Gaussian points with a coordinate beyond k sigma (the first round), and the
    share removed where repeated trimming with sigma re-estimated ends (the MIN_REJECT_OUTLIERS note)."""
    def point(c):
        return 1.0 - (1.0 - 2.0 * norm.sf(c)) ** 2

    def sigma_trunc(c):  # standard deviation of the standard normal truncated at +-c
        return np.sqrt(1.0 - 2.0 * c * norm.pdf(c) / (2.0 * norm.cdf(c) - 1.0))

    c = brentq(lambda c: c - k * sigma_trunc(c), 1e-3, k)
    return point(k), point(c)


def test_the_shares_behind_the_bound_are_those_documented():
    # (first round, end point) of the table in MIN_REJECT_OUTLIERS' note, to its printed digits
    for k, first, end in ((4.0, 1.3e-4, 1.3e-4), (3.0, 5.4e-3, 6.3e-3), (2.5, 2.5e-2, 3.8e-2), (2.0, 8.9e-2, 0.27)):
        got = _shares(k)
        confirm_equal(got, (first, end), rtol=0.03, what=f"shares at K = {k}")
    # below sqrt(3) the trimming has no end point: c = K sigma_c has no root c > 0
    c = np.linspace(1e-3, 1.7, 500)
    s = np.sqrt(1.0 - 2.0 * c * norm.pdf(c) / (2.0 * norm.cdf(c) - 1.0))
    assert np.all(1.7 * s < c)


@pytest.mark.parametrize("k", [1e-9, 0.5, 1.0, 2.0, 2.4999])
def test_a_k_below_the_bound_is_refused_naming_the_argument_and_the_bound(k):
    with pytest.raises(InputError) as e:
        calibrate(_clean(0), reject_outliers=k)
    msg = e.value.message
    assert msg.startswith(f"reject_outliers must be at least {MIN_REJECT_OUTLIERS:g} (K, in units of sigma0)")
    assert "\n" not in msg and "e.g. 4" in e.value.hint
    # the command line's validator (check_common_options with the flag names) says the same in flag terms
    with pytest.raises(InputError) as e2:
        check_common_options(reject_outliers=k, names={"reject_outliers": "--reject-outliers"})
    assert e2.value.message == "--reject-outliers" + msg[len("reject_outliers"):]


def test_the_bound_itself_and_above_are_taken():
    assert check_reject_outliers(MIN_REJECT_OUTLIERS) == 2.5
    assert check_reject_outliers(np.float32(3)) == 3.0
    assert check_reject_outliers(None) is None


def test_on_clean_data_the_bound_stops_trimming_and_below_it_goes_on_to_the_round_limit():
    """Why 2.5 and not lower: on sound data K = 2 removes points until MAX_ROUNDS (like 1e-9 did),
    K = 2.5 ends by itself within the expected share (3.8 %), K = 4 removes next to nothing."""
    for seed in (0, 1):
        obs = _clean(seed)
        n = obs.n_points
        at = {}
        for k in (2.5, 4.0):
            r = calibrate(obs, reject_outliers=k)
            at[k] = (r.options["reject_outliers"], len(r.removed_points) / n)
        assert at[2.5][0]["converged"] and at[2.5][1] < 0.06, at
        assert at[4.0][0]["converged"] and at[4.0][1] < 0.005, at
        # K = 2 (refused now) with the check bypassed: the loop alone
        from planecal.solvers.outliers import reject_outliers

        r2 = reject_outliers(lambda o: calibrate(o), obs, 2.0)
        assert r2.options["reject_outliers"]["rounds"] == MAX_ROUNDS and not r2.options["reject_outliers"]["converged"]
        assert len(r2.removed_points) / n > 0.08


def test_noise_free_data_loses_no_point():
    """sigma0 of noise-free data is round-off (~1e-13 px): K sigma0 flagged sound points round after round
    until MAX_ROUNDS (20 of them, a new user's probe); the threshold is K times at least SIGMA0_FLOOR_PX."""
    from planecal.solvers.options import SIGMA0_FLOOR_PX

    rng = np.random.default_rng(5)
    cam = Camera("opencv5", np.array([1000.0, 1001.0, 645.0, 478.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    B = planar_grid(9, 6, 30.0)
    obs = synthesize(cam, random_views(rng, 12, cam, B, distance=(500, 800), tilt_deg=(20, 45), min_visible=1.0),
                     B, 0.0, rng)
    r = calibrate(obs, reject_outliers=2.5)
    assert r.sigma0 < 1e-3 * SIGMA0_FLOOR_PX
    assert r.removed_points == [] and r.outliers == [] and r.options["reject_outliers"]["rounds"] == 0
    assert not [w for w in r.warnings if "outlier" in w]


def _rig_with_outliers(seed: int):
    """A 3-camera rig (opencv5, 8 frames of a 9 x 6 board), 0.2 px noise, 2 % of the points 15 px off;
    returns the observations and the set of displaced points (camera, frame, id)."""
    from planecal.sim.rig_scene import displaced_points, random_rig_scene
    from planecal.sim.rig_scene import synthesize as rig_synthesize

    scene = random_rig_scene(3, 8, np.random.default_rng(seed), skew=False, model="opencv5")
    obs = rig_synthesize(scene, 0.2, np.random.default_rng(seed + 1), outliers=0.02, outlier_px=15.0)
    return obs, displaced_points(scene, obs)


@pytest.mark.parametrize("seed", [3, 11])
def test_a_rig_loses_exactly_its_displaced_points(seed):
    """reject_outliers on a rig: each camera's views are tested as a single camera's (one point per view
    and round, against the rig's sigma0); every displaced point goes and no sound one, and the result is
    the calibration of the observations without them, to the optimiser's stop."""
    import json

    from planecal.solvers.outliers import remove_points
    from planecal.solvers.rig import RigResult, calibrate_rig

    obs, off = _rig_with_outliers(seed)
    assert len(off) >= 15
    r = calibrate_rig(obs, reject_outliers=4.0)
    got = {(c, f, i) for c, f, i, _, _ in r.removed_points}
    # every displaced point, and at most one sound one (0.013 % of ~1300 points beyond 4 sigma per round)
    assert off <= got and len(got - off) <= 1, (sorted(got - off), sorted(off - got))
    assert r.options["reject_outliers"]["converged"] and 1 <= r.options["reject_outliers"]["rounds"] < MAX_ROUNDS
    assert sum(len(v) for o in r.observations.cameras.values() for v in o.views) == \
        sum(len(v) for o in obs.cameras.values() for v in o.views) - len(got)
    clean = type(obs)({n: remove_points(o, {v.name: np.isin(np.arange(len(v)), [i for c, f, i in got
                                                                                 if c == n and f == v.name])
                                            for v in o.views}) for n, o in obs.cameras.items()})
    ref = calibrate_rig(clean)
    for n in ref.cameras:
        s = np.array([ref.cameras[n].std[p] for p in ref.cameras[n].camera.param_names])
        confirm_equal(r.cameras[n].camera.params, ref.cameras[n].camera.params, atol=1e-3 * s + 1e-12, what=n)
    assert r.rms < 0.5 < calibrate_rig(obs).rms
    back = RigResult.from_dict(json.loads(json.dumps(r.to_dict())))
    assert back.removed_points == r.removed_points


def test_a_rig_refuses_outlier_rejection_without_a_refinement():
    from planecal.solvers.rig import calibrate_rig

    obs, _ = _rig_with_outliers(3)
    with pytest.raises(InputError, match=r"reject_outliers needs the joint refinement, but refine=False"):
        calibrate_rig(obs, refine=False, reject_outliers=4.0)
    with pytest.raises(InputError, match="reject_outliers must be at least 2.5"):
        calibrate_rig(obs, reject_outliers=2.0)


def test_removed_points_of_views_without_ids_are_named_by_their_first_index():
    """A view without ids names a point by its index; after a round removed points the indices of the
    rest shift, so the rows of later rounds named the wrong points: they are the indices as given."""
    from dataclasses import replace

    from planecal import Observations

    given = _clean(2)
    obs = Observations(given.image_size, [replace(v, ids=None) for v in given.views], units=given.units)
    rng = np.random.default_rng(9)
    off = set()
    for v in obs.views[:6]:  # three displaced points in each of six views: removed over three rounds
        for i in rng.choice(len(v), 3, replace=False):
            v.image_points[i] += 12.0 * np.array([np.cos(i), np.sin(i)])
            off.add((v.name, int(i)))
    r = calibrate(obs, reject_outliers=4.0)
    assert {(n, i) for n, i, _, _ in r.removed_points} == off
    assert r.options["reject_outliers"]["rounds"] >= 3


def test_the_outlier_report_is_per_coordinate_as_it_says():
    """``outliers``: exactly the points with a residual coordinate above 3 sigma0 (the rule of the
    rejection), the third cell the length of the residual vector; the summary words it so."""
    from planecal.report.summary import format_calibration

    obs = _clean(3)
    rng = np.random.default_rng(4)
    for v in obs.views[:4]:
        v.image_points[rng.choice(len(v), 2, replace=False)] += rng.normal(0.0, 2.0, (2, 2))
    r = calibrate(obs)
    thr = 3.0 * r.sigma0
    want = {(n, int(v.ids[k]), float(np.hypot(*res[k]))) for n, res, v in zip(r.view_names, r.residuals, obs.views)
            for k in np.flatnonzero(np.abs(res).max(1) > thr)}
    assert {(n, i, round(x, 9)) for n, i, x in r.outliers} == {(n, i, round(x, 9)) for n, i, x in want}
    # the rule is not the length of the vector: some points are longer than 3 sigma0 and not listed
    euclid = sum(int(np.sum(np.hypot(*res.T) > thr)) for res in r.residuals)
    assert len(r.outliers) < euclid
    assert f"{len(r.outliers)} point(s) with a residual coordinate above 3 sigma0" in format_calibration(r)


def test_outliers_and_removed_points_name_a_point_the_same_way():
    """After rejection a view without ids named its kept outliers by their index in the shortened view,
    so one point could be listed as removed and as kept (`data3` 226 of Zhang's set): both lists name a
    point by its index as given (by its id where the view has ids), and no point is in both."""
    from dataclasses import replace

    from planecal import Observations

    given = _clean(5)
    for with_ids in (False, True):
        # ids unlike the positions (reversed), or none
        views = [replace(v, ids=(1000 - np.arange(len(v))) if with_ids else None,
                         image_points=v.image_points.copy()) for v in given.views]
        obs = Observations(given.image_size, views)
        for v in obs.views[:4]:
            v.image_points[2] += [9.0, -7.0]  # removed at K = 4
            v.image_points[30] += [1.15, 0.0]  # about 3.8 sigma0: kept at K = 4, reported above 3
        r = calibrate(obs, reject_outliers=4.0)
        removed = {(n, i) for n, i, _, _ in r.removed_points}
        kept = {(n, i) for n, i, _ in r.outliers}
        first = 1000 - 2 if with_ids else 2
        assert {(v.name, first) for v in obs.views[:4]} <= removed
        assert not removed & kept
        # every row names the point of the input it is about: its residual is that point's
        assert any((v.name, 1000 - 30 if with_ids else 30) in kept for v in obs.views[:4])
        by_name = {v.name: v for v in obs.views}
        for name, i, res in r.outliers:
            g = by_name[name]
            at = int(np.flatnonzero(g.ids == i)[0]) if with_ids else i
            k = r.view_names.index(name)
            pos = np.flatnonzero(np.all(r.observations.views[k].image_points == g.image_points[at], axis=1))
            assert len(pos) == 1
            confirm_equal(np.hypot(*r.residuals[k][pos[0]]), res, rtol=1e-12, what=f"residual of {name} {i}")


def test_removing_outliers_keeps_the_skipped_images_and_their_reasons(rng):
    """remove_points rebuilt the observations without ``skipped_reasons`` (the report then said "no
    reason recorded" for images the detector had not found a board in)."""
    import dataclasses

    cam = Camera("opencv5", np.array([900.0, 900.0, 640.0, 480.0, 0, -0.2, 0.05, 0, 0, 0]), (1280, 960))
    B = planar_grid(9, 6, 30.0)
    obs = synthesize(cam, random_views(rng, 10, cam, B, distance=(500, 900), tilt_deg=(10, 40)), B, 0.3, rng)
    v = obs.views[0]
    img = v.image_points.copy()
    img[3] += 20.0  # one gross outlier
    obs = dataclasses.replace(obs, views=[dataclasses.replace(v, image_points=img)] + obs.views[1:],
                              skipped=["blurred.jpg"], skipped_reasons={"blurred.jpg": "chessboard not found"})
    r = calibrate(obs, reject_outliers=3.0)
    assert r.removed_points and r.observations.skipped == ["blurred.jpg"]
    assert r.observations.skipped_reasons == {"blurred.jpg": "chessboard not found"}


def test_a_rigs_outliers_name_points_by_id_as_its_removed_points_do():
    """The rig's outliers named a point by its index in the padded view the bundle solved (were: index
    7 of a partial ChArUco view whose point 7 has id 23); now by id, by its own rule: the points with a
    residual coordinate above 3 sigma0 of the rig."""
    from planecal import calibrate_rig
    from planecal.observations import Observations, View
    from planecal.sim.rig_scene import random_rig_scene

    sc = random_rig_scene(2, 8, np.random.default_rng(5), model="opencv5", skew=False)
    rng = np.random.default_rng(6)
    per = {}
    for c, name in enumerate(sc.names):
        views = []
        for j, f in enumerate(sc.frame_names):
            keep = np.sort(rng.choice(len(sc.board), 40, replace=False))  # a partial view: ids not positions
            uv = sc.project(c, j)[keep] + rng.normal(0.0, 0.2, (40, 2))
            views.append(View(f, sc.board[keep], uv, ids=keep + 100))
        per[name] = Observations(sc.cameras[c].image_size, views)
    per[sc.names[1]].views[2].image_points[5] += [4.0, -3.0]
    r = calibrate_rig(per, distortion="k1,k2")
    thr = 3.0 * r.sigma0
    want = set()
    for n, cam in r.cameras.items():
        for m, res in zip(cam.view_names, cam.residuals):
            v = next(v for v in per[n].views if v.name == m)
            want |= {(n, m, int(v.ids[k])) for k in np.flatnonzero(np.abs(res).max(1) > thr)}
    assert {(n, f, i) for n, f, i, _ in r.outliers} == want
    assert (sc.names[1], sc.frame_names[2], int(per[sc.names[1]].views[2].ids[5])) in want
    out = calibrate_rig(per, distortion="k1,k2", reject_outliers=4)
    assert all(i >= 100 for _, _, i, _ in out.outliers)
    assert (sc.names[1], sc.frame_names[2], int(per[sc.names[1]].views[2].ids[5])) in {
        (n, f, i) for n, f, i, _, _ in out.removed_points}


def test_a_view_left_too_few_points_to_calibrate_goes_whole_with_all_its_points_listed():
    """f5-api #10: a view of 7 points, 3 of them 30 px off, lost one point per round until 5 were left; the
    next solve then left the view out ("5 points, at least 6 needed"), and removed_points listed 2 of its
    points: the third gross error and the others went without a word. A view goes whole below
    MIN_VIEW_POINTS (6), the fewest a view is calibrated from (it said 4), every point of it listed."""
    from planecal import Observations
    from planecal.solvers.single import MIN_VIEW_POINTS

    assert MIN_VIEW_POINTS == 6
    cam = Camera("opencv5", np.array([800.0, 800.0, 640, 480, 0, -0.3, 0.1, 0, 0, 0]), (1280, 960))
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(1)
    obs = synthesize(cam, random_views(rng, 10, cam, board, distance=(500, 700)), board, 0.3, rng)
    k = [0, 1, 2, 9, 10, 11, 18]  # (not on one board line)
    off = np.zeros((7, 2))
    off[[0, 1, 2]] = [[30, 0], [0, 30], [-30, 0]]
    objs = [v.object_points for v in obs.views] + [obs.views[0].object_points[k]]
    imgs = [v.image_points for v in obs.views] + [obs.views[0].image_points[k] + off]
    res = calibrate(Observations.from_arrays(objs, imgs, obs.image_size), reject_outliers=4)
    gone = [p for p in res.removed_points if p[0] == "view010"]
    assert sorted(p[1] for p in gone) == list(range(7)), res.removed_points
    assert "view010" not in res.view_names and "view010" not in res.observations.skipped_reasons
    assert not [p for p in res.removed_points if p[0] != "view010"]
