"""Ueshiba & Tomita 2003 experiments (docs/experiments/ueshiba2003.md), fast versions.

The full runs (100 trials per level) are in benchmarks/bench_rig.py and docs/experiments/
ueshiba2003.md. Statistical tolerances: with N trials, the RMS of an efficient estimator divided
by its CRLB has a relative sampling error of about 1/sqrt(2N) per quantity.
"""

from __future__ import annotations

import numpy as np
import pytest

from planecal import OutputExistsError
from planecal.sim.experiments.ueshiba2003 import (
    E1_QUANTITIES,
    E2_QUANTITIES,
    EXPERIMENTS,
    fig5,
    fig7,
    fig8,
    format_table,
    run_sweep,
    to_csv,
)
from planecal.sim.rig_scene import rig_crlb, synthesize, ueshiba_scene

N_FAST = 40


@pytest.fixture(scope="module")
def noise_rows():
    return run_sweep("sigma_px", (1.0,), trials=N_FAST, seed=11, methods=("L", "NL", "SMZ"))


def test_e1_e2_proposed_methods_beat_smz(noise_rows):
    """Full run (docs/experiments/ueshiba2003.md, 100 trials, 6 levels): SMZ/NL = 1.56-1.98 (k),
    1.09-1.30 (u0), 1.45-1.77 (v0), 5.7-9.3 (positions), 1.9-2.6 (orientations); SMZ/L = 1.24-1.57
    (k), 3.1-4.6 (positions), 1.75-2.26 (orientations), 0.96-1.12 (u0: a tie, not asserted)."""
    r = noise_rows[0]
    assert r.failures == {"L": 0, "NL": 0, "SMZ": 0}
    mae = r.mae
    for q in ("pos2", "pos3", "rot2", "rot3"):
        assert mae["SMZ"][q] > (3.0 if q.startswith("pos") else 1.6) * mae["NL"][q], q  # full: 5.7-9.3, 1.9-2.6
        assert mae["SMZ"][q] > (2.0 if q.startswith("pos") else 1.4) * mae["L"][q], q  # full: 3.1-4.6, 1.75-2.3
    assert mae["SMZ"]["k"] > 1.2 * mae["NL"]["k"]  # full run: 1.56-1.98
    assert mae["SMZ"]["k"] > 1.1 * mae["L"]["k"]  # full run: 1.24-1.57
    assert mae["SMZ"]["v0"] > 1.15 * mae["NL"]["v0"]  # full run: 1.45-1.77
    assert mae["NL"]["u0"] < 1.05 * mae["SMZ"]["u0"]  # full run: NL 0.77-0.92 of SMZ


def test_nl_proposed_is_efficient(noise_rows):
    """NL within 15 % of the CRLB: each quantity within 15 % plus 2.5 sampling sigmas, the pooled
    ratio within 15 % (full runs: 0.85 - 1.14 per quantity)."""
    r = noise_rows[0]
    tol = 2.5 / np.sqrt(2 * N_FAST)
    ratios = np.array([r.ratio("NL", q) for q in r.quantities])
    assert np.all(ratios < 1.15 + tol), dict(zip(r.quantities, ratios.round(3)))
    assert np.all(ratios > 1.0 - tol), dict(zip(r.quantities, ratios.round(3)))
    pooled = np.sqrt(np.mean(ratios**2))
    assert 0.85 < pooled < 1.15


def test_noise_free_all_methods_exact():
    rows = run_sweep("sigma_px", (0.0,), trials=1, methods=("L", "NL", "SMZ"))
    for m in ("L", "NL", "SMZ"):
        for q in E1_QUANTITIES + E2_QUANTITIES:
            assert rows[0].mae[m][q] < 1e-7, (m, q, rows[0].mae[m][q])


def test_e3_no_failure_at_d_zero():
    rows = fig7(trials=20, ds=(0.0,), methods=("L", "NL", "L-appB"), seed=12)
    r = rows[0]
    assert r.failures["L"] == 0 and r.failures["NL"] == 0
    assert r.mae["L"]["k"] < 2.0 * r.crlb_mae["k"]
    assert r.ratio("NL", "k") < 1.15 + 2.5 / np.sqrt(40)
    # the paper's Appendix-B rescaling is much worse there (or fails)
    assert r.failures["L-appB"] > 0 or r.mae["L-appB"]["k"] > 2 * r.mae["L"]["k"]
    assert r.sigma_ratio["L"] < 0.1


@pytest.mark.slow
def test_theta_5_deg_zero_failures_in_200_trials():
    rows = fig8(trials=200, thetas=(5.0,), sigma=1.0, methods=("L", "NL"), seed=13)
    assert rows[0].failures == {"L": 0, "NL": 0}, rows[0].failure_messages


def test_crlb_scales_with_sigma_and_more_planes_help():
    sc = ueshiba_scene()
    a, b = rig_crlb(sc, 0.5), rig_crlb(sc, 1.0)
    assert abs(b.intrinsics_std[0]["k"] / a.intrinsics_std[0]["k"] - 2.0) < 1e-12
    c = rig_crlb(ueshiba_scene(n_planes=6), 0.5)
    assert c.intrinsics_std[0]["k"] < a.intrinsics_std[0]["k"]
    assert c.position_rms(1) < a.position_rms(1)


def test_csv_and_table(tmp_path):
    rows = fig5(trials=2, sigmas=(0.5, 1.0), methods=("L", "NL"))
    text = to_csv(rows)
    lines = text.strip().splitlines()
    head = lines[0].split(",")
    assert head[0] == "sigma_px"
    assert head[1:6] == [f"L:{q}" for q in E1_QUANTITIES]
    assert "CRLB:k" in head and head[-1] == "NL:failures"
    assert len(lines) == 3 and lines[1].startswith("0.5,")
    p = tmp_path / "e1.csv"
    to_csv(rows, p)
    with pytest.raises(OutputExistsError):
        to_csv(rows, p)
    assert p.read_text() == text
    table = format_table(rows)
    assert "NL/CRLB" in table and "failures" in table
    assert set(EXPERIMENTS) == {f"ueshiba2003-fig{i}" for i in (5, 6, 7, 8)}


def test_scene_reconstruction_matches_spec():
    sc = ueshiba_scene()
    K = sc.cameras[0].K
    assert abs(K[0, 0] - 1249.92) < 1e-9 and abs(K[0, 1] - 1.0908) < 1e-9
    centres = np.array([p.centre for p in sc.cam_from_ref])
    assert np.allclose(np.linalg.norm(np.diff(centres, axis=0), axis=1), 50.0)
    obs = synthesize(sc, 0.0, np.random.default_rng(0))
    for o in obs.cameras.values():
        for v in o.views:
            assert len(v) == 140 and np.all(v.image_points > 0) and np.all(v.image_points < 511)
