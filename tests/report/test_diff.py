"""Projection difference of two calibrations (src/planecal/report/diff.py)."""

from __future__ import annotations

import numpy as np
import pytest

import planecal
from planecal.models import Camera
from planecal.report.diff import projection_diff

from .conftest import single_scene
from conftest import confirm_equal


def test_a_calibration_against_itself_differs_by_nothing(single_result):
    d = projection_diff(single_result, single_result, grid=(16, 12))
    assert np.nanmax(d.magnitude) < 1e-9
    assert d.rotation_deg < 1e-9
    assert d.weighted and d.predicted is not None and d.covered is not None


def test_a_rotation_of_the_camera_frame_is_removed():
    """A principal point moved by 5 px is, to first order, a rotation of the camera frame by about
    atan(5 / f): the fit takes most of it out (without it, every pixel would differ by 5 px); what
    remains is the second-order difference of a shift and a rotation, spread over the image by the
    least-squares fit."""
    a = Camera("pinhole", np.array([500.0, 500.0, 320.0, 240.0, 0.0]), (640, 480))
    b = Camera("pinhole", np.array([500.0, 500.0, 325.0, 240.0, 0.0]), (640, 480))
    d = projection_diff(a, b, grid=(24, 18))
    assert abs(d.rotation_deg - np.degrees(np.arctan(5.0 / 500.0))) < 0.2 * np.degrees(np.arctan(5.0 / 500.0))
    assert d.centre()["difference"] < 1.0
    assert np.nanmedian(d.magnitude) < 1.0
    assert d.notes and not d.weighted and d.predicted is None  # intrinsics files carry no covariance
    R = d.R
    confirm_equal(R @ R.T, np.eye(3), atol=1e-12, what="a rotation")


def test_two_independent_calibrations_differ_as_predicted():
    """Pairs of calibrations from different views and noise: over many pairs the mean squared difference
    in the observed region matches the prediction after the rotation fit (to the sampling error of
    20 pairs, about 25 %)."""
    meas, pred = [], []
    for k in range(20):
        _, oa = single_scene(100 + 2 * k, n_views=10)
        _, ob = single_scene(101 + 2 * k, n_views=10)
        d = projection_diff(planecal.calibrate(oa, distortion="k1,k2"), planecal.calibrate(ob, distortion="k1,k2"),
                            grid=(12, 9))
        m = d.covered & np.isfinite(d.magnitude)
        meas.append(np.mean(d.magnitude[m] ** 2))
        pred.append(np.mean(d.predicted[m] ** 2))
    ratio = np.sqrt(np.sum(meas) / np.sum(pred))
    assert 0.75 < ratio < 1.3, ratio


def test_diff_of_different_image_sizes_is_refused():
    a = Camera("pinhole", np.array([500.0, 500.0, 320.0, 240.0, 0.0]), (640, 480))
    b = Camera("pinhole", np.array([500.0, 500.0, 320.0, 240.0, 0.0]), (800, 600))
    with pytest.raises(planecal.InputError, match="different image sizes"):
        projection_diff(a, b)


def test_rig_cameras_need_a_name(rig_result):
    with pytest.raises(planecal.InputError, match="name one"):
        projection_diff(rig_result, rig_result)
    cams = list(rig_result.cameras)
    d = projection_diff(rig_result, rig_result, camera_a=cams[0], camera_b=cams[0], grid=(8, 6))
    confirm_equal(np.nan_to_num(d.magnitude), 0.0, atol=1e-9, what="same rig camera")


def test_cameras_that_agree_to_round_off_get_no_map():
    """A camera and its exact export differ by ~1e-13 px; the map magnified that 2.8e14 times into an arrow
    field as large as a real difference's. Below AGREE_PX: a note, no map; a real 1e-4 px difference is drawn."""
    pytest.importorskip("matplotlib")
    import re

    from planecal.report.diff import AGREE_PX
    from planecal.report.html import render_diff_page

    a = Camera("opencv5", np.array([530.0, 531.0, 321.0, 238.0, 0.0, -0.28, 0.07, 0.001, -0.0005, 0.0]), (640, 480))
    b = Camera(a.model, a.params * (1 + 1e-15), a.image_size)  # (as an export's decimal digits would)
    d = projection_diff(a, b, grid=(16, 12))
    assert d.agree and np.nanmax(d.magnitude) < 1e-9
    assert any(f"agree to {AGREE_PX:g} px at every grid point" in n for n in d.notes)
    page = render_diff_page(d, "a", "b")
    section = re.search(r'<section id="diff-map".*?</section>', page, re.S).group(0)
    assert "<svg" not in section and "No map: the two cameras agree" in section
    c = Camera(a.model, a.params + np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 1e-6, 0, 0, 0, 0], a.image_size)
    d = projection_diff(a, c, grid=(16, 12))
    assert AGREE_PX < np.nanmax(d.magnitude) < 1e-2 and not d.agree
    assert not any("agree to" in n for n in d.notes)
    section = re.search(r'<section id="diff-map".*?</section>', render_diff_page(d, "a", "c"), re.S).group(0)
    assert "<svg" in section


