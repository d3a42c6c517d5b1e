"""Ueshiba-Tomita factorisation (docs/methods/factorization.md §2-§4): homology scale factors, rank 4,
exact recovery on noise-free rigs, the d ~ 0 fix, degeneracies."""

from __future__ import annotations

import numpy as np
import pytest

from planecal import DegenerateGeometryError, InputError
from planecal.geometry import R_from_rotvec, estimate_homographies
from planecal.sim.rig_scene import random_rig_scene, synthesize, ueshiba_scene
from planecal.solvers.factorization import (
    _sigma2_objective,
    board_normalizer,
    factorize_homographies,
    image_normalizer,
    mu_appendix_b,
    mu_sigma2,
    relative_homographies,
)

from conftest import confirm_equal


def _homographies(scene, obs, rng=None, *, rescale=True):
    """(I, J, 3, 3) homographies of a fully visible scene, with random scales and signs."""
    C, F = len(scene.names), len(scene.frame_names)
    H = np.zeros((C, F, 3, 3))
    for c, name in enumerate(scene.names):
        o = obs.cameras[name]
        obj, img, mask, _ = o.padded(with_index=False)
        H[c] = estimate_homographies(obj[..., :2], img, mask).H
    if rescale:
        s = rng.uniform(0.1, 10.0, (C, F)) * rng.choice([-1.0, 1.0], (C, F))
        H = H * s[..., None, None]
    return H


def _check_recovery(res, scene, tol):
    for c in range(len(scene.names)):
        K = scene.cameras[c].K
        confirm_equal(res.K[c], K, atol=tol * K[0, 0], what=f"K[{c}]")
        confirm_equal(res.R[c], scene.cam_from_ref[c].R, atol=tol, what=f"R[{c}]")
        confirm_equal(res.t[c], scene.cam_from_ref[c].t, atol=tol * 1000, what=f"t[{c}]")
    for j in range(len(scene.frame_names)):
        confirm_equal(res.R_f[j], scene.frames[j].R, atol=tol, what=f"plane R[{j}]")
        confirm_equal(res.t_f[j], scene.frames[j].t, atol=tol * 1000, what=f"plane t[{j}]")


def _homology(rng):
    """A planar homology mu (I + e f^T), its mu and its eigen-structure."""
    e = rng.normal(size=3)
    f = rng.normal(size=3) * 0.3
    mu = rng.uniform(0.2, 5.0) * rng.choice([-1, 1])
    return mu * (np.eye(3) + np.outer(e, f)), mu, 1.0 + f @ e


def test_appendix_b_and_sigma2_recover_mu_of_exact_homologies():
    rng = np.random.default_rng(1)
    Gs, mus = [], []
    for _ in range(20):
        G, mu, _ = _homology(rng)
        Gs.append(G)
        mus.append(mu)
    Gs, mus = np.array(Gs), np.array(mus)
    confirm_equal(mu_appendix_b(Gs), mus, rtol=1e-10, what="Appendix B mu")
    confirm_equal(mu_sigma2(Gs), mus, rtol=1e-9, what="sigma_2 mu")


def test_appendix_b_degenerates_on_a_nearly_diagonal_homology():
    """docs/methods/factorization.md §4: a homology whose axis passes near the image origin and whose vertex is far out
    on the u axis is nearly diagonal; Appendix B's h_m (the off-diagonal entries) vanish and its
    mu is noise-dominated, while the sigma_2 minimisation stays at the truth."""
    rng = np.random.default_rng(2)
    mu = 1.7
    e = np.array([1.0, 0.0, 0.0])  # vertex at infinity on the u axis
    f = np.array([0.4, 1e-4, 1e-4])  # axis f^T x = 0 through (nearly) the origin
    G0 = mu * (np.eye(3) + np.outer(e, f))
    bad_b, bad_s = [], []
    for _ in range(50):
        G = G0 + rng.normal(0, 1e-3, (3, 3))
        bad_b.append(abs(mu_appendix_b(G[None])[0] - mu))
        bad_s.append(abs(mu_sigma2(G[None])[0] - mu))
    assert np.median(bad_s) < 3e-3
    assert np.median(bad_b) > 10 * np.median(bad_s)


