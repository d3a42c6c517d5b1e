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
