"""What the report shows of a two-plane model (src/planecal/report/twoplane.py)."""

from __future__ import annotations

import re

import numpy as np

from planecal.report.twoplane import twoplane_diagnostics, world_unit


def test_the_bootstrap_note_prints_the_noise_it_draws_per_coordinate(twoplane_camera):
    # (it printed sigma / sqrt(2): 0.0684 px where 0.0968 px per coordinate were drawn)
    diag = twoplane_diagnostics(twoplane_camera, trials=3)
    r = np.concatenate([twoplane_camera.project_world(v.world_points, extrapolate=True) - v.image_points
                        for v in twoplane_camera.observations.views])
    per_coordinate = float(np.sqrt(np.mean(r * r)))
    m = re.search(r"re-noised with ([0-9.e+-]+) px per coordinate", diag.uncertainty_note)
    assert m, diag.uncertainty_note
    assert abs(float(m.group(1)) - per_coordinate) <= 1e-3 * per_coordinate  # (3 significant digits)
    # and not the length RMS of a plane's residual (the per-plane figure), which is sqrt(2) times more
    assert float(m.group(1)) < 0.8 * min(p.rms for p in diag.planes)


def test_world_unit_is_the_recorded_one_or_world_units(twoplane_camera):
    assert world_unit(twoplane_camera) == (twoplane_camera.observations.units or "world units")
    assert world_unit(type("NoObservations", (), {"observations": None})()) == "world units"


def test_the_bootstrap_says_how_many_re_fits_failed_and_uses_the_files_limit(twoplane_camera, monkeypatch):
    """fix4 #4: re-fits that failed were dropped without a word ("from 16 re-fits" of 40), and the re-fits used
    the default 100 iterations whatever the model was fitted with. Now they use the file's max_iterations,
    the page says how many failed and why, and withholds the sigma when fewer than half succeed.

    The failures are chosen here: which draws fail at a limit near the model's own iteration count depends on
    the last bits of numpy's arithmetic (at max_iterations=11, 1 of 10 with numpy 2.4.6, none with 2.5.5)."""
    import dataclasses

    import planecal.report.twoplane as tp
    from planecal import ConvergenceError

    real, limits, failing = tp.calibrate_twoplane, [], set()

    def refit(observations, **kw):
        limits.append(kw["max_iterations"])
        if len(limits) in failing:
            raise ConvergenceError("the two-plane calibration did not converge: the Levenberg-Marquardt "
                                   f"estimation ran out of iterations (max_iterations={kw['max_iterations']})")
        return real(observations, **{**kw, "max_iterations": 100})

    monkeypatch.setattr(tp, "calibrate_twoplane", refit)
    failing = {3}
    diag = twoplane_diagnostics(dataclasses.replace(twoplane_camera, max_iterations=11), trials=10)
    assert limits == [11] * 10  # the file's limit
    assert diag.uncertainty is not None and "(9 re-fits)" in diag.uncertainty_title
    note = "1 of the 10 re-fits failed (1 ConvergenceError: the two-plane calibration did not converge"
    assert any(n.startswith(f"bootstrap: {note}") for n in diag.notes), diag.notes
    assert "max_iterations=11)" in diag.notes[-1] and note in diag.uncertainty_note
    assert "±" in diag.parameter_rows[0][1]
    limits.clear()
    failing = {1, 2, 4, 6, 7, 9}
    diag = twoplane_diagnostics(dataclasses.replace(twoplane_camera, max_iterations=10), trials=10)
    assert diag.uncertainty is None and "6 of the 10 re-fits failed" in diag.notes[-1]
    assert diag.uncertainty_note.startswith("no projection uncertainty: only 4 of the 10 re-fits of the bootstrap "
                                            "succeeded (6 of the 10 re-fits failed"), diag.uncertainty_note
    assert [r[2] for r in diag.parameter_rows[:3]] == [
        f"{world_unit(twoplane_camera)} (no sigma: only 4 of the 10 re-fits of the bootstrap succeeded)"] * 3
    assert "±" not in diag.parameter_rows[0][1]
    # without a recorded limit, the default of calibrate_twoplane
    limits.clear()
    failing = set()
    assert "re-fits failed" not in " ".join(twoplane_diagnostics(dataclasses.replace(
        twoplane_camera, max_iterations=None), trials=4).notes)
    assert limits == [tp.DEFAULT_MAX_ITERATIONS] * 4


def test_the_page_shows_the_warnings_of_the_model(twoplane_camera):
    """planecal show (and calibrate-twoplane) printed a saved model's warnings, the report's page did not: a
    centre that the mappings do not give (an edited file) and planes too close together for the working
    distance went unsaid on the page."""
    import dataclasses

    from planecal.report.html import render_report

    assert "warning:" not in render_report(twoplane_camera, bootstrap_trials=0)
    edited = dataclasses.replace(twoplane_camera, centre_plane1=twoplane_camera.centre_plane1 + [5.0, 0.0, 0.0])
    page = render_report(edited, bootstrap_trials=0)
    summary = re.search(r'<section[^>]*data-section="summary".*?</section>', page, re.S).group(0)
    assert re.search(r'<p class="note">warning: the perspective centre the file holds is 5 [^<]* from the one its '
                     r"mappings give", summary), summary[:2000]
