"""Step D: the C'M-matrix, the M-matrix on radially corrected points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..._perf import single_threaded_blas
from ...geometry.pose import Pose
from ...models import radial_correction as _radial_correction  # noqa: F401  (registers the model)
from ...models.camera import Camera
from ...observations import Observations
from ..mmatrix import CLOSED_FORM, MMatrixEstimate, estimate_mmatrix, known_plane_points, linear_result
from ..results import CalibrationResult
from .correction import RadialCorrection


@dataclass
class CorrectedPosedCamera:
    """A pinhole camera on radially corrected pixels, with a pose: the C'M-matrix camera.

    Implements :class:`~planecal.models.LineOfSight`: :meth:`rays` and :meth:`project_world`.

    Attributes
    ----------
    correction
        The explicit radial correction applied to the measured pixels first.
    camera
        Pinhole intrinsics on the corrected pixels.
    cam_from_world
        Camera pose.
    """

    correction: RadialCorrection
    camera: Camera
    cam_from_world: Pose

    def rays(self, pixels):
        """Lines of sight ``(origins, unit directions, valid)`` in the world frame of pixels ``(..., 2)``."""
        ideal = self.correction.correct(pixels)
        d_cam, valid = self.camera.backproject(ideal)
        R, t = self.cam_from_world.R, self.cam_from_world.t
        d = d_cam @ R
        origin = np.broadcast_to(-R.T @ t, d.shape).copy()
        return origin, d, valid

    def project_world(self, points):
        """Measured (distorted) pixels ``(..., 2)`` of world points ``(..., 3)``."""
        ideal = self.camera.project(self.cam_from_world.apply(points))
        m, _ = self.correction.distort(ideal)
        return m


@dataclass
class CMMatrixResult:
    """Outcome of :func:`cm_matrix`.

    Attributes
    ----------
    correction
        The radial correction used.
    mmatrix
        The M-matrix estimate on the corrected points.
    result
        :class:`CalibrationResult` (``method="cm-matrix"``): ``camera`` is the pinhole camera
        of the *corrected* pixels; residuals, ``rms`` and ``per_view_rms`` are in measured
        pixels (``distort(project(X)) - m``); ``options["radial_correction"]`` holds the
        correction, so the file is self-contained.
    """

    correction: RadialCorrection
    mmatrix: MMatrixEstimate
    result: CalibrationResult

    def posed_camera(self) -> CorrectedPosedCamera:
        return CorrectedPosedCamera(self.correction, self.result.camera, self.result.cam_from_world)


@single_threaded_blas
def cm_matrix(observations: Observations, correction: RadialCorrection) -> CMMatrixResult:
    """C'M-matrix: the M-matrix (docs/methods/baselines.md §B4) on radially corrected points
    (docs/methods/radial_invariants.md §5).

    Parameters
    ----------
    observations
        Views with known plane transforms (``world_from_board``), not all coplanar.
    correction
        From :func:`estimate_radial_correction` (possibly on other images).

    Raises
    ------
    InputError
        Unknown plane transforms, coplanar points, too few points.
    """
    world = known_plane_points(observations, "the C'M-matrix method")
    corrected = [correction.correct(v.image_points) for v in observations.views]
    est = estimate_mmatrix(np.concatenate(world), np.concatenate(corrected))
    cam = Camera("pinhole", [est.alpha_u, est.alpha_v, est.u0, est.v0, 0.0], observations.image_size)
    pose = est.cam_from_world
    res = []
    for v, X in zip(observations.views, world):
        m, _ = correction.distort(cam.project(pose.apply(X)))
        res.append(m - v.image_points)
    result = linear_result(
        observations,
        cam,
        pose,
        res,
        method="cm-matrix",
        n_unknowns=10,
        init={"mmatrix": est.to_dict()},
        options={
            "std": "not available: the M-matrix is a linear closed form (NaN)",
            "estimated_by": dict(CLOSED_FORM),
            "image_points": "the camera applies to pixels corrected by radial_correction (eqs. 48-49)",
            "radial_correction": correction.to_dict(),
        },
    )
    return CMMatrixResult(correction, est, result)