def test_calibrations_that_share_observations_are_said_to_be_dependent():
    """A calibration against one from half of its views (or the same views under another model) differed
    by a third of a prediction made for independent calibrations, without a word: the noise they share
    cancels. The shared points are counted and named; independent calibrations share none."""
    _, obs = single_scene(7, n_views=12)
    full = planecal.calibrate(obs, distortion="k1,k2")
    half = planecal.calibrate(obs.subset(list(range(6))), distortion="k1,k2")
    d = projection_diff(full, half, grid=(12, 9))
    n = sum(len(v.image_points) for v in obs.views[:6])
    assert d.shared == n and d.predicted is not None
    note = [t for t in d.notes if "not independent" in t]
    assert len(note) == 1 and f"share {n} observed points (50% of A's, 100% of B's" in note[0]
    other = planecal.calibrate(obs, model="kb4")  # (the same views, another model)
    assert projection_diff(full, other, grid=(12, 9)).shared == sum(len(v.image_points) for v in obs.views)
    _, obs2 = single_scene(8, n_views=12)
    d = projection_diff(full, planecal.calibrate(obs2, distortion="k1,k2"), grid=(12, 9))
    assert d.shared == 0 and not any("not independent" in t for t in d.notes)


def test_the_centre_row_is_at_the_image_centre(single_result):
    """The row "at the image centre" took the grid point at index (ny // 2, nx // 2): 8 px off the centre on
    the default 40 x 30 grid, (426, 319) on a 4 x 4 one, a corner on a 2 x 2 one. It is now evaluated at the
    centre itself, with the grid's rotation; where a grid point lies there (odd counts) the two agree."""
    _, obs = single_scene(21, n_views=10)
    other = planecal.calibrate(obs)
    W, H = single_result.camera.image_size
    odd = projection_diff(single_result, other, grid=(41, 31))
    c = odd.centre()
    assert (c["u"], c["v"]) == ((W - 1) / 2, (H - 1) / 2) == tuple(odd.pixels[15, 20])
    confirm_equal(c["difference"], odd.magnitude[15, 20], rtol=1e-9, what="difference at the centre")
    confirm_equal(c["predicted"], odd.predicted[15, 20], rtol=1e-9, what="prediction at the centre")
    for grid in ((4, 4), (40, 30)):  # (the 4 x 4 grid took (426, 319))
        d = projection_diff(single_result, other, grid=grid)
        assert (d.centre()["u"], d.centre()["v"]) == ((W - 1) / 2, (H - 1) / 2)
        assert np.isfinite(d.centre()["difference"]) and np.isfinite(d.centre()["predicted"])


def test_the_covered_region_is_the_convex_hull_of_the_observed_points(single_result):
    """The region "where both observed" is the convex hull of each result's image points, now tested against
    the hull's half-planes (the Delaunay point location it replaces took 4.5 of the 8 s of a diff of two
    500-view results); the same pixels as the triangulation, boundary and outside alike."""
    from scipy.spatial import Delaunay

    from planecal.report.diff import _covered, image_grid

    pix = image_grid(single_result.camera.image_size, (40, 30))
    pts = np.concatenate([v.image_points for v in single_result.observations.views])
    ref = Delaunay(pts).find_simplex(pix.reshape(-1, 2)).reshape(pix.shape[:-1]) >= 0
    got = _covered(single_result, None, pix)
    assert got.shape == ref.shape and 0 < got.sum() < got.size and np.array_equal(got, ref)
    hull_corner = pts[np.argmin(pts.sum(1))][None, None]  # a vertex of the hull is inside (on the boundary)
    assert _covered(single_result, None, hull_corner).all()