def test_relative_homography_is_a_planar_homology():
    """App. A: G = (A^j)^-1 A^1 is mu (I + e f^T), so G/mu - I has rank 1.

    The rank is tested, not the double eigenvalue 1: a double eigenvalue moves by ~sqrt(|dG|)
    under a perturbation dG (1e-8 for rounding errors of 1e-16), so it says nothing at 1e-8,
    while sigma_2(G/mu - I) moves by |dG| only. Bound on sigma_2: Gt is a product of four
    homographies, two of them inverted, so its relative rounding error is of order
    eps (kappa(H_ij) + kappa(H_11)) (first-order perturbation of an inverse); we allow
    4 eps times the sum of the four condition numbers (here ~3e-11; measured ~1e-15 on the
    SkylakeX, Haswell, Sandybridge and Prescott OpenBLAS kernels, see docs/testing.md). A
    wrong mu of relative error d gives sigma_2 ~ d, which is why the old refinement's 3.9e-8
    (issue 7) fails it.
    """
    sc = ueshiba_scene()
    obs = synthesize(sc, 0.0, np.random.default_rng(0))
    H = _homographies(sc, obs, np.random.default_rng(3))
    G = relative_homographies(H).reshape(-1, 3, 3)
    mu = mu_sigma2(G)
    kappa = np.linalg.cond(H)  # (I, J)
    eps = np.finfo(np.float64).eps
    k = 0
    for i in range(1, H.shape[0]):
        for j in range(1, H.shape[1]):
            s = np.linalg.svd(G[k] / mu[k] - np.eye(3), compute_uv=False)
            tol = 4 * eps * (kappa[0, j] + kappa[i, j] + kappa[i, 0] + kappa[0, 0]) * s[0]
            assert s[0] > 1e3 * tol  # a genuine homology, not the identity
            confirm_equal(s[1:], [0, 0], atol=tol, what=f"sigma_2,3 of G/mu - I (camera {i}, pose {j})")
            k += 1


def test_sigma2_refinement_never_worse_than_its_seeds_on_exact_homologies():
    """Issue 7: on exact homologies with a strong homology part (|e||f| up to 1e3) the old
    golden-section search ended in a bracket that excluded the exact Appendix-B mu (its
    eigenvalue-based coarse phase cannot resolve sigma_2 below ~sqrt(eps) sigma_1), and only
    the seeds inside the bracket competed: mu was off by up to 7e-6 (relative) where
    Appendix B is exact. Now every seed competes. Tolerance: G = mu (I + e f^T) is rounded to
    ~eps |mu| (1 + |e||f|) per entry, which determines mu to the same relative order; we allow
    20 eps (1 + |e||f|) (measured <= 0.6 of it on four OpenBLAS kernels)."""
    rng = np.random.default_rng(13)
    eps = np.finfo(np.float64).eps
    for fs in (1.0, 10.0, 100.0, 1e3):
        n = 100
        e = rng.normal(size=(n, 3))
        f = rng.normal(size=(n, 3)) * fs
        mu = rng.uniform(0.2, 5.0, n) * rng.choice([-1.0, 1.0], n)
        G = mu[:, None, None] * (np.eye(3) + e[:, :, None] * f[:, None, :])
        r = np.linalg.norm(e, axis=1) * np.linalg.norm(f, axis=1)
        mb = mu_appendix_b(G)
        ms = mu_sigma2(G, mb)
        confirm_equal(ms, mu, rtol=20 * eps * (1 + r), what=f"sigma_2 mu, |f| ~ {fs:g}")
        assert np.all(_sigma2_objective(G, ms) <= _sigma2_objective(G, mb))


@pytest.mark.parametrize("n_cameras", [3, 5])
def test_noise_free_rank4_and_exact_recovery(n_cameras):
    rng = np.random.default_rng(10 + n_cameras)
    sc = random_rig_scene(n_cameras, 6, rng)
    obs = synthesize(sc, 0.0, rng)
    H = _homographies(sc, obs, rng)
    res = factorize_homographies(H, [c.image_size for c in sc.cameras], sc.board[:, :2])
    assert res.sigma_ratio < 1e-9
    assert res.singular_values_raw[4] / res.singular_values_raw[3] > 1e-3  # not rank 4 before rescaling
    assert res.cheirality_ok
    _check_recovery(res, sc, 1e-8)


def test_noise_free_paper_configuration_and_d_zero():
    rng = np.random.default_rng(4)
    for d in (50.0, 0.0):
        sc = ueshiba_scene(d=d)
        obs = synthesize(sc, 0.0, rng)
        res = factorize_homographies(_homographies(sc, obs, rng), [(512, 512)] * 3, sc.board[:, :2])
        assert res.sigma_ratio < 1e-9
        _check_recovery(res, sc, 1e-8)


def test_sign_normalisation_and_cheirality():
    """Step 2: negatively scaled camera-1 homographies still give a metric upgrade in front."""
    rng = np.random.default_rng(5)
    sc = ueshiba_scene()
    obs = synthesize(sc, 0.0, rng)
    H = _homographies(sc, obs, rng, rescale=False)
    H[0] *= -1.0  # every camera-1 homography negative
    res = factorize_homographies(H, [(512, 512)] * 3, sc.board[:, :2])
    assert res.cheirality_ok and np.all(res.beta > 0)
    _check_recovery(res, sc, 1e-8)


