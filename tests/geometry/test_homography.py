"""Batched homography estimation: exactness, robustness to mismatches, sign, degeneracy."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError, InputError
from planecal.geometry import apply_homography, estimate_homographies, homography_dlt, refine_homographies

from conftest import confirm_equal


def _H(rng, n):
    """Homographies K [r1 r2 t] of a board about 600 mm in front of a 900 px camera."""
    from planecal.geometry import R_from_rotvec

    K = np.array([[900.0, 0, 320], [0, 900.0, 240], [0, 0, 1]])
    R = R_from_rotvec(rng.normal(0, 0.4, (n, 3)))
    t = np.c_[rng.normal(0, 20, (n, 2)), np.full(n, 600.0)]
    return K @ np.concatenate([R[:, :, :2], t[:, :, None]], 2)


def test_dlt_is_exact_and_sign_fixed(rng):
    H = _H(rng, 6)
    src = rng.uniform(-100, 100, (6, 40, 2))
    dst = apply_homography(H, src)
    He = homography_dlt(src, dst)
    Ht = H / np.linalg.norm(H, axis=(1, 2), keepdims=True)
    Ht *= np.sign(Ht[:, 2:, 2:])
    confirm_equal(He, Ht, atol=1e-10, what="normalised DLT")
    w = He[:, 2, 0, None] * src[..., 0] + He[:, 2, 1, None] * src[..., 1] + He[:, 2, 2, None]
    assert np.all(w > 0)  # cheirality sign


def test_padding_mask_is_respected(rng):
    H = _H(rng, 3)
    src = rng.uniform(-100, 100, (3, 30, 2))
    dst = apply_homography(H, src)
    mask = np.ones((3, 30), bool)
    mask[1, 20:] = False
    dst[1, 20:] = 1e6  # garbage on padding
    fit = estimate_homographies(src, dst, mask)
    confirm_equal(fit.residuals[mask], 0.0, atol=1e-8, what="residuals")
    assert not fit.inliers[1, 20:].any()


def test_refinement_reaches_the_ml_fit_and_rejects_mismatches(rng):
    H = _H(rng, 4)
    src = rng.uniform(-100, 100, (4, 60, 2))
    dst = apply_homography(H, src) + rng.normal(0, 0.2, (4, 60, 2))
    bad = dst.copy()
    bad[0, :3] += [[25.0, -10.0], [-15.0, 30.0], [40.0, 5.0]]  # mis-detected points
    fit = estimate_homographies(src, bad)
    assert not fit.inliers[0, :3].any() and fit.inliers[0, 3:].all() and fit.inliers[1:].all()
    clean = estimate_homographies(src[:, 3:], dst[:, 3:], robust=False)
    # the robust fit with the mismatches is close to the clean fit without them
    p_r = apply_homography(fit.H[0], src[0, 3:])
    p_c = apply_homography(clean.H[0], src[0, 3:])
    assert np.abs(p_r - p_c).max() < 0.1
    # the plain DLT is pulled away by the mismatches
    p_d = apply_homography(homography_dlt(src[0], bad[0]), src[0, 3:])
    assert np.abs(p_d - p_c).max() > 0.3


def test_refinement_does_not_increase_the_reprojection_error(rng):
    H = _H(rng, 5)
    src = rng.uniform(-100, 100, (5, 50, 2))
    dst = apply_homography(H, src) + rng.normal(0, 0.5, (5, 50, 2))
    H0 = homography_dlt(src, dst)
    e0 = np.linalg.norm(apply_homography(H0, src) - dst, axis=-1)
    fit = refine_homographies(H0, src, dst, robust=False)
    e1 = np.linalg.norm(apply_homography(fit.H, src) - dst, axis=-1)
    assert np.all((e1**2).sum(1) <= (e0**2).sum(1) + 1e-9)
    confirm_equal(fit.rms, np.sqrt((e1**2).mean(1)), rtol=1e-10, what="rms")


def test_degenerate_inputs():
    src = np.c_[np.linspace(0, 10, 8), np.linspace(0, 5, 8)]
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        homography_dlt(src, src * 2)
    with pytest.raises(InputError, match="fewer than 4"):
        homography_dlt(src[:3], src[:3])


def test_a_nan_or_infinite_point_is_refused_by_name_and_harmless_on_padding(rng):
    """A NaN image point made eigh raise numpy's LinAlgError ("Eigenvalues did not converge") out of
    homography_dlt and estimate_homographies; it is an InputError naming the views, and on padding
    (mask False) it is ignored."""
    H = _H(rng, 3)
    src = rng.uniform(-100, 100, (3, 30, 2))
    dst = apply_homography(H, src)
    bad = dst.copy()
    bad[1, 4, 0] = np.nan
    bad[2, 7, 1] = np.inf
    for f in (homography_dlt, estimate_homographies):
        with pytest.raises(InputError, match=r"2 points of views \[1, 2\] have a NaN or infinite coordinate"):
            f(src, bad)
    with pytest.raises(InputError, match="NaN or infinite"):
        refine_homographies(H, src, bad)
    mask = np.ones((3, 30), bool)
    mask[1, 4] = mask[2, 7] = False
    fit = estimate_homographies(src, bad, mask)
    clean = estimate_homographies(src, np.where(mask[..., None], dst, 0.0), mask)
    confirm_equal(fit.H, clean.H, atol=0.0, what="NaN padding is as zero padding")
    assert np.isfinite(fit.residuals).all() and not fit.inliers[~mask].any()
    with pytest.raises(InputError, match="mask of shape"):
        estimate_homographies(src, dst, mask[:, :20])


def test_collinear_image_points_are_refused_not_fitted_by_a_singular_homography(rng):
    """Image points on one line (plane points spanning the plane) gave a rank-2 "homography" onto that
    line with an RMS of 6.7e-14 px, silently; and image points all at one pixel were refused as
    "the plane points ... are collinear". Both now name the image points."""
    src = np.stack(np.meshgrid(np.arange(9.0), np.arange(6.0)), -1).reshape(-1, 2) * 25
    dst = apply_homography(_H(rng, 1)[0], src)
    on_line = np.c_[dst[:, 0], np.full(len(dst), 5.0)]
    for f in (homography_dlt, estimate_homographies):
        with pytest.raises(DegenerateGeometryError, match="the image points of views \\[0\\] are collinear"):
            f(src, on_line)
        with pytest.raises(DegenerateGeometryError, match="the image points of views \\[0\\] are collinear"):
            f(src, np.full_like(dst, 5.0))
        with pytest.raises(DegenerateGeometryError, match="the plane points of views \\[0\\] are collinear"):
            f(src[:9], dst[:9])
    # a board seen nearly edge-on (its image 1e-4 of its width across) is still a homography
    thin = np.c_[dst[:, 0], 5.0 + 1e-4 * (dst[:, 1] - dst[:, 1].mean())]
    H = homography_dlt(src, thin)
    confirm_equal(apply_homography(H, src), thin, atol=1e-6, what="a thin but non-degenerate view")


def test_the_refusals_name_the_views_by_the_names_given(rng):
    """Sixth round: the solvers pass the views' names (``names=obs.names``); without them the batch
    positions are named as before."""
    src = np.stack(np.meshgrid(np.arange(9.0), np.arange(6.0)), -1).reshape(-1, 2) * 25
    H = _H(rng, 2)
    dst = np.stack([apply_homography(H[i], src) for i in range(2)])
    flat = dst.copy()
    flat[1, :, 1] = 5.0
    names = ["a.png", "b.png"]
    for f in (homography_dlt, estimate_homographies):
        with pytest.raises(DegenerateGeometryError, match=r"the image points of view 'b.png' are collinear"):
            f(np.stack([src, src]), flat, names=names)
        with pytest.raises(DegenerateGeometryError, match=r"the plane points of views 'a.png', 'b.png' are collinear"):
            f(np.stack([src[:9], src[:9]]), dst[:, :9], names=names)
        nan = dst.copy()
        nan[0, 3, 0] = np.nan
        with pytest.raises(InputError, match=r"^homography: 1 point of view 'a.png' has a NaN or infinite coordinate"):
            f(np.stack([src, src]), nan, names=names)
        mask = np.ones(dst.shape[:2], bool)
        mask[1, 3:] = False
        with pytest.raises(InputError, match=r"^homography: view 'b.png' has fewer than 4 points"):
            f(np.stack([src, src]), dst, mask, names=names)
        with pytest.raises(InputError, match=r"^homography: 1 names for 2 views"):
            f(np.stack([src, src]), dst, names=["a.png"])
    with pytest.raises(DegenerateGeometryError, match=r"the image points of view 'b.png' are collinear"):
        refine_homographies(H, np.stack([src, src]), flat, names=names)
    seven = [f"v{i}" for i in range(7)]  # long lists: the first five names and how many more
    with pytest.raises(DegenerateGeometryError, match=r"views 'v0', 'v1', 'v2', 'v3', 'v4' and 2 more are"):
        homography_dlt(np.stack([src[:9]] * 7), np.stack([dst[0, :9]] * 7), names=seven)
