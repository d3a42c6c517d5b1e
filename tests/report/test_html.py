"""The HTML report (src/planecal/report/html.py): every section of every kind of result, no network
reference, aggregation for many views, older files without observations."""

from __future__ import annotations

import re

import numpy as np
import pytest

import planecal
from planecal.report.html import RIG_SECTIONS, SINGLE_SECTIONS, TWOPLANE_SECTIONS, render_report, write_report


def _sections(html: str) -> dict[str, str]:
    parts = re.split(r'(?=<section id=")', html)
    out = {}
    for p in parts[1:]:
        name = re.match(r'<section id="([^"]+)"', p).group(1)
        out[name] = p[: p.index("</section>")]
    return out


def _check_page(html: str, expected: list[str]) -> dict[str, str]:
    assert html.startswith("<!DOCTYPE html>")
    assert "default-src 'none'" in html  # the page may not load anything
    assert not re.findall(r'(?:src|href)\s*=\s*["\'](?:https?:)?//', html), "a network reference"
    assert "<script src" not in html and "<link" not in html
    secs = _sections(html)
    assert list(secs) == expected
    for name, body in secs.items():
        assert re.search(r"<svg|<table|<pre|class=\"note\"", body), f"section {name} is empty"
    return secs


def test_single_camera_report_has_every_section_with_a_figure(single_result):
    secs = _check_page(render_report(single_result), SINGLE_SECTIONS)
    for name in SINGLE_SECTIONS[1:]:
        if name != "parameters":
            assert "<svg" in secs[name], name
    assert "k1" in secs["parameters"] and "correlation" in secs["parameters"]
    assert "worst views" in secs["view-errors"]
    assert "<th></th>" not in secs["summary"]  # (the facts table had an empty header row)


def test_rig_report_has_the_rig_sections(rig_result):
    secs = _check_page(render_report(rig_result), RIG_SECTIONS)
    for name in ("camera-errors", "frame-errors", "rig-top-view", "uncertainty", "coverage"):
        assert "<svg" in secs[name], name
    assert "1-sigma ellipses" in secs["rig-top-view"]
    for cam in rig_result.cameras:
        assert cam in secs["uncertainty"]


def test_rig_report_rebuilds_and_factors_the_rig_once_for_every_camera_s_maps(rig_result, monkeypatch):
    """Each camera's uncertainty maps rebuilt and factored the whole rig's bundle again (10 cameras x
    500 frames: 10 rebuilds, 3.8 s of the maps' 4.5 s); one factorisation now serves every camera."""
    from planecal.report import uncertainty

    calls = []
    real = uncertainty.rebuild_bundle
    monkeypatch.setattr(uncertainty, "rebuild_bundle", lambda r: calls.append(1) or real(r))
    secs = _sections(render_report(rig_result))
    assert len(calls) == 1 and len(rig_result.cameras) == 3
    for cam in rig_result.cameras:
        assert f"{cam}, distance" in secs["uncertainty"]


def test_coverage_outlines_are_computed_only_where_they_are_drawn(single_result, monkeypatch):
    """The coverage map draws board outlines for up to MAX_OUTLINES views, but the report computed every
    view's convex hull (10 000 views: 10 000 hulls, 1 s, thrown away)."""
    from planecal.report import figures, html

    hulls = []
    real = html._hull
    monkeypatch.setattr(html, "_hull", lambda p: hulls.append(len(p)) or real(p))
    n = len(single_result.observations.views)
    monkeypatch.setattr(figures, "MAX_OUTLINES", n - 1, raising=False)
    render_report(single_result)
    assert len(hulls) == n  # the board outlines of the 3-D view only (was 2 n)
    hulls.clear()
    monkeypatch.setattr(figures, "MAX_OUTLINES", n)
    secs = _sections(render_report(single_result))
    assert len(hulls) == 2 * n and "board outlines drawn for up to" in secs["coverage"]


def test_twoplane_report_has_every_section(twoplane_camera):
    secs = _check_page(render_report(twoplane_camera, bootstrap_trials=8), TWOPLANE_SECTIONS)
    assert "<svg" in secs["uncertainty"] and "re-fits" in secs["uncertainty"]
    assert "centre X" in secs["parameters"] and "±" in secs["parameters"]


