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
  :data:`CORNER_PX` pixels (the distortion where it is largest and least constrained). Where the
  fitted distortion maps no ray onto that corner (the polynomial folds back inside the image, as
  an undetermined ``k3`` of either sign does in about half the noise draws of a weak set), the ray
  is the corner's pinhole direction ``K^-1 (u, v, 1)`` instead, and a standard deviation that
  cannot be evaluated at all counts as not determined (it was NaN and passed silently, so the
  warning came and went with the noise draw);
* two free parameters with ``|correlation| >`` :data:`CORRELATION_LIMIT`, except ``fx`` with
  ``fy`` (always strongly correlated: the views fix their ratio far better than their scale).

Besides the parameters, :func:`edge_on_warnings` names every view whose board is seen nearly
edge-on (its normal more than :data:`EDGE_ON_DEG` from the line of sight).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._errors import DegenerateGeometryError

__all__ = ["Finding", "findings", "board_fraction", "check_strict", "UndeterminedError", "FOCAL_REL_STD", "PP_REL_STD",
           "AUTO_DISTORTION_MODEL", "AUTO_FEWER",
           "SKEW_REL_STD", "CORNER_PX", "FIELD_HORIZON_DEG", "CORRELATION_LIMIT", "SMALL_BOARD_FRACTION", "EDGE_ON_DEG",
           "edge_on_views", "edge_on_warnings", "fold_warning"]

FOCAL_REL_STD = 0.05
PP_REL_STD = 0.03
#: The advice of :func:`findings` to estimate fewer distortion terms (``fewer``), by default.
AUTO_FEWER = "distortion auto"
#: The one model whose terms ``distortion="auto"`` chooses (:func:`~planecal.solvers.model_choice.choose_distortion`).
AUTO_DISTORTION_MODEL = "opencv5"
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


#: Rays farther off the axis than this (degrees) are outside the field that every lens is shown in: an image
#: corner beyond both this and the observed rays is black (the image circle of a 190-degree fisheye inside a
#: 16:9 sensor: corners 118 degrees off the axis, the lens sees 95), and the distortion is evaluated at the edge
#: of the field instead (:func:`_corner_jacobian`).
FIELD_HORIZON_DEG = 90.0


def _off_axis_deg(rays: np.ndarray) -> np.ndarray:
    r = np.asarray(rays, dtype=np.float64).reshape(-1, 3)
    return np.degrees(np.arctan2(np.hypot(r[:, 0], r[:, 1]), r[:, 2]))


def _corner_jacobian(camera, names: list[str], points: np.ndarray | None = None):
    """(2, len(names)) derivative of the pixel of the ray through the image corner farthest from
    the principal point with respect to the distortion terms ``names`` (the model's Jacobian), whether
    that ray is the corner's own (False when the camera maps no ray onto the corner, its distortion
    folding back inside the image: the pinhole ray ``K^-1 (u, v, 1)`` stands in), and the field limit
    (degrees off the axis) used instead of the corner, or None.

    The corner's ray is used when it lies within ``max(FIELD_HORIZON_DEG, the observed points' largest
    angle)`` of the axis; beyond, no view can put a board there, and the ray at that angle in the corner's
    direction (the edge of the field the views show) is used."""
    W, H = camera.image_size
    K = camera.K
    corners = np.array([[-0.5, -0.5], [W - 0.5, -0.5], [-0.5, H - 0.5], [W - 0.5, H - 0.5]])
    far = corners[np.argmax(np.sum((corners - K[:2, 2]) ** 2, 1))]
    rays, ok = camera.unproject(far[None])
    own = bool(ok.all() and np.all(np.isfinite(rays)))
    if not own:
        rays = np.linalg.solve(K, np.r_[far, 1.0])[None]
    edge = None
    limit = FIELD_HORIZON_DEG
    corner_deg = float(_off_axis_deg(rays)[0])
    if own and corner_deg > limit and points is not None and len(points):
        # (only a lens seeing beyond 90 degrees gets here: a perspective camera's rays never do, and its
        # calibration does not pay for unprojecting every point; the observed points farthest from the
        # principal point are those farthest off the axis)
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        r = np.hypot(pts[:, 0] - K[0, 2], pts[:, 1] - K[1, 2])
        far_pts = pts[np.argsort(r)[-64:]]
        seen, ok_p = camera.unproject(far_pts)
        seen = np.asarray(seen)[np.asarray(ok_p, dtype=bool)]
        if len(seen):
            limit = max(limit, float(np.nanmax(_off_axis_deg(seen))))
    if own and corner_deg > limit:
        phi = np.arctan2(rays[0, 1], rays[0, 0])
        t = np.radians(limit)
        rays = np.array([[np.sin(t) * np.cos(phi), np.sin(t) * np.sin(phi), np.cos(t)]])
        edge = limit
    lens = camera.lens
    # (the model's analytic Jacobian: a central difference with a step of 1e-6 crossed the fold of a
    # radial_correction k1p of 1e-8 px^-2, whose pixels are then NaN, and called every Tsai result's
    # distortion undetermined)
    with np.errstate(all="ignore"):
        _, Jp, _ = lens.project(camera.params, rays, jacobians=True)
    return np.asarray(Jp[0][:, [lens.index(n) for n in names]], dtype=np.float64), own, edge


