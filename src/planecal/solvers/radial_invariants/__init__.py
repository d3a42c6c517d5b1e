"""Explicit radial-distortion correction by projective invariants (Wei & Ma 1994, §IV).

docs/methods/radial_invariants.md steps A-D; model docs/conventions.md §5.4 (pure radial correction in the
frame buffer about a distortion centre ``(u0~, v0~)``, coefficient ``k1'`` in px^-2 and scale
factor ``k = d_x/d_y``). No pose, focal length or plane position is needed: any set of images of
a grid works, its rows and columns being the collinear sets.

**Step A, distortion centre (eqs. 40-43).** Four collinear world points at positions
``t1 < t2 < t3 < t4`` have the cross ratio ``c = (t3 - t1)(t4 - t2)/((t4 - t3)(t2 - t1))``; the
pencil of their distorted images seen from the centre has the same cross ratio::

    F = c - f13 f24/(f34 f12) = 0,   f_ij = (u_j - u0~)(v_i - v0~) - (u_i - u0~)(v_j - v0~)  (eq. 43)

``f_ij`` is affine in the centre (``d f_ij/d u0~ = v_j - v_i``, ``d f_ij/d v0~ = u_i - u_j``), so
each quadruple constrains the centre to the conic ``R = c f34 f12 - f13 f24 = 0`` through its
four points. Two residuals are offered: the paper's ``F`` (``centre_residual="paper"``) and the
default ``"sampson"``: ``R / |grad_p R|``, the conic residual divided by its gradient with
respect to the eight image coordinates (a first-order pixel distance; weights recomputed
between passes until the centre moves less than 1e-9 px). The Sampson form weighs each
quadruple by its sensitivity to pixel noise, so quadruples on lines near the centre (where all
``f_ij -> 0``) no longer dominate, and its RMS is in pixels. Both vanish at the true centre.
Solved by Levenberg-Marquardt from the frame centre with analytic derivatives. Without
distortion ``F = 0`` for any centre: the 2x2 normal matrix is singular and the centre is
reported as undetermined (``centre_determined = False``, centre kept at the start) instead of
returning an arbitrary point.

**Step B, k1' and k (eqs. 44-47).** With ``du = u - u0~``, ``dv = v - v0~`` the corrected points
``ubar = u + k1' du (k^2 du^2 + dv^2)``, ``vbar = v + k1' dv (k^2 du^2 + dv^2)`` (eqs. 48-49) of
three collinear world points must be collinear (eq. 46)::

    F = (ubar3 - ubar1)(vbar2 - vbar1) - (ubar2 - ubar1)(vbar3 - vbar1) = 0

normalised by ``|pbar3 - pbar1|`` (the pixel distance of ``pbar2`` from the chord). Gauss-Newton
/ LM from ``(k1', k) = (0, 1)``: at ``k1' = 0``, ``dF/dk = 0`` and the first step updates ``k1'``
alone (eq. 47, the paper's special first step). ``parametrisation="alpha-beta"`` solves instead
for ``alpha = k1' k^2``, ``beta = k1'``, in which the corrected points are linear and no special
step is needed; ``k = sqrt(alpha/beta)``.

**Step C (eqs. 48-49):** :meth:`RadialCorrection.correct`. **Step D (C'M-matrix):**
:func:`cm_matrix` runs the M-matrix (docs/methods/baselines.md §B4) on the corrected points.

**Extension (docs/methods/radial_invariants.md §6, not in the paper):** ``refine=True``
re-estimates ``(u0~, v0~, k1', k)``
jointly over the Sampson cross-ratio residuals and the collinearity residuals.

Modules: :mod:`.lines` (collinear sets, quadruples, triplets), :mod:`.centre` (step A),
:mod:`.coefficients` (step B), :mod:`.correction` (step C, :class:`RadialCorrection` and
:func:`estimate_radial_correction`), :mod:`.cmmatrix` (step D).
"""


from .centre import CentreFit, cross_ratio_residuals, estimate_distortion_centre
from .cmmatrix import CMMatrixResult, CorrectedPosedCamera, cm_matrix
from .coefficients import KFit, collinearity_residuals, estimate_k1_k
from .coefficients import _alpha_beta_residuals as _alpha_beta_residuals  # (used by the tests)
from .correction import (
    RADIAL_FORMAT,
    RADIAL_VERSION,
    RadialCorrection,
    RadialDiagnostics,
    estimate_radial_correction,
    line_bending,
)
from .correction import _joint_fun as _joint_fun  # (used by the tests)
from .lines import CollinearSet, grid_lines, quadruples, triplets

__all__ = [
    "CollinearSet",
    "CentreFit",
    "KFit",
    "grid_lines",
    "RadialCorrection",
    "RadialDiagnostics",
    "estimate_radial_correction",
    "estimate_distortion_centre",
    "estimate_k1_k",
    "line_bending",
    "cross_ratio_residuals",
    "collinearity_residuals",
    "quadruples",
    "triplets",
    "cm_matrix",
    "CMMatrixResult",
    "CorrectedPosedCamera",
    "RADIAL_FORMAT",
    "RADIAL_VERSION",
]
