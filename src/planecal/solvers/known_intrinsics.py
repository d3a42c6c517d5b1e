"""Intrinsics calibrated beforehand, for :func:`planecal.solvers.rig.calibrate_rig` (``intrinsics=``).

* :class:`KnownIntrinsics`: a camera (any model) with, optionally, the covariance of the
  parameters its calibration estimated (pixels^2 etc., already scaled by that calibration's
  sigma0) and where it came from;
* :func:`as_known_intrinsics`: one from a :class:`~planecal.models.Camera`, a single-camera
  :class:`~planecal.solvers.results.CalibrationResult` or a rig camera (both carry their
  covariance), or a file name (read by the reader that :mod:`planecal.io` registers with
  :func:`register_intrinsics_reader` when it is imported: the solvers layer does not import
  the file formats above it);
* :func:`implied_focal`, :func:`check_intrinsics_fit`, :func:`check_pnp_fit`: the focal length the views imply with
  the given camera's own principal point, aspect and distortion, and the refusal of intrinsics
  whose focal length is off from it by more than :data:`FOCAL_FIT_FACTOR` (they ended in
  "singular normal equations" of the bundle, which blames the views; planar PnP fits even
  f x 100 to 1-7 px, so a reprojection test alone does not tell them apart; it does catch the
  f x 0.01 with distortion that the focal length test may miss);
* :class:`PriorBundleProblem`: the bundle with a Gaussian prior on chosen intrinsics
  (``--refine-intrinsics`` with a covariance, docs/methods/factorization.md "Rigs with known
  intrinsics"). The prior residual of camera ``c`` is ``r_c = s L_c (p_c - p0_c)`` over the
  parameters it constrains, ``L_c^T L_c = Sigma_c^-1`` (Cholesky of the inverse covariance),
  ``s`` the image sigma (pixels) that puts it on the unit-weight scale of the image residuals;
  its Jacobian ``s L_c`` is constant. It is added to the normal equations like the board prior
  of the rigorous mode, and counts in the redundancy.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._errors import DegenerateGeometryError, InputError
from ..geometry.homography import estimate_homographies
from ..models.camera import Camera
from ..optim.lm import SchurSystem
from .bundle import BundleProblem, BundleSolution, BundleState
from .multistart import focal_at_centre
from .principal_lines import FRONTO_PARALLEL_THRESHOLD, foreshortening

__all__ = ["KnownIntrinsics", "as_known_intrinsics", "register_intrinsics_reader", "PriorBundleProblem",
           "rescale_sigma0", "implied_focal", "check_intrinsics_fit", "check_pnp_fit", "FOCAL_FIT_FACTOR",
           "PNP_RMS_LIMIT"]

#: Known intrinsics are refused when their fx differs from the focal length their views imply
#: (:func:`implied_focal`) by more than this factor either way. Measured on 72 synthetic rigs
#: (``benchmarks/bench_known_intrinsics_fit.py``: 700-1000 px cameras, pinhole and opencv5,
#: 3/5/8 frames, tilts up to 10/25/45 degrees, 0.2/1 px noise), given fx / implied: the right
#: intrinsics 0.75-1.12 (one set of nearly fronto-parallel views: not determined, not checked),
#: fx x 0.8 0.59-0.90, x 1.2 0.90-1.34, x 2 1.52-2.24, x 0.5 0.36-0.56 (those two still calibrate,
#: at 8-15 times the noise), x 100 76-112 and x 0.01 0.009-0.54 (both ended in singular normal
#: equations; 3 of the 72 x 0.01 sets stay within 3x: :data:`PNP_RMS_LIMIT` catches them). 3
#: leaves a margin of 2.2x (above the worst right set) and 25x (below x 100) either way.
FOCAL_FIT_FACTOR = 3.0

#: Known intrinsics are refused when planar PnP with them leaves a reprojection RMS above this
#: (pixels, over the camera's views; :func:`check_pnp_fit`): 100 times a sub-pixel detector's
#: noise. It catches what the focal-length test cannot measure: fx x 0.01 with the distortion
#: of the right camera (its polynomial then acts at 100 times the radius, and the undistorted
#: points are no projective image of the board), where 3 of the 36 synthetic sets of the
#: measurement above implied a focal length only 0.34-0.54x off, and PnP left 89-119 px (all
#: x 0.01 sets: 17-170 px). The right intrinsics and x 0.8 / x 1.2 leave at most 1.5x / 6x the
#: pixel noise (0.2-1 px). x 100 fits to 1-7 px: this test alone does not see it.
PNP_RMS_LIMIT = 50.0

_READER: Callable[[str], KnownIntrinsics] | None = None


@dataclass
class KnownIntrinsics:
    """A camera's intrinsics calibrated beforehand.

    Attributes
    ----------
    camera
        The camera (model, parameters, image size in pixels).
    covariance
        (n, n) covariance of the parameters ``cov_names`` (units of the parameters squared,
        e.g. px^2 for fx), or None when the source has none (an OpenCV or Kalibr file).
    cov_names
        Parameter names of ``covariance``'s rows, in order.
    source
        Where the intrinsics came from (file name, or the type of the object), for the result.
    """

    camera: Camera
    covariance: np.ndarray | None = None
    cov_names: list[str] = field(default_factory=list)
    source: str = "Camera"

    def __post_init__(self) -> None:
        if self.covariance is not None:
            cov = np.asarray(self.covariance, dtype=np.float64)
            n = len(self.cov_names)
            unknown = [c for c in self.cov_names if c not in self.camera.param_names]
            if cov.shape != (n, n) or unknown or not np.all(np.isfinite(cov)):
                raise InputError(f"{self.source}: the intrinsics covariance does not match the camera's parameters"
                                 + (f" (unknown {', '.join(unknown)})" if unknown else f" (shape {cov.shape})"))
            self.covariance = 0.5 * (cov + cov.T)
            if n == 0:
                self.covariance = None

    def prior(self, names: Sequence[str]) -> tuple[list[str], np.ndarray] | None:
        """``(names with a prior, L)``: ``L^T L`` = inverse covariance of those parameters (the
        marginal of ``covariance``), or None without a covariance or a positive-definite one."""
        if self.covariance is None:
            return None
        keep = [n for n in names if n in self.cov_names]
        if not keep:
            return None
        idx = [self.cov_names.index(n) for n in keep]
        S = self.covariance[np.ix_(idx, idx)]
        try:
            L = np.linalg.cholesky(np.linalg.inv(S)).T  # upper: L^T L = S^-1
        except np.linalg.LinAlgError:
            return None
        if not np.all(np.isfinite(L)):
            return None
        return keep, L


def register_intrinsics_reader(reader: Callable[[str], KnownIntrinsics]) -> None:
    """Set the function that reads ``intrinsics=`` file names (done by :mod:`planecal.io.readers`)."""
    global _READER
    _READER = reader


def as_known_intrinsics(value, where: str) -> KnownIntrinsics:
    """A :class:`KnownIntrinsics` of a Camera, a calibration result, a rig camera or a file name.

    ``where`` names the camera in messages (``"intrinsics['left']"``).
    """
    if isinstance(value, KnownIntrinsics):
        return value
    if isinstance(value, Camera):
        return KnownIntrinsics(value, source="Camera")
    cam = getattr(value, "camera", None)
    if isinstance(cam, Camera) and hasattr(value, "free_names") and hasattr(value, "covariance"):
        cov = np.asarray(value.covariance, dtype=np.float64)
        names = list(value.free_names)
        ok = cov.shape == (len(names), len(names)) and np.all(np.isfinite(cov)) and np.any(cov)
        return KnownIntrinsics(cam, cov if ok else None, names if ok else [], type(value).__name__)
    if isinstance(value, str | os.PathLike):
        if _READER is None:  # planecal.calibrate_rig loads them; planecal.solvers.rig alone does not
            raise InputError(f"{where}: cannot read {value}: the file readers (planecal.io) are not loaded",
                             hint="call planecal.calibrate_rig, import planecal.io first, or pass "
                             "planecal.load_camera(path)")
        return _READER(os.fspath(value))
    raise InputError(f"{where}: expected a Camera, a calibration result or a camera file name, "
                     f"got {type(value).__name__}",
                     hint="give planecal.load_camera('camera.yml') or the file name")


def implied_focal(camera: Camera, obs) -> float:
    """The focal length (px) that the views of ``obs`` imply for ``camera``'s own principal point,
    aspect ratio, skew and distortion; NaN where they do not determine one.

    Every image point is unprojected with ``camera`` and scaled by its ``fx`` (the camera's
    undistorted pixels, centred on its principal point, square); a homography is fitted per view
    (normalised DLT + a few robust LM steps) and Zhang's constraints with the principal point
    known give the focal length by least squares over the views
    (:func:`~planecal.solvers.multistart.focal_at_centre`, one unknown). With the right intrinsics
    it is ``fx`` up to the noise; with ``fx`` off by a factor it is the true focal length, so the
    ratio measures the error. A fisheye's rays beyond 90 degrees from the optical axis (``z < 0``)
    take part too: ``(x/z, y/z)`` is where the line of the ray meets the image plane, which is what
    the board's homography predicts for a point behind the camera centre (the homography is
    projective, blind to the sign of ``z``; rays at exactly 90 degrees, infinite, are left out).
    Views with fewer than 6 unprojectable points, and nearly
    fronto-parallel ones (perspective foreshortening below
    :data:`~planecal.solvers.principal_lines.FRONTO_PARALLEL_THRESHOLD`, which do not determine a
    focal length), are left out; NaN when none is left.
    """
    obj, img, mask, _ = obs.padded(with_index=False)
    with np.errstate(all="ignore"):
        rays, ok = camera.unproject(img)
        und = camera.K[0, 0] * rays[..., :2] / rays[..., 2:3]
    m = mask & ok & np.all(np.isfinite(und), -1)
    use = m.sum(1) >= 6
    if not use.any():
        return float("nan")
    obj, und, m = obj[use], np.where(m[use][..., None], und[use], 0.0), m[use]
    H = estimate_homographies(obj[..., :2], und, m, max_iter=3,
                             names=[n for n, u in zip(obs.names, use) if u]).H
    fs = foreshortening(H, obj, m)
    keep = np.isfinite(fs) & (fs >= FRONTO_PARALLEL_THRESHOLD) & np.all(np.isfinite(H), (1, 2))
    if not keep.any():
        return float("nan")
    try:
        return focal_at_centre(H[keep], (0.0, 0.0), fix_aspect=True)[0]
    except DegenerateGeometryError:
        return float("nan")


def check_intrinsics_fit(known: KnownIntrinsics, obs, name: str) -> float:
    """Refuse intrinsics whose ``fx`` differs from :func:`implied_focal` by more than
    :data:`FOCAL_FIT_FACTOR`; returns the implied focal length (NaN: not determined, not checked).

    Raises
    ------
    InputError
        Naming the camera, the given and the implied focal length and their ratio.
    """
    fx = float(known.camera.K[0, 0])
    f = implied_focal(known.camera, obs)
    if np.isfinite(f) and f > 0 and not (1.0 / FOCAL_FIT_FACTOR <= fx / f <= FOCAL_FIT_FACTOR):
        raise InputError(
            f"the given intrinsics of camera {name!r} ({known.source}) do not fit its views: their focal length "
            f"fx = {fx:.4g} px is {fx / f:.3g} times the {f:.4g} px its views imply with their principal point and "
            f"distortion (more than {FOCAL_FIT_FACTOR:g}x off)",
            hint="check that the intrinsics belong to this camera, at this resolution and in pixels; or leave the "
                 "camera out of intrinsics= to calibrate it with the rig")
    return f


def check_pnp_fit(known: KnownIntrinsics, rms: float, name: str) -> None:
    """Refuse intrinsics with which planar PnP leaves an RMS ``rms`` (pixels, over the camera's
    views) above :data:`PNP_RMS_LIMIT`: an :class:`InputError` naming the camera."""
    if rms > PNP_RMS_LIMIT:
        raise InputError(
            f"the given intrinsics of camera {name!r} ({known.source}) do not fit its views: the board poses they "
            f"allow leave a reprojection RMS of {rms:.3g} px (more than {PNP_RMS_LIMIT:g} px)",
            hint="check that the intrinsics belong to this camera, at this resolution and in pixels; or leave the "
                 "camera out of intrinsics= to calibrate it with the rig")


class PriorBundleProblem(BundleProblem):
    """:class:`~planecal.solvers.bundle.BundleProblem` plus Gaussian priors on intrinsics.

    Parameters
    ----------
    *args, **kwargs
        Those of :class:`~planecal.solvers.bundle.BundleProblem`.
    priors
        Camera index -> ``(free-parameter positions, p0 values, L)``: the prior
        ``r = image_sigma * L (p[free positions] - p0)``; positions index the camera's full
        parameter vector and must be free.
    prior_sigma
        Image sigma ``s`` (pixels) of the unit-weight image residuals.
    """

    def __init__(self, *args, priors: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]],
                 prior_sigma: float, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if not prior_sigma > 0:
            raise InputError(f"the prior's image sigma must be positive, got {prior_sigma!r}")
        self.priors = {}
        n_prior = 0
        for c, (pos, p0, L) in priors.items():
            cb = self.cameras[c]
            pos = np.asarray(pos, dtype=np.int64)
            if not np.all(cb.free[pos]):
                raise InputError("a prior constrains a fixed parameter")
            cols = self.cam_cols[c][np.searchsorted(cb.free_idx, pos)]
            self.priors[c] = (pos, np.asarray(p0, dtype=np.float64), prior_sigma * np.asarray(L, dtype=np.float64),
                              cols)
            n_prior += len(pos)
        self.n_prior_rows = n_prior
        self.redundancy += n_prior

    def prior_residuals(self, s: BundleState) -> np.ndarray:
        """Stacked prior residuals of every camera (unit weight)."""
        out = [W @ (s.params[c][pos] - p0) for c, (pos, p0, W, _) in self.priors.items()]
        return np.concatenate(out) if out else np.zeros(0)

    def cost(self, s: BundleState) -> float:
        r = self.prior_residuals(s)
        return super().cost(s) + 0.5 * float(r @ r)

    def linearize(self, s: BundleState) -> SchurSystem:
        sys = super().linearize(s)
        for c, (pos, p0, W, cols) in self.priors.items():
            r = W @ (s.params[c][pos] - p0)
            sys.H_rr[np.ix_(cols, cols)] += W.T @ W
            sys.g_r[cols] += W.T @ r
            sys.cost += 0.5 * float(r @ r)
        return sys


def rescale_sigma0(sol: BundleSolution) -> BundleSolution:
    """``sigma0`` of a :class:`PriorBundleProblem` solution with the prior residuals counted
    (``solve_bundle`` sums the image residuals only); the covariances rescaled to match."""
    problem = sol.problem
    if not isinstance(problem, PriorBundleProblem) or sol.sigma0 <= 0:
        return sol
    rp = problem.prior_residuals(sol.state)
    sq = (sol.sigma0**2) * problem.redundancy + float(rp @ rp)
    s_new = float(np.sqrt(sq / problem.redundancy))
    f = (s_new / sol.sigma0) ** 2
    sol.sigma0 = s_new
    sol.cov_r = sol.cov_r * f
    if sol.cov_frames is not None:
        sol.cov_frames = sol.cov_frames * f
    return sol