def findings(camera, std: dict[str, float], covariance: np.ndarray | None = None,
             free_names: list[str] | None = None, *, board_fraction: float | None = None,
             where: str = "", fewer: str = AUTO_FEWER, points: np.ndarray | None = None,
             method: str = "bundle") -> list[Finding]:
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
    fewer
        How to estimate fewer distortion terms, in the advice (a rig has no ``distortion auto``), for
        ``method="bundle"``.
    method
        The method that calibrated: ``"bundle"`` (:func:`planecal.calibrate`'s default), ``"classic"``
        (its own terms, no ``distortion auto``: the advice names the estimated terms but the last) or
        ``"tsai"`` (one term, k1p, that it cannot drop: its centre search relies on it; the advice names
        ``method="classic"``, which takes the same known planes).
        The advice names only options the method accepts.
    points
        (N, 2) the observed image points: the distortion is evaluated at the farthest image corner unless
        its ray lies beyond both :data:`FIELD_HORIZON_DEG` and the observed rays (then at that edge of the
        field, and the advice names it instead of the corners).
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
        J, own, edge = _corner_jacobian(camera, terms, points)
        if covariance is not None and free_names is not None and all(n in free_names for n in terms):
            ix = [free_names.index(n) for n in terms]
            C = np.asarray(covariance, dtype=np.float64)[np.ix_(ix, ix)]
        else:  # no covariance: the terms as if independent
            C = np.diag([s(n) ** 2 for n in terms])
        with np.errstate(invalid="ignore", over="ignore"):
            px = float(np.sqrt(max(np.trace(J @ C @ J.T), 0.0))) if np.all(np.isfinite(J)) else float("nan")
        if not px <= CORNER_PX:  # (NaN too: a standard deviation that cannot be evaluated determines nothing)
            shown = ", ".join(f"{n} = {camera.params[lens.index(n)]:.3g} ± {s(n):.2g}" for n in terms)
            there = (f"standard deviation {px:.1f} px there" if np.isfinite(px) else
                     "its standard deviation there cannot be evaluated")
            if not own:
                there += ", at the corner's pinhole ray: the fitted distortion maps no ray onto the corner"
            place, add = "image corners", _ADVICE["distortion"]
            if edge is not None:  # (the corners lie outside the lens's field: no view can put a board there)
                place = f"edge of the lens's field ({edge:.0f} degrees off the axis; the image corners lie beyond it)"
                add = "add views with the board near the edge of the lens's field, as far off the axis as it sees"
            if method == "classic" or (fewer == AUTO_FEWER and lens.name != AUTO_DISTORTION_MODEL):
                # (distortion='auto' calibrates the opencv5 model only, by the bundle: kb4's k1..k4 and opencv12's
                # are OpenCV names too, and the advice named an option these models and --method classic refuse;
                # the estimated terms but the last, not the model with its last term fixed: model="opencv8"
                # alone estimates all six radial terms where k1, k4, k6 were asked for)
                less = terms[:-1]
                if ("p1" in less) != ("p2" in less):  # (the tangential pair goes together: omni's p1 was kept alone)
                    less = [t for t in less if t not in ("p1", "p2")]
                fewer = f'e.g. model="{lens.name}", distortion="{",".join(less) or "none"}"'
            if method == "tsai":  # (it refuses fix and distortion: its one term k1p finds its centre)
                other = ('or calibrate by the classic method (method="classic"), which can estimate fewer terms or '
                         "none (Tsai's method always estimates k1p: its centre search relies on it)")
            else:
                other = f"or estimate fewer terms ({fewer})"
            out.append(Finding(",".join(terms), f"{where}the lens distortion is not determined by the views at the "
                                                f"{place} ({there}; {shown}): {add}{bigger}, {other}"))
    if covariance is not None and free_names is not None and len(free_names) > 1:
        C = np.asarray(covariance, dtype=np.float64)
        d = np.sqrt(np.maximum(np.diag(C), 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            R = C / np.outer(d, d)
        iu = np.triu_indices(len(free_names), 1)
        pairs = [(int(i), int(j)) for i, j in zip(*iu) if {free_names[i], free_names[j]} != {"fx", "fy"}
                 and np.isfinite(R[i, j]) and abs(R[i, j]) > CORRELATION_LIMIT]
        # one finding per group of parameters linked by such pairs: a degenerate model (omni's xi with the focal
        # length on a narrow lens) gave 20 warnings, one per pair of its 7 parameters
        group = list(range(len(free_names)))

        def root(k):
            while group[k] != k:
                k = group[k]
            return k

        for i, j in pairs:
            group[root(j)] = root(i)
        for g in dict.fromkeys(root(i) for i, _ in pairs):
            mine = [(i, j) for i, j in pairs if root(i) == g]
            members = [free_names[k] for k in sorted({k for ij in mine for k in ij})]
            kinds = set()
            for i, j in mine:
                a, b = free_names[i], free_names[j]
                kinds.add("distortion" if a in lens.distortion_names and b in lens.distortion_names else (
                    "cx" if "cx" in (a, b) else "cy" if "cy" in (a, b) else "focal"))
            advice = "; ".join(_ADVICE[k] for k in ("focal", "cx", "cy", "distortion") if k in kinds)
            if len(mine) == 1:
                (i, j), = mine
                text = f"{free_names[i]} and {free_names[j]} are not determined separately (correlation {R[i, j]:+.4f})"
            else:
                i, j = max(mine, key=lambda ij: abs(R[ij]))
                text = (f"{', '.join(members[:-1])} and {members[-1]} are not determined separately ({len(mine)} of "
                        f"their pairs correlated beyond ±{CORRELATION_LIMIT:g}, up to {free_names[i]} with "
                        f"{free_names[j]} at {R[i, j]:+.4f})")
            out.append(Finding(",".join(members), f"{where}{text}: {advice}{bigger}"))
    return out


#: The views reach the fold of a perspective camera's distortion (:func:`fold_warning`) when their farthest
#: point lies within this fraction of the fold's radius (distorted, normalised by the focal length).
FOLD_REACH = 0.9


def fold_warning(camera, points: np.ndarray | None = None, where: str = "") -> str | None:
    """A warning when ``camera`` (a perspective model) maps no ray onto part of its image (None if it
    maps a ray onto all of it; :func:`planecal.models.convert.unprojectable`).

    Such a camera's fitted distortion folds before the image border: no ray reaches the pixels beyond
    the fold and the rays just inside are imaged twice, so it cannot undistort, rectify or export
    those pixels (``planecal undistort``, ``rectify`` and the pinhole-view exports refuse it). Two
    causes, told apart by the observed image ``points`` (N, 2): views that end short of the fold (the
    polynomial is free to turn there: add views near the corners, or fewer terms), or views that
    reach it (the lens is wider than the model describes: OpenCV's fisheye set as opencv5, 18 % of
    its image without a ray on the 41 x 41 lattice; a wide-angle model). Not a finding of ``strict``:
    no parameter is undetermined, the model does not fit (as a reprojection RMS far above the noise).
    Distances are distorted radii from the principal point in units of the focal length.
    """
    from ..models.convert import unprojectable

    grid = 41
    bad = unprojectable(camera, grid)
    if not len(bad):
        return None
    K = camera.K
    radius = lambda uv: np.hypot((uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1])  # noqa: E731
    fold = float(radius(bad).min())
    share = f"{len(bad) / grid**2:.0%}" if len(bad) / grid**2 >= 0.005 else "under 1 %"
    text = (f"{where}the fitted distortion of the {camera.model} camera folds inside the image: it maps no ray "
            f"onto {share} of the image (beyond about {fold:.2f} focal lengths from the principal point), so "
            "those pixels cannot be undistorted, rectified or exported to formats that hold a pinhole view")
    pts = None if points is None else np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts is not None and len(pts):
        lost = int(np.count_nonzero(~camera.unproject(pts)[1]))
        reach = float(radius(pts).max())
        if lost or reach >= FOLD_REACH * fold:
            own = f", and {lost} of the calibration points {'lies' if lost == 1 else 'lie'} beyond it" if lost else ""
            return (text + f"; the views reach the fold (out to {reach:.2f}{own}): the lens is wider than the "
                    f"{camera.model} model describes; calibrate it with a wide-angle model (model='kb4', or "
                    "model='auto')")
        return (text + f"; the views end short of it (out to {reach:.2f}): add views near the image corners and "
                "edges, or estimate fewer distortion terms")
    return text


#: A view whose board normal makes more than this angle (degrees) with the line of sight to the
#: board's centre is seen nearly edge-on (:func:`edge_on_warnings`). At 85 degrees the board's
#: image is foreshortened to cos 85 = 8.7 % of its width across (a 9 x 6 board of 25 mm filling
#: 290 px at 0.5 m: a band about 25 px wide), at 89.9 degrees to a line (0.25 px RMS across, the
#: noise of the corners): corners are not detected reliably that obliquely, and the view adds next
#: to nothing but looks like one more view. Views of a calibration are tilted 20-45 degrees.
EDGE_ON_DEG = 85.0


def edge_on_views(R: np.ndarray, t: np.ndarray, views) -> tuple[np.ndarray, np.ndarray]:
    """Viewing angle and image thickness of every view.

    Parameters
    ----------
    R, t
        (V, 3, 3), (V, 3): ``cam_from_board`` of each view (board units).
    views
        The V :class:`~planecal.observations.View` (board points in ``Z = 0``, pixels).

    Returns
    -------
    angle, thickness
        (V,) the angle (degrees, 0-90) between the board normal and the line of sight to the
        centroid of the view's board points, and the RMS distance (pixels) of the view's image
        points from their principal line (the smaller singular value of the centred image
        points over sqrt(N)).
    """
    R = np.asarray(R, dtype=np.float64).reshape(-1, 3, 3)
    t = np.asarray(t, dtype=np.float64).reshape(-1, 3)
    sizes = np.array([len(v) for v in views], dtype=np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    obj = np.concatenate([v.object_points for v in views])
    img = np.concatenate([v.image_points for v in views])
    centre = np.add.reduceat(obj, starts) / sizes[:, None]
    c_cam = np.einsum("vij,vj->vi", R, centre) + t
    cos = np.abs(np.einsum("vi,vi->v", R[:, :, 2], c_cam)) / np.maximum(np.linalg.norm(c_cam, axis=1), 1e-300)
    angle = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    d = img - np.repeat(np.add.reduceat(img, starts) / sizes[:, None], sizes, axis=0)
    sxx, syy, sxy = (np.add.reduceat(a, starts) / sizes for a in (d[:, 0] ** 2, d[:, 1] ** 2, d[:, 0] * d[:, 1]))
    half = 0.5 * (sxx + syy)
    lmin = np.maximum(half - np.sqrt((0.5 * (sxx - syy)) ** 2 + sxy**2), 0.0)
    return angle, np.sqrt(lmin)


def edge_on_warnings(R: np.ndarray, t: np.ndarray, views, where: str = "") -> list[str]:
    """One warning per view seen more than :data:`EDGE_ON_DEG` from face-on (:func:`edge_on_views`),
    naming the view and what to do; ``where`` prefixes each (e.g. ``"camera 'left': "``)."""
    if not len(views):
        return []
    angle, thick = edge_on_views(R, t, views)
    return [f"{where}view {v.name!r} shows the board nearly edge-on (its normal {a:.1f}° from the line of sight, "
            f"more than {EDGE_ON_DEG:g}°; its image is a band {th:.2g} px thick across): its corners cannot be "
            "measured reliably and it adds next to nothing to the calibration; drop the view, or retake it with the "
            "board tilted 20-45° towards the camera"
            for v, a, th in zip(views, angle.tolist(), thick.tolist()) if a > EDGE_ON_DEG]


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
