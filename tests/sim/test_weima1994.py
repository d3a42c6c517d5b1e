"""Wei & Ma 1994 experiments on the synthetic replica (docs/experiments/weima1994.md §1): the replica itself, and fast
versions of the paper's conclusions (the full runs are in benchmarks/weima1994_experiments.py)."""

from __future__ import annotations

import csv
import io
from dataclasses import replace

import numpy as np
import pytest

from planecal._errors import OutputExistsError
from planecal.geometry.rotation import Rx, Ry, Rz
from planecal.observations import Observations
from planecal.sim.experiments.weima1994 import (
    EXPERIMENTS,
    PLANES_CM,
    PUBLISHED,
    TABLE2_CLASSIC,
    VARIANTS,
    ErrorRow,
    ReplicaConfig,
    calibrate_method,
    conclusions_3d,
    even_subsample,
    format_table,
    replica_correct,
    replica_project,
    run_3d,
    run_pairs,
    run_points,
    run_projection,
    simulate_replica,
    to_csv,
)
from planecal.solvers.classic import classic
from planecal.solvers.measure import measure

from conftest import confirm_equal

FAST = (36, 48, 58, 71)  # a subset of the planes for the quick versions


def _grid_pixels():
    u, v = np.meshgrid(np.linspace(0, 511, 23), np.linspace(0, 511, 19))
    return np.column_stack([u.ravel(), v.ravel()])


# ----------------------------------------------------------------------------- the replica
def test_table2_cameras():
    left = TABLE2_CLASSIC["left"]
    R = Rz(np.radians(-0.28)) @ Ry(np.radians(9.79)) @ Rx(np.radians(-1.13))
    confirm_equal(left.cam_from_world.R, R, atol=1e-15, what="R = Rz(yaw) Ry(pitch) Rx(roll)")
    confirm_equal(left.cam_from_world.t, [-277.2, -100.8, 70.6], atol=0, what="T")
    confirm_equal(left.k, 1.536, atol=5e-4, what="k = fy/fx (Table II column k)")
    confirm_equal(TABLE2_CLASSIC["right"].k, 1.537, atol=5e-4, what="right k")
    # the cameras look along +Z at the planes; the left centre is ~200 mm left of the right one
    cl, cr = left.cam_from_world.centre, TABLE2_CLASSIC["right"].cam_from_world.centre
    assert cl[2] < 0 and cr[2] < 0
    confirm_equal(np.linalg.norm(cl - cr), 200.0, atol=15.0, what="baseline (paper: about 200 mm)")


def test_radial_replica_is_the_registered_model():
    """Without decentering the replica projects with the radial_correction model (docs/conventions.md §5.4)."""
    cfg = VARIANTS["radial"]
    X = np.column_stack([np.random.default_rng(1).uniform(-200, 600, (200, 2)), np.full(200, 500.0)])
    for cam in cfg.cameras:
        uv = replica_project(cam, cfg, X)
        confirm_equal(uv, cam.camera().project(cam.cam_from_world.apply(X)), atol=0, what="radial model")
        Xc = cam.cam_from_world.apply(X)
        ideal = np.column_stack([cam.fx * Xc[:, 0] / Xc[:, 2] + cam.u0, cam.fy * Xc[:, 1] / Xc[:, 2] + cam.v0])
        confirm_equal(replica_correct(uv, cam, cfg), ideal, atol=1e-9, what="correction of the projection")


def test_decentering_matches_the_ccd_model():
    """The frame-buffer form equals docs/conventions.md §5.2 evaluated in CCD mm (d_y = 16 mm / f_y, d_x = k d_y)."""
    cfg = ReplicaConfig(p1=3e-4, p2=-2e-4)
    m = _grid_pixels()
    for cam in cfg.cameras:
        dy = 16.0 / cam.fy
        dx = cam.k * dy
        k1 = cam.k1p / dy**2
        x, y = (m[:, 0] - cam.u0) * dx, (m[:, 1] - cam.v0) * dy
        r2 = x * x + y * y
        ddx = k1 * x * r2 + cfg.p1 * (3 * x * x + y * y) + 2 * cfg.p2 * x * y
        ddy = k1 * y * r2 + 2 * cfg.p1 * x * y + cfg.p2 * (x * x + 3 * y * y)
        ref = np.column_stack([(x + ddx) / dx + cam.u0, (y + ddy) / dy + cam.v0])
        confirm_equal(replica_correct(m, cam, cfg), ref, atol=1e-10, what=f"{cam.name}: correction in px vs mm")
        # the projection inverts it (Newton to machine precision)
        X = np.column_stack([np.random.default_rng(2).uniform(-200, 600, (300, 2)), np.full(300, 420.0)])
        uv = replica_project(cam, cfg, X)
        Xc = cam.cam_from_world.apply(X)
        ideal = np.column_stack([cam.fx * Xc[:, 0] / Xc[:, 2] + cam.u0, cam.fy * Xc[:, 1] / Xc[:, 2] + cam.v0])
        confirm_equal(replica_correct(uv, cam, cfg), ideal, atol=1e-9, what="projection inverts the correction")
    # the default decentering reaches 0.65 px in the frame buffer; the suggested 1e-5 ten times less
    cam = cfg.cameras[0]
    for p, expect in ((1e-4, 0.648), (1e-5, 0.0648)):
        a = replica_correct(m, cam, ReplicaConfig(p1=p, p2=p)) - replica_correct(m, cam, VARIANTS["radial"])
        confirm_equal(np.abs(a).max(), expect, rtol=2e-3, what=f"max decentering, p = {p}")