def test_result_without_observations_still_reports_and_says_why(single_result):
    d = single_result.to_dict()
    del d["observations"]
    old = planecal.CalibrationResult.from_dict(d)
    secs = _check_page(render_report(old), SINGLE_SECTIONS)
    for name in ("coverage", "uncertainty", "residuals-pooled"):
        assert "does not hold" in secs[name] and "<svg" not in secs[name]


def test_many_views_are_aggregated(tmp_path):
    """600 views: the report stays one page of bounded size (aggregated residuals and coverage)."""
    from planecal.sim.scene import random_views, synthesize

    from .conftest import BOARD, CAMERA

    rng = np.random.default_rng(8)
    poses = random_views(rng, 600, CAMERA, BOARD, distance=(350.0, 600.0))
    res = planecal.calibrate(synthesize(CAMERA, poses, BOARD, 0.2, rng), distortion="k1,k2,p1,p2")
    path = write_report(res, tmp_path / "big.html")
    html = path.read_text()
    secs = _check_page(html, SINGLE_SECTIONS)
    assert len(html) < 6_000_000
    assert "mean vector per cell" in secs["residuals-pooled"]
    assert "the 6 worst of 600 views" in secs["residuals-per-view"]


def test_not_a_result_is_refused(tmp_path):
    with pytest.raises(planecal.InputError, match="not a calibration result"):
        render_report(planecal.Camera("pinhole", np.array([500.0, 500.0, 320.0, 240.0, 0.0]), (640, 480)))
    with pytest.raises(planecal.InputError, match="distance"):
        from .conftest import single_scene

        render_report(planecal.calibrate(single_scene(3)[1]), distance=-5.0)


def test_parameters_table_says_how_each_was_estimated():
    """The HTML parameters table said "fixed" for Tsai's centre (centre search) and the M-matrix's closed form."""
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica
    from planecal.solvers.mmatrix import mmatrix
    from planecal.solvers.tsai import tsai

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    two = obs.subset([i for i, v in enumerate(obs.views) if v.name in ("Dis62", "Dis71")])
    for res, how in ((mmatrix(two), {"fx": "closed form, no standard deviation", "skew": "fixed"}),
                     (tsai(two), {"cx": "centre search", "fy": "estimated", "skew": "fixed"})):
        page = render_report(res)
        for name, text in how.items():
            assert re.search(rf"<tr><td>{name}</td><td>[^<]*</td><td>{re.escape(text)}</td></tr>", page), (name, text)
        # (no covariance: the uncertainty section's intro ended in ": " followed by nothing)
        intro = re.search(r'<section[^>]*data-section="uncertainty".*?<p class="intro">([^<]*)</p>', page, re.S)
        assert intro and not intro.group(1).rstrip().endswith(":"), intro and intro.group(1)


def test_the_distortion_field_of_a_fisheye_is_undefined_beyond_90_degrees():
    """A ray at 90 degrees or more has no pinhole pixel (dividing by its z mirrored it into the image)."""
    from planecal.report.html import _distortion_field
    from planecal.sim.scene import wide_camera

    cam = wide_camera("kb4", 190.0, (640, 480))
    grid, d = _distortion_field(cam)
    rays, ok = cam.backproject(grid.reshape(-1, 2))
    behind = (rays[:, 2] <= 0).reshape(grid.shape[:2])
    assert behind.any() and np.isnan(d[behind]).all() and np.isfinite(d[~behind]).all()


