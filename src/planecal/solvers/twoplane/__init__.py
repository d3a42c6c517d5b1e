"""Implicit two-plane camera calibration (Wei & Ma 1994, PAMI 16(5), §§II-III; docs/methods/twoplane.md).

The camera is modelled without physical parameters by n-th order projective mappings
(n = 1, 2, 3) between the image and two calibration planes at known relative positions:

* back-projection ``A`` (image -> plane 1) and ``B`` (image -> plane 2): the line of sight of a
  pixel joins its two plane points (eqs. 5-8);
* projection ``Abar``, ``Bbar`` (plane -> image, eqs. 10-14) and the perspective centre;
* optionally the pinhole constraint ``B = C A`` with ``C`` a perspectivity (C1-C5 / C1p-C5p,
  eqs. 15-32, implemented coordinate-free), the centre by Lemma 3 (eqs. 33-37), the projection
  by one ``Bbar`` (eqs. 38-39) and, for n = 1, the camera matrix and ``K, R, t`` (Lemma 4).

Modules: :mod:`.mapping` (mappings, estimation, pole test, valid region), :mod:`.perspectivity`
(constraints, Lemma 3, Lemma 4), :mod:`.camera` (:class:`TwoPlaneCamera`, file format
``planecal-twoplane``), :mod:`.calibrate` (:func:`calibrate_twoplane`). Method page:
``docs/methods/twoplane.md``.
"""

from .calibrate import PhysicalParameters, TwoPlaneResult, calibrate_twoplane, saved_result, select_planes
from .camera import TWOPLANE_FORMAT, TWOPLANE_VERSION, TwoPlaneCamera
from .mapping import (
    MapFit,
    RationalMap,
    ValidRegion,
    check_no_pole,
    fit_rational_map,
    linear_rational_fit,
    min_points,
    monomial_exponents,
    monomials,
    n_monomials,
)
from .perspectivity import (
    CameraMatrix,
    PerspectivityCheck,
    ViewingMatrix,
    camera_matrix_lemma4,
    common_line,
    constraint_matrix,
    constraint_residuals,
    perspective_centre,
    perspectivity_basis,
    perspectivity_from_centre,
    planes_parallel,
    viewing_matrix,
)

__all__ = [
    "TWOPLANE_FORMAT",
    "TWOPLANE_VERSION",
    "CameraMatrix",
    "MapFit",
    "PerspectivityCheck",
    "PhysicalParameters",
    "RationalMap",
    "TwoPlaneCamera",
    "TwoPlaneResult",
    "ValidRegion",
    "ViewingMatrix",
    "calibrate_twoplane",
    "camera_matrix_lemma4",
    "check_no_pole",
    "common_line",
    "constraint_matrix",
    "constraint_residuals",
    "fit_rational_map",
    "linear_rational_fit",
    "min_points",
    "monomial_exponents",
    "monomials",
    "n_monomials",
    "perspective_centre",
    "perspectivity_basis",
    "perspectivity_from_centre",
    "planes_parallel",
    "saved_result",
    "select_planes",
    "viewing_matrix",
]