def test_d_zero_appendix_b_degenerates_sigma2_does_not():
    """docs/methods/factorization.md §4: at d = 0, Gt is nearly diagonal; sigma5/sigma4 with Appendix B is far worse."""
    sc = ueshiba_scene(d=0.0)
    rng = np.random.default_rng(6)
    rb, rs, kb, ks, off = [], [], [], [], []
    for _ in range(20):
        obs = synthesize(sc, 0.5, rng)
        H = _homographies(sc, obs, rng)
        a = factorize_homographies(H, [(512, 512)] * 3, sc.board[:, :2], refine_mu=False)
        b = factorize_homographies(H, [(512, 512)] * 3, sc.board[:, :2])
        rb.append(a.sigma_ratio)
        rs.append(b.sigma_ratio)
        kb.append(abs(a.K[0, 1, 1] - 900))
        ks.append(abs(b.K[0, 1, 1] - 900))
        off.append(np.nanmin(b.offdiag_ratio))
    assert np.median(rb) > 4 * np.median(rs)  # docs/methods/factorization.md §4: 0.23 vs 0.024
    rms = lambda e: np.sqrt(np.mean(np.square(e)))  # noqa: E731
    assert rms(kb) > 3 * rms(ks)  # Appendix B has gross failures
    assert rms(ks) < 2 * 6.03  # CRLB std of k here is 6.03 px
    assert np.median(off) < 0.05  # the detection statistic flags the nearly diagonal Gt


def test_zero_skew_prior_allows_two_planes():
    rng = np.random.default_rng(7)
    sc = random_rig_scene(3, 2, rng, skew=False)
    obs = synthesize(sc, 0.0, rng)
    H = _homographies(sc, obs, rng)
    with pytest.raises(InputError, match="at least 3"):
        factorize_homographies(H, [c.image_size for c in sc.cameras], sc.board[:, :2])
    res = factorize_homographies(H, [c.image_size for c in sc.cameras], sc.board[:, :2], zero_skew=True)
    _check_recovery(res, sc, 1e-8)


def test_parallel_planes_are_degenerate():
    rng = np.random.default_rng(8)
    sc = ueshiba_scene(theta_deg=0.0)  # three fronto-parallel planes
    obs = synthesize(sc, 0.0, rng)
    with pytest.raises(DegenerateGeometryError, match="parallel"):
        factorize_homographies(_homographies(sc, obs, rng), [(512, 512)] * 3, sc.board[:, :2])


def test_non_pd_iac_is_reported():
    """Nearly parallel planes with noise: non-PD IAC raises DegenerateGeometryError.

    docs/methods/factorization.md §8.
    """
    sc = ueshiba_scene(theta_deg=1.0)
    rng = np.random.default_rng(9)
    msgs = []
    for _ in range(30):
        obs = synthesize(sc, 1.0, rng)
        try:
            factorize_homographies(_homographies(sc, obs, rng), [(512, 512)] * 3, sc.board[:, :2])
        except DegenerateGeometryError as exc:
            msgs.append(exc.message)
    assert any("not positive definite" in m for m in msgs)


def test_input_validation():
    H = np.tile(np.eye(3), (1, 3, 1, 1))
    with pytest.raises(InputError, match="at least 2 cameras"):
        factorize_homographies(H, [(640, 480)], np.zeros((4, 2)) + np.arange(4)[:, None])
    with pytest.raises(InputError, match="shape"):
        factorize_homographies(np.eye(3), [(640, 480)], np.zeros((4, 2)))
    H3 = np.tile(np.eye(3), (2, 3, 1, 1))
    for sizes in (None, [(640, 480)], [(640, 480), (0, 480)], "640x480"):  # None was a ValueError
        with pytest.raises(InputError, match="image_sizes must be 2 positive"):
            factorize_homographies(H3, sizes, np.zeros((4, 2)) + np.arange(4)[:, None])


def test_normalisers_are_similarities():
    N = image_normalizer((512, 512))
    confirm_equal(N @ [255.5, 255.5, 1], [0, 0, 1], atol=1e-15, what="image centre")
    pts = np.random.default_rng(0).uniform(-50, 120, (30, 2))
    Np = board_normalizer(pts)
    q = np.c_[pts, np.ones(30)] @ Np.T
    confirm_equal(q[:, :2].mean(0), [0, 0], atol=1e-12, what="centroid")
    confirm_equal(np.sqrt(np.mean(np.sum(q[:, :2] ** 2, 1))), 1.0, atol=1e-12, what="rms radius")
    assert Np[0, 0] == Np[1, 1] and Np[0, 1] == 0


def test_rotation_of_rig_frame_is_irrelevant():
    """The factorisation's gauge is camera 0 whatever the world frame of the simulation."""
    rng = np.random.default_rng(12)
    sc = random_rig_scene(4, 5, rng)
    obs = synthesize(sc, 0.0, rng)
    H = _homographies(sc, obs, rng)
    res = factorize_homographies(H, [c.image_size for c in sc.cameras], sc.board[:, :2])
    confirm_equal(res.R[0], np.eye(3), atol=1e-15, what="reference rotation")
    confirm_equal(res.t[0], np.zeros(3), atol=1e-15, what="reference translation")
    # a board pose composed with the camera pose reproduces the measured homography
    c, j = 2, 3
    Rcb = res.R[c] @ res.R_f[j]
    tcb = res.R[c] @ res.t_f[j] + res.t[c]
    Hp = res.K[c] @ np.c_[Rcb[:, :2], tcb]
    Hm = H[c, j] / H[c, j, 2, 2] * Hp[2, 2]
    confirm_equal(Hp, Hm, rtol=1e-8, atol=1e-8 * np.abs(Hp).max(), what="reprojected homography")
    assert R_from_rotvec(np.zeros(3)).shape == (3, 3)
