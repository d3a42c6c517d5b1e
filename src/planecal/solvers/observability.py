"""Which camera parameters the views do not determine, and what to add.

docs/weak_data.md, "Observability". A calibration can converge and still leave a parameter
undetermined: its standard deviation is large against the range the parameter plausibly takes,
or it is nearly a linear combination of another (correlation near +-1). :func:`findings` names
each such parameter with advice on the views that would determine it; the results carry them
as ``warnings`` (:func:`~planecal.solvers.results.quality_warnings`), and ``strict=True``
(``--strict``) refuses the result (:func:`check_strict`, :class:`UndeterminedError`, exit 3).
One function for a single camera and for every camera of a rig.

Thresholds (each against a scale of the parameter itself):

* ``fx``, ``fy``: sigma above :data:`FOCAL_REL_STD` of the value (a good calibration: 0.1-1 %);
* ``cx``, ``cy``: sigma above :data:`PP_REL_STD` of the image width / height;
* ``skew``: sigma above :data:`SKEW_REL_STD` of ``fx``;
* the distortion terms: the standard deviation of the image position of the ray through the image
  corner farthest from the principal point, propagated from the terms' covariance, exceeds
  :data:`CORNER_PX` pixels (the distortion where it is largest and least constrained);
* two free parameters with ``|correlation| >`` :data:`CORRELATION_LIMIT`, except ``fx`` with
  ``fy`` (always strongly correlated: the views fix their ratio far better than their scale).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import DegenerateGeometryError

__all__ = ["Finding", "findings", "board_fraction", "check_strict", "UndeterminedError", "FOCAL_REL_STD", "PP_REL_STD",
           "SKEW_REL_STD", "CORNER_PX", "CORRELATION_LIMIT", "SMALL_BOARD_FRACTION"]

FOCAL_REL_STD = 0.05
PP_REL_STD = 0.03
SKEW_REL_STD = 0.01
CORNER_PX = 2.0
CORRELATION_LIMIT = 0.995
#: A board whose views span less than this fraction of the image diagonal (median over the views)
#: is small: the advice adds "a larger board".
SMALL_BOARD_FRACTION = 0.3

_ADVICE = {
    "focal": "add views tilted 20-45 degrees about both the horizontal and the vertical image axes",
    "cx": "add views tilted about the vertical image axis (the board turned left and right)",
    "cy": "add views tilted about the horizontal image axis (the board turned up and down)",
    "skew": "fix the skew at 0 (it is 0 for every modern sensor)",
    "distortion": "add views with the board near the image corners and edges",
}


class UndeterminedError(DegenerateGeometryError):
    """``strict=True``: the views leave a parameter undetermined (exit code 3, like a failed solve)."""

    exit_code = 3


@dataclass
class Finding:
    """A parameter the data do not determine: its name, the message (with advice)."""

    parameter: str
    message: str


def _corner_jacobian(camera, names: list[str]) -> np.ndarray:
    """(2, len(names)) derivative of the pixel of the ray through the image corner farthest from
    the principal point with respect to the distortion terms ``names`` (central differences)."""
    W, H = camera.image_size
    K = camera.K
    corners = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [-0.5, H - 0.5], [W - 0.5, H - 0.5]])
    far = corners[np.argmax(np.sum((corners - K[:2, 2]) ** 2, 1))]
    rays, ok = camera.unproject(far[None])
    lens = camera.lens
    J = np.full((2, len(names)), np.nan)
    if not ok.all():
        return J
    for k, n in enumerate(names):  # (a handful of terms, one ray)
        h = 1e-6 * max(1.0, abs(camera.params[lens.index(n)]))
        p1, p2 = camera.params.copy(), camera.params.copy()
        p1[lens.index(n)] += h
        p2[lens.index(n)] -= h
        with np.errstate(all="ignore"):
            J[:, k] = (lens.project(p1, rays)[0] - lens.project(p2, rays)[0]) / (2 * h)
    return J


def findings(camera, std: dict[str, float], covariance: np.ndarray | None = None,
             free_names: list[str] | None = None, *, board_fraction: float | None = None,
             where: str = "") -> list[Finding]:
    """The parameters of ``camera`` that the views do not determine (module docstring).

    Parameters
    ----------
    camera
        The calibrated :class:`~planecal.models.Camera`.
    std
        Standard deviation of every parameter by name (pixels for ``fx fy cx cy skew``; NaN or 0
        for fixed ones).
    covariance, free_names
        Covariance of the free parameters and their names (for the correlations); optional.
    board_fraction
        Median over the views of the board's image extent / the image diagonal; below
        :data:`SMALL_BOARD_FRACTION` the advice adds a larger board.
    where
        Prefix of every message (e.g. ``"camera 'left': "``).
    """
    out: list[Finding] = []
    W, H = camera.image_size
    K = camera.K
    small = board_fraction is not None and board_fraction < SMALL_BOARD_FRACTION
    bigger = (f", or a larger board (the board spans {board_fraction:.0%} of the image diagonal)" if small else "")

    def s(n):
        v = std.get(n)
        return float(v) if v is not None and np.isfinite(v) and v > 0 else None

    for n, f in (("fx", K[0, 0]), ("fy", K[1, 1])):
        sig = s(n)
        if sig is not None and f > 0 and sig > FOCAL_REL_STD * f:
            out.append(Finding(n, f"{where}{n} = {f:.4g} ± {sig:.3g} px is poorly determined "
                                  f"({sig / f:.0%} standard deviation): the estimate may be far from the truth; "
                                  f"{_ADVICE['focal']}{bigger}"))
    for n, val, side in (("cx", K[0, 2], W), ("cy", K[1, 2], H)):
        sig = s(n)
        if sig is not None and sig > PP_REL_STD * side:
            dim = "width" if n == "cx" else "height"
            out.append(Finding(n, f"{where}{n} = {val:.1f} ± {sig:.3g} px is not determined by the views "
                                  f"(standard deviation {sig / side:.1%} of the image {dim}): {_ADVICE[n]}{bigger}"))
    sig = s("skew")
    if sig is not None and sig > SKEW_REL_STD * K[0, 0]:
        out.append(Finding("skew", f"{where}skew ± {sig:.3g} px is not determined by the views: {_ADVICE['skew']}"))
    lens = camera.lens
    terms = [n for n in lens.distortion_names if s(n) is not None]
    if terms:  # the distortion where the image holds it largest: its standard deviation at the corner
        J = _corner_jacobian(camera, terms)
        if covariance is not None and free_names is not None and all(n in free_names for n in terms):
            ix = [free_names.index(n) for n in terms]
            C = np.asarray(covariance, dtype=np.float64)[np.ix_(ix, ix)]
        else:  # no covariance: the terms as if independent
            C = np.diag([s(n) ** 2 for n in terms])
        px = float(np.sqrt(max(np.trace(J @ C @ J.T), 0.0)))
        if np.isfinite(px) and px > CORNER_PX:
            shown = ", ".join(f"{n} = {camera.params[lens.index(n)]:.3g} ± {s(n):.2g}" for n in terms)
            out.append(Finding(",".join(terms), f"{where}the lens distortion is not determined by the views at the "
                                                f"image corners (standard deviation {px:.1f} px there; {shown}): "
                                                f"{_ADVICE['distortion']}{bigger}, or estimate fewer terms "
                                                "(distortion auto)"))
    if covariance is not None and free_names is not None and len(free_names) > 1:
        C = np.asarray(covariance, dtype=np.float64)
        d = np.sqrt(np.maximum(np.diag(C), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            R = C / np.outer(d, d)
        iu = np.triu_indices(len(free_names), 1)
        for i, j in zip(*iu):
            pair = {free_names[i], free_names[j]}
            if pair == {"fx", "fy"} or not np.isfinite(R[i, j]) or abs(R[i, j]) <= CORRELATION_LIMIT:
                continue
            a, b = free_names[i], free_names[j]
            kind = "distortion" if a in lens.distortion_names and b in lens.distortion_names else (
                "cx" if "cx" in pair else "cy" if "cy" in pair else "focal")
            out.append(Finding(f"{a},{b}", f"{where}{a} and {b} are not determined separately (correlation "
                                           f"{R[i, j]:+.4f}): {_ADVICE[kind]}{bigger}"))
    return out


def board_fraction(observations) -> float:
    """Median over the views of the diagonal of the image points' bounding box / the image diagonal."""
    W, H = observations.image_size
    views = [v for v in observations.views if len(v)]
    if not views:
        return float("nan")
    starts = np.cumsum([0] + [len(v) for v in views[:-1]])
    img = np.concatenate([v.image_points for v in views])
    ext = np.maximum.reduceat(img, starts) - np.minimum.reduceat(img, starts)
    return float(np.median(np.hypot(ext[:, 0], ext[:, 1])) / np.hypot(W, H))


def check_strict(found: list[Finding], strict: bool) -> None:
    """``strict``: refuse a result with findings (:class:`UndeterminedError`, naming them)."""
    if strict and found:
        names = ", ".join(dict.fromkeys(f.parameter for f in found))
        raise UndeterminedError(
            f"strict: the views do not determine {names} ({found[0].message}"
            + (f"; and {len(found) - 1} more" if len(found) > 1 else "") + ")",
            hint="add the views the message names, fix the parameter, or drop strict to accept the result "
                 "with its warnings",
        )