@pytest.mark.parametrize("model", ["kb4", "ds", "eucm", "omni"])
def test_the_distortion_field_vanishes_at_the_principal_point(model):
    """The field is the lens against the pinhole that agrees with it on the axis: near the principal point
    it is of third order in the distance (the omni and ds fields were a pure zoom before, fx / (1 + xi)
    against fx: 6.5 px at 5 px from the centre for omni, 10 000 px at the corners of the OpenCV fisheye set)."""
    from planecal.report.html import _axis_pinhole, _distortion_field
    from planecal.sim.scene import wide_camera

    cam = wide_camera(model, 150.0, (1280, 960))
    K = _axis_pinhole(cam)
    c = cam.K[:2, 2]
    a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    for r in (2.0, 5.0):  # pixels from the principal point; the ray's angle is r / f ~ 0.01 rad
        q = c + r * np.column_stack([np.cos(a), np.sin(a)])
        rays, ok = cam.unproject(q)
        ideal = rays @ K.T
        d = np.linalg.norm(q - ideal[:, :2] / ideal[:, 2:], axis=1)
        assert ok.all() and d.max() < 1e-3 * r, (r, d.max())  # third order: (r / f)^2 r ~ 1e-4 r
    grid, field = _distortion_field(cam)
    centre = np.linalg.norm(grid - c, axis=-1)
    assert np.nanmax(np.linalg.norm(field, axis=-1)[centre < 30.0]) < 0.5


def test_the_distortion_field_of_a_perspective_camera_is_against_its_own_K():
    from planecal.report.html import _axis_pinhole

    from .conftest import CAMERA

    assert np.allclose(_axis_pinhole(CAMERA), CAMERA.K, rtol=1e-12, atol=1e-9)
    skewed = planecal.Camera("opencv5", np.r_[CAMERA.params[:4], 0.7, CAMERA.params[5:]], CAMERA.image_size)
    assert np.allclose(_axis_pinhole(skewed), skewed.K, rtol=1e-12, atol=1e-9)


def test_view_names_with_dollars_are_shown_as_written():
    # (planecal report of an image named take$1_$2.jpg ended in "internal error: ValueError" from mathtext)
    import dataclasses

    from .conftest import single_scene

    _, obs = single_scene(3, n_views=6)
    names = ["take$1_$2.jpg", "$x^2$_y.jpg", "img_$\\foo$.jpg"]
    views = [dataclasses.replace(v, name=names[i] if i < len(names) else v.name) for i, v in enumerate(obs.views)]
    html = render_report(planecal.calibrate(dataclasses.replace(obs, views=views)))
    secs = _check_page(html, SINGLE_SECTIONS)
    import html as _h

    texts = [_h.unescape(t) for t in re.findall(r"<text[^>]*>([^<]*)</text>", secs["view-errors"])]
    assert set(names) <= set(texts)
    assert "mathdefault" not in html


def test_uncertainty_distance_is_in_the_recorded_unit():
    # (it said "371.8 board units" while the result recorded mm and the 3-D figure said x [mm])
    import dataclasses

    from .conftest import single_scene

    _, obs = single_scene(4, n_views=6)
    secs = _sections(render_report(planecal.calibrate(dataclasses.replace(obs, units="mm"))))
    assert "board units" not in secs["uncertainty"]
    assert re.search(r"camera: at [0-9.]+ mm", secs["uncertainty"]) and "at infinity" in secs["uncertainty"]


def test_the_summary_lists_the_skipped_images_with_their_reasons(single_result):
    # (the observations record them, with reasons; the report did not mention them)
    import dataclasses

    obs = dataclasses.replace(single_result.observations, skipped=["left10.jpg", "left15.jpg"],
                              skipped_reasons=dict.fromkeys(["left10.jpg", "left15.jpg"], "chessboard not found"))
    secs = _sections(render_report(dataclasses.replace(single_result, observations=obs)))
    assert "2 images skipped: left10.jpg, left15.jpg (chessboard not found)" in secs["summary"]


def test_the_outlier_count_says_not_evaluated_without_sigma0(single_result):
    """A result without sigma0 (a rig with ``--refine none``) showed "outliers above 3 sigma0: 0"; the
    count is of the rule's points, and "not evaluated" where sigma0 is not estimated."""
    from dataclasses import replace

    page = render_report(single_result)
    assert f"points with a residual coordinate above 3 sigma0</td><td>{len(single_result.outliers)} (kept)" in page
    page = render_report(replace(single_result, sigma0=float("nan"), outliers=[]))
    assert "above 3 sigma0</td><td>not evaluated (sigma0 not estimated)" in page