def test_simulate_replica_planes_and_points():
    cfg = ReplicaConfig(z_sigma_mm=0.1)
    rep = simulate_replica(cfg, np.random.default_rng(5))
    assert rep.plane_names == [f"Dis{z}" for z in PLANES_CM]
    assert len(cfg.board()) == 41 * 31
    for _c, obs in rep.observations.items():
        assert isinstance(obs, Observations) and obs.image_size == (512, 512) and obs.has_known_planes
        counts = [len(v) for v in obs.views]
        assert counts == sorted(counts), "more points are imaged on the farther planes"
        assert 60 < counts[0] < 90 and 260 < counts[-1] < 300, counts
        for v in obs.views:
            assert np.all((v.image_points > -0.5) & (v.image_points < 511.5))
            confirm_equal(v.world_from_board.R, np.eye(3), atol=0, what="planes parallel to the board")
    dz = [rep.recorded_world_from_board[n].t[2] - rep.true_world_from_board[n].t[2] for n in rep.plane_names]
    assert 0 < np.std(dz) < 0.3 and np.all(np.abs(dz) < 0.5)
    v = rep.view("left", "Dis56")
    confirm_equal(v.world_from_board.t, rep.recorded_world_from_board["Dis56"].t, atol=0, what="recorded Z")
    # the noise-free set of points does not depend on the noise
    rep0 = simulate_replica(ReplicaConfig(sigma_px=0.0))
    assert all(np.array_equal(a.ids, b.ids) for a, b in zip(rep0.observations["left"].views,
                                                            rep.observations["left"].views))


def test_even_subsample():
    """Farthest-point sampling: starts at a corner, then the opposite one; the points left out are
    never farther from the chosen ones than the chosen ones are from each other (so they are even)."""
    g = ReplicaConfig().board()[:, :2]
    idx = even_subsample(g, 2)
    confirm_equal(g[idx], [[600.0, 400.0], [-200.0, -200.0]], atol=0, what="two opposite corners")
    for n in (4, 10, 30):
        idx = even_subsample(g, n)
        assert len(set(idx.tolist())) == n
        P = g[idx]
        D = np.linalg.norm(P[:, None] - P[None], axis=2)
        np.fill_diagonal(D, np.inf)
        cover = np.linalg.norm(g[:, None] - P[None], axis=2).min(1).max()
        assert cover <= D.min() + 1e-9, n
        # within FPS's factor 2 of a regular sub-grid's covering radius, ~0.71 sqrt(area / n)
        assert cover < 2 * 0.71 * np.sqrt(800 * 600 / n), n
    confirm_equal(even_subsample(g, 30), even_subsample(g, 30), atol=0, what="deterministic")
    assert len(even_subsample(g, 10**6)) == len(g)


def test_noise_free_exactness():
    """3rd-order two-plane cameras are exact for the replica's cubic correction model (docs/methods/twoplane.md §1);
    Classic recovers the radial replica's cameras."""
    cfg = ReplicaConfig(sigma_px=0.0, planes_cm=FAST)
    rep = simulate_replica(cfg)
    cams = {c: calibrate_method("TP3pers", obs, margin=60) for c, obs in rep.observations.items()}
    for n in ("Dis48", "Dis58"):
        ids = rep.common_ids(n)
        m = measure([cams["left"], cams["right"]], [rep.pixels(c, n, ids) for c in ("left", "right")])
        assert m.valid.all()
        confirm_equal(m.points, rep.recorded_points(n, ids), atol=1e-7, what=f"TP3pers 3-D points on {n}")
    rad = simulate_replica(ReplicaConfig(p1=0.0, p2=0.0, sigma_px=0.0, planes_cm=(36, 71)))
    for cam in cfg.cameras:
        r = classic(rad.observations[cam.name])
        confirm_equal(r.camera.params, [cam.fx, cam.fy, cam.u0, cam.v0, 0.0, cam.k1p], rtol=1e-8,
                      what=f"Classic on the noise-free radial replica, {cam.name}")
        confirm_equal(r.cam_from_world.t, cam.T, atol=1e-6, what="T")


