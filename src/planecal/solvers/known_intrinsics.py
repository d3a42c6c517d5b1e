"""Intrinsics calibrated beforehand, for :func:`planecal.solvers.rig.calibrate_rig` (``intrinsics=``).

* :class:`KnownIntrinsics`: a camera (any model) with, optionally, the covariance of the
  parameters its calibration estimated (pixels^2 etc., already scaled by that calibration's
  sigma0) and where it came from;
* :func:`as_known_intrinsics`: one from a :class:`~planecal.models.Camera`, a single-camera
  :class:`~planecal.solvers.results.CalibrationResult` or a rig camera (both carry their
  covariance), or a file name (read by the reader that :mod:`planecal.io` registers with
  :func:`register_intrinsics_reader` when it is imported: the solvers layer does not import
  the file formats above it);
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

from .._errors import InputError
from ..models.camera import Camera
from ..optim.lm import SchurSystem
from .bundle import BundleProblem, BundleSolution, BundleState

__all__ = ["KnownIntrinsics", "as_known_intrinsics", "register_intrinsics_reader", "PriorBundleProblem",
           "rescale_sigma0"]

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