# ----------------------------------------------------------------------------- the paper's conclusions (fast)
@pytest.fixture(scope="module")
def rows3d():
    return run_3d(2, 11, config=ReplicaConfig(planes_cm=FAST))


def _avg(rows, method, value):
    return float(np.mean([getattr(r, value) for r in rows if r.method == method]))


def test_3d_tp2_beats_tp1_and_tp2pers_beats_classic_and_tsai(rows3d):
    """Dis36 + Dis71, decentered replica: the paper's E1a, E2 and Fig. 5 conclusions."""
    assert {r.method for r in rows3d} == {"TP1", "TP2", "TP2pers", "Classic", "Tsai", "Mmatrix", "CMmatrix"}
    assert all(r.trials == 2 and r.failures == 0 and r.invalid == 0 for r in rows3d)
    assert _avg(rows3d, "TP2", "mean_mm") < 0.2 * _avg(rows3d, "TP1", "mean_mm")
    for other in ("Classic", "Tsai"):
        assert _avg(rows3d, "TP2pers", "max_mm") < _avg(rows3d, other, "max_mm"), other
        assert _avg(rows3d, "TP2pers", "std_mm") < _avg(rows3d, other, "std_mm"), other
    assert _avg(rows3d, "Classic", "max_mm") < _avg(rows3d, "Tsai", "max_mm")
    assert _avg(rows3d, "CMmatrix", "max_mm") < 0.2 * _avg(rows3d, "Mmatrix", "max_mm")
    cons = {c.label: c for c in conclusions_3d(rows3d)}
    assert cons["TP2pers beats Classic in maximum 3-D error"].agrees is True
    assert cons["TP2pers beats Tsai in maximum 3-D error"].agrees is True
    assert cons["TP2 beats TP1 (E1a)"].agrees is True
    assert cons["the errors lie mainly in depth"].agrees is True
    for r in rows3d:  # |dZ| and |(dX, dY)| are the parts of the 3-D error
        assert r.depth_mean_mm <= r.mean_mm + 1e-12 and r.lateral_mean_mm <= r.mean_mm + 1e-12
        assert r.depth_mean_mm + r.lateral_mean_mm >= r.mean_mm - 1e-12
    # every test plane lies between Dis36 and Dis71: no "far" plane, no verdict on E1b
    assert cons["perspectivity helps far from the calibration planes (E1b)"].agrees is None


def test_3d_radial_replica_classic_is_exact_model():
    """Without decentering the data follow the Classic model exactly: TP2pers loses its advantage."""
    rows = run_3d(1, 11, methods=("TP2pers", "Classic"), config=replace(VARIANTS["radial"], planes_cm=FAST))
    a, b = _avg(rows, "TP2pers", "max_mm"), _avg(rows, "Classic", "max_mm")
    assert a > 0.97 * b, (a, b)


def test_perspectivity_helps_far_from_close_calibration_planes():
    """E1b: calibration planes Dis44 + Dis52; the planes at 36 and 71 cm lie outside them."""
    rows = run_pairs(2, 3, pairs=[(44, 52)], methods=("TP2", "TP2pers"),
                     config=ReplicaConfig(planes_cm=(36, 44, 52, 71)))
    t = {(r.plane_z_cm, r.method): r for r in rows}
    for z in (36.0, 71.0):
        assert t[(z, "TP2pers")].mean_mm < 0.93 * t[(z, "TP2")].mean_mm, z
    for z in (44.0, 52.0):  # on the calibration planes the constraint changes little
        confirm_equal(t[(z, "TP2pers")].mean_mm, t[(z, "TP2")].mean_mm, rtol=0.1, what=f"Z = {z}")


def test_points_minimum_numbers():
    rows = run_points(1, 2, counts=(6, 9, 10, 18, 0), config=ReplicaConfig(planes_cm=(36, 56, 71)))
    t = {(r.n_points, r.method): r for r in rows}
    full = max(r.n_points for r in rows)
    assert full > 300
    # the minimum numbers of the paper: TP2pers 10, Classic 6, Tsai 9
    assert t[(9, "TP2pers")].failures == 1 and "too few" in t[(9, "TP2pers")].messages[0]
    assert t[(10, "TP2pers")].failures == 0
    assert t[(6, "Tsai")].failures == 1 and t[(9, "Tsai")].failures == 0
    assert t[(6, "Classic")].failures == 0
    for m in ("TP2pers", "Classic", "Tsai"):
        assert t[(full, m)].mean_mm < t[(18, m)].mean_mm * 1.05
        assert t[(full, m)].mean_mm < 0.3
    assert PUBLISHED["min_points"] == {"TP2pers": 10, "Classic": 6, "Tsai": 9}
    assert "failed at 6, 9 points" in format_table(rows)


def test_projection_errors():
    rows = run_projection(1, 5, methods=("TP2", "TP2pers", "Classic", "Tsai", "Mmatrix"),
                          config=ReplicaConfig(planes_cm=FAST))
    assert all(r.invalid == 0 and r.failures == 0 for r in rows)
    tp2pers = _avg(rows, "TP2pers", "max_px")
    assert tp2pers < _avg(rows, "Classic", "max_px") < _avg(rows, "Tsai", "max_px")
    assert _avg(rows, "Mmatrix", "max_px") > 3.0  # 10 px of distortion uncorrected
    # 0.05 px noise: TP2pers generates the image points to about the noise (mean |e| ~ 1.25 sigma)
    confirm_equal(_avg(rows, "TP2pers", "mean_px"), 1.2533 * 0.05, rtol=0.15, what="mean projection error")
    assert "0.76 px" in format_table(rows) and "TP2pers beats Classic in maximum projection error" in format_table(rows)


# ----------------------------------------------------------------------------- output
def test_csv_and_table(rows3d, tmp_path):
    p = tmp_path / "e.csv"
    text = to_csv(rows3d, p)
    assert p.read_text() == text
    rd = list(csv.reader(io.StringIO(text)))
    assert rd[0] == ["plane_z_cm", "method", "mean_mm", "std_mm", "max_mm"]
    assert len(rd) == 1 + len(FAST) * 7
    r = rows3d[5]
    got = next(x for x in rd[1:] if float(x[0]) == r.plane_z_cm and x[1] == r.method)
    confirm_equal([float(v) for v in got[2:]], [r.mean_mm, r.std_mm, r.max_mm], rtol=1e-5, what="CSV values")
    with pytest.raises(OutputExistsError):
        to_csv(rows3d, p)
    to_csv(rows3d[:3], p, force=True)
    assert len(p.read_text().splitlines()) == 4
    table = format_table(rows3d)
    for s in ("0.59 mm", "0.67 mm", "3.29 mm", "decentering", "agrees", "max_mm (mm)"):
        assert s in table, s
    failed = [ErrorRow(36.0, "Tsai", np.nan, np.nan, np.nan, failures=2, messages=["InputError: boom"])]
    assert "mean_mm" in to_csv(failed) and ",Tsai,,," in to_csv(failed)
    assert "fail" in format_table(failed) and "boom" in format_table(failed)


def test_registered_experiments():
    need = {"weima1994-3d", "weima1994-points", "weima1994-projection"}
    assert need <= set(EXPERIMENTS)
    for e in EXPERIMENTS.values():
        assert callable(e.run) and callable(e.format_table) and callable(e.to_csv)
    e = EXPERIMENTS["weima1994-explicit"]
    rows = e.run(trials=1, seed=1)
    assert {r.method for r in rows} == {"Mmatrix", "CMmatrix", "Classic"} and rows[0].calibration == ("Dis62", "Dis71")
    assert "C'M vs M" in e.format_table(rows)


def test_unknown_methods_and_planes_are_refused_before_any_trial():
    """A typo ran every trial and returned rows of NaN with failures = trials (the message only in `messages`)."""
    from planecal._errors import InputError

    cases = [
        (lambda: run_3d(1000, methods=("TPx",)), "unknown method(s) 'TPx'; use TP1, TP2, TP2pers"),
        (lambda: run_3d(1000, calibration=("Dis37", "Dis71")), "calibration: no plane 'Dis37' in the replica"),
        (lambda: run_3d(1000, calibration=("Dis36", "Dis36")), "two different planes"),
        (lambda: run_projection(1000, correction_planes=("Dis57",)), "correction_planes: no plane 'Dis57'"),
        (lambda: run_pairs(1000, pairs=((36, 37),)), "pairs: no plane 'Dis37'"),
        (lambda: run_points(1000, test_plane="Dis57"), "test_plane: no plane 'Dis57'"),
        (lambda: run_points(1000, counts=(10, -1)), "counts must be whole numbers >= 0"),
    ]
    for call, message in cases:  # 1000 trials: would take minutes if any trial ran
        with pytest.raises(InputError) as e:
            call()
        assert message in e.value.message
    with pytest.raises(InputError) as e:
        run_3d(1000, calibration=("Dis37", "Dis71"))
    assert "Dis36, Dis40" in e.value.hint
