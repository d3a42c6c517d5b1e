"""The figures of the HTML report, drawn with matplotlib and returned as inline SVG text.

Every function takes plain arrays (no result object), draws one :class:`matplotlib.figure.Figure`
(no pyplot, no global state) and returns the SVG markup (:func:`svg`). Dense data are aggregated
so that a figure stays small for thousands of views: residual vectors beyond
:data:`MAX_ARROWS` become per-cell mean vectors, observation points beyond :data:`MAX_POINTS`
a count map. Every text is drawn as written (mathtext off: a name holding ``$`` stays as it is).
Conventions: pixel (0, 0) is the centre of the top-left pixel, the image is drawn
with v downwards; lengths in board units.
"""

from __future__ import annotations

import functools
import io
import itertools
import re

import numpy as np

from .._errors import PlanecalError

__all__ = ["MissingDependencyError", "require_matplotlib", "svg", "MAX_ARROWS", "MAX_POINTS"]

MAX_ARROWS = 2500
"""Residual vectors drawn one by one up to this count; beyond, mean vectors per image cell."""
MAX_POINTS = 20000
"""Observation points drawn one by one up to this count; beyond, only the count map."""
MAX_BARS = 150
"""Bars drawn one by one up to this count; beyond, one filled step curve."""
MAX_OVERLAY = 3000
"""Observed points drawn over a map (evenly subsampled beyond this count)."""
MAX_BOARDS_3D = 150
"""Board outlines drawn in 3-D (evenly subsampled beyond this count)."""
MAX_OUTLINES = 60
"""Board outlines drawn on the coverage map, for up to this many views (none beyond: callers with more
views need not compute them)."""

_COUNTER = itertools.count()


class MissingDependencyError(PlanecalError):
    """An optional dependency of the feature is not installed."""


def require_matplotlib():
    """Import matplotlib (the ``report`` extra) or raise a one-line :class:`MissingDependencyError`."""
    try:
        import matplotlib
        from matplotlib.figure import Figure  # noqa: F401
    except ImportError:
        raise MissingDependencyError(
            "the HTML report and the diff map need matplotlib (planecal's 'report' extra), which is not installed",
            hint="pip install 'planecal[report]'",
        ) from None
    return matplotlib


def _literal_text(draw):
    """Run the figure function ``draw`` with matplotlib's mathtext off: every text of a figure (view,
    frame, camera and file names among them) is drawn as written, so ``take$1_$2.jpg`` is neither
    typeset as maths nor a parse error. planecal's own labels use no mathtext."""

    @functools.wraps(draw)
    def wrapper(*args, **kwargs):
        matplotlib = require_matplotlib()
        with matplotlib.rc_context({"text.parse_math": False}):  # (tick labels are made while saving, inside)
            return draw(*args, **kwargs)

    return wrapper


def _figure(w: float, h: float):
    from matplotlib.figure import Figure

    return Figure(figsize=(w, h), dpi=100, layout="constrained")


def svg(fig) -> str:
    """The figure as inline ``<svg>`` markup (fonts as text, ids unique within the page)."""
    matplotlib = require_matplotlib()
    buf = io.StringIO()
    with matplotlib.rc_context({"svg.fonttype": "none", "svg.hashsalt": f"planecal-{next(_COUNTER)}"}):
        fig.savefig(buf, format="svg", metadata={"Date": None, "Creator": None})
    text = buf.getvalue()
    text = text[text.index("<svg"):]
    return re.sub(r"<metadata>.*?</metadata>", "", text, flags=re.S)


def _image_axes(ax, image_size, title: str | None = None) -> None:
    W, H = image_size
    ax.set_xlim(-0.5, W - 0.5)
    ax.set_ylim(H - 0.5, -0.5)
    ax.set_aspect("equal")
    ax.set_xlabel("u [px]")
    ax.set_ylabel("v [px]")
    ax.add_patch(_rect(image_size))
    if title:
        ax.set_title(title, fontsize=10)


def _rect(image_size):
    from matplotlib.patches import Rectangle

    W, H = image_size
    return Rectangle((-0.5, -0.5), W, H, fill=False, lw=0.8, ec="0.3")


def _arrow_scale(res: np.ndarray, image_size) -> float:
    """Arrow magnification: the 95th-percentile residual drawn as 4 % of the image width."""
    n = np.linalg.norm(res, axis=-1) if len(res) else np.zeros(1)
    p95 = float(np.percentile(n, 95)) if len(n) else 0.0
    return 0.04 * max(image_size) / p95 if p95 > 0 else 1.0


@_literal_text
def bars(labels, values, *, ylabel: str, title: str, highlight: int = 5, width: float = 9.0) -> str:
    """Bar chart of ``values`` (e.g. per-view RMS) with the ``highlight`` largest named and coloured."""
    values = np.asarray(values, dtype=np.float64)
    n = len(values)
    fig = _figure(width, 3.2)
    ax = fig.add_subplot()
    worst = set(np.argsort(-np.nan_to_num(values, nan=-1))[: min(highlight, n)].tolist())
    if n <= MAX_BARS:
        colors = ["tab:red" if i in worst else "tab:blue" for i in range(n)]
        ax.bar(np.arange(n), values, color=colors, width=0.8)
    else:  # one artist for many bars
        x = np.arange(n)
        ax.fill_between(x, 0, np.nan_to_num(values), step="mid", color="tab:blue", lw=0, rasterized=True)
        w = sorted(worst)
        ax.plot(w, values[w], "v", color="tab:red", ms=4)
    if n <= 40:
        ax.set_xticks(np.arange(n), [str(s) for s in labels], rotation=60, ha="right", fontsize=7)
    else:
        ax.set_xlabel(f"{n} entries in order; the {len(worst)} largest in red and named")
        for i in sorted(worst):
            ax.annotate(str(labels[i]), (i, values[i]), textcoords="offset points", xytext=(0, 3), ha="center",
                        fontsize=7, color="tab:red")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    return svg(fig)


@_literal_text
def correlation(names, cov, *, title: str) -> str:
    """Correlation matrix of the estimated parameters (colour and, for few parameters, the values)."""
    cov = np.asarray(cov, dtype=np.float64)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / np.outer(sd, sd)
    n = len(names)
    size = 2.5 + 0.35 * n
    fig = _figure(size + 1.0, size)
    ax = fig.add_subplot()
    im = ax.imshow(corr, cmap="RdBu_r", vmin=-1, vmax=1)
    ax.set_xticks(range(n), names, rotation=90, fontsize=8)
    ax.set_yticks(range(n), names, fontsize=8)
    if n <= 14:
        for i, j in itertools.product(range(n), range(n)):
            if np.isfinite(corr[i, j]):
                ax.text(j, i, f"{corr[i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="w" if abs(corr[i, j]) > 0.6 else "k")
    fig.colorbar(im, ax=ax, shrink=0.8, label="correlation")
    ax.set_title(title, fontsize=10)
    return svg(fig)


@_literal_text
def residual_views(views, image_size, *, title: str) -> str:
    """Residual vectors of a few views, one small panel each.

    ``views``: list of ``(name, image points (N, 2), residuals (N, 2), rms)``.
    """
    k = len(views)
    cols = min(3, k)
    rows = -(-k // cols)
    W, H = image_size
    pw = 3.4
    fig = _figure(pw * cols, pw * rows * H / W + 0.6 * rows)
    allres = np.concatenate([v[2] for v in views]) if views else np.zeros((0, 2))
    scale = _arrow_scale(allres, image_size)
    for i, (name, pts, res, rms) in enumerate(views):
        ax = fig.add_subplot(rows, cols, i + 1)
        _image_axes(ax, image_size, f"{name}: RMS {rms:.3f} px")
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color="0.5", rasterized=len(pts) > 500)
        ax.quiver(pts[:, 0], pts[:, 1], res[:, 0] * scale, res[:, 1] * scale, angles="xy", scale_units="xy",
                  scale=1.0, color="tab:red", width=0.004, rasterized=len(pts) > 500)
        ax.tick_params(labelsize=6)
        ax.xaxis.label.set_size(7)
        ax.yaxis.label.set_size(7)
    fig.suptitle(f"{title} (arrows magnified {scale:.3g} x)", fontsize=10)
    return svg(fig)


def _cell_means(pts, vals, image_size, n_cells: int = 24):
    W, H = image_size
    nx = n_cells
    ny = max(2, int(round(n_cells * H / W)))
    ix = np.clip((pts[:, 0] + 0.5) / W * nx, 0, nx - 1e-9).astype(int)
    iy = np.clip((pts[:, 1] + 0.5) / H * ny, 0, ny - 1e-9).astype(int)
    cell = iy * nx + ix
    cnt = np.bincount(cell, minlength=nx * ny).astype(float)
    out = [np.bincount(cell, weights=vals[:, j], minlength=nx * ny) for j in range(vals.shape[1])]
    with np.errstate(invalid="ignore", divide="ignore"):
        means = (np.stack(out, -1) if out else np.zeros((nx * ny, 0))) / cnt[:, None]
    cu = (np.arange(nx) + 0.5) * W / nx - 0.5
    cv = (np.arange(ny) + 0.5) * H / ny - 0.5
    U, V = np.meshgrid(cu, cv)
    return U.ravel(), V.ravel(), means, cnt, (nx, ny)


@_literal_text
def residuals_pooled(pts, res, image_size, *, title: str) -> str:
    """All residual vectors at their image positions; beyond :data:`MAX_ARROWS`, per-cell means
    over an RMS map."""
    W, H = image_size
    fig = _figure(7.5, 7.5 * H / W + 0.6)
    ax = fig.add_subplot()
    if len(pts) <= MAX_ARROWS:
        scale = _arrow_scale(res, image_size)
        _image_axes(ax, image_size, f"{title}: {len(pts)} residuals, magnified {scale:.3g} x")
        ax.quiver(pts[:, 0], pts[:, 1], res[:, 0] * scale, res[:, 1] * scale, angles="xy", scale_units="xy",
                  scale=1.0, color="tab:red", width=0.002, rasterized=len(pts) > 1000)
    else:
        U, V, means, cnt, (nx, ny) = _cell_means(pts, np.column_stack([res, np.sum(res * res, 1)]), image_size)
        rms = np.sqrt(means[:, 2]).reshape(ny, nx)
        im = ax.imshow(rms, extent=(-0.5, W - 0.5, H - 0.5, -0.5), cmap="viridis", interpolation="nearest")
        fig.colorbar(im, ax=ax, shrink=0.8, label="RMS residual in the cell [px]")
        ok = cnt > 0
        scale = _arrow_scale(means[ok, :2], image_size) * 0.5
        _image_axes(ax, image_size, f"{title}: {len(pts)} residuals, mean vector per cell magnified {scale:.3g} x")
        ax.quiver(U[ok], V[ok], means[ok, 0] * scale, means[ok, 1] * scale, angles="xy", scale_units="xy",
                  scale=1.0, color="w", width=0.003)
    return svg(fig)


@_literal_text
def histogram(res, sigma0: float, *, title: str) -> str:
    """Histograms of the u and v residuals with the fitted normal density (and N(0, sigma0))."""
    res = np.asarray(res, dtype=np.float64)
    fig = _figure(9.0, 3.2)
    for j, axis in enumerate("uv"):
        ax = fig.add_subplot(1, 2, j + 1)
        x = res[:, j]
        mu, sd = float(np.mean(x)), float(np.std(x))
        bins = int(np.clip(np.sqrt(len(x)), 10, 80))
        ax.hist(x, bins=bins, density=True, color="tab:blue", alpha=0.6, label=f"{len(x)} residuals")
        lim = max(4 * sd, float(np.max(np.abs(x))) if len(x) else 1.0)
        t = np.linspace(-lim, lim, 300)
        if sd > 0:
            ax.plot(t, np.exp(-0.5 * ((t - mu) / sd) ** 2) / (sd * np.sqrt(2 * np.pi)), "k-",
                    label=f"fitted normal: mean {mu:.3g}, sd {sd:.3g}")
        if np.isfinite(sigma0) and sigma0 > 0:
            ax.plot(t, np.exp(-0.5 * (t / sigma0) ** 2) / (sigma0 * np.sqrt(2 * np.pi)), "r--",
                    label=f"N(0, sigma0 = {sigma0:.3g})")
        ax.set_xlabel(f"{axis} residual [px]")
        ax.set_ylabel("density")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return svg(fig)


@_literal_text
def coverage(pts, image_size, *, title: str, outlines=None) -> str:
    """Where the observations fall in the image: a count map per cell, the points themselves
    (up to :data:`MAX_POINTS`) and, if given, the outline of each view's board (few views)."""
    W, H = image_size
    fig = _figure(7.5, 7.5 * H / W + 0.6)
    ax = fig.add_subplot()
    U, V, _, cnt, (nx, ny) = _cell_means(pts, np.zeros((len(pts), 0)), image_size, n_cells=16)
    frac = float(np.mean(cnt > 0))
    im = ax.imshow(cnt.reshape(ny, nx), extent=(-0.5, W - 0.5, H - 0.5, -0.5), cmap="Greens",
                   interpolation="nearest", vmin=0)
    fig.colorbar(im, ax=ax, shrink=0.8, label="observed points per cell")
    _image_axes(ax, image_size, f"{title}: {len(pts)} points, {frac:.0%} of the {nx} x {ny} cells observed")
    if outlines is not None and len(outlines) <= MAX_OUTLINES:
        from matplotlib.collections import LineCollection

        ax.add_collection(LineCollection([np.vstack([o, o[:1]]) for o in outlines], lw=0.6, color="tab:blue"))
    if len(pts) <= MAX_POINTS:
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.2, color="k", rasterized=len(pts) > 1000)
    return svg(fig)


@_literal_text
def vector_field(grid, vec, image_size, *, title: str, label: str) -> str:
    """A vector field over a pixel grid (e.g. the distortion): magnitude map, contours and arrows.

    ``grid`` (ny, nx, 2) pixels, ``vec`` (ny, nx, 2) vectors in pixels.
    """
    W, H = image_size
    mag = np.linalg.norm(vec, axis=-1)
    fig = _figure(7.5, 7.5 * H / W + 0.6)
    ax = fig.add_subplot()
    finite = np.isfinite(mag)
    im = ax.imshow(mag, extent=(-0.5, W - 0.5, H - 0.5, -0.5), cmap="magma", interpolation="bilinear")
    fig.colorbar(im, ax=ax, shrink=0.8, label=label)
    if finite.sum() > 4 and np.nanmax(mag) > np.nanmin(mag):
        cs = ax.contour(grid[..., 0], grid[..., 1], np.where(finite, mag, np.nan), levels=8, colors="w",
                        linewidths=0.6)
        ax.clabel(cs, fontsize=6, fmt="%.3g")
    step = max(1, grid.shape[1] // 16)
    g, v = grid[::step, ::step].reshape(-1, 2), vec[::step, ::step].reshape(-1, 2)
    ok = np.isfinite(v).all(-1)
    p95 = float(np.percentile(np.linalg.norm(v[ok], axis=-1), 95)) if ok.any() else 0.0
    scale = 0.8 * (W / 16) / p95 if p95 > 0 else 1.0
    ax.quiver(g[ok, 0], g[ok, 1], v[ok, 0] * scale, v[ok, 1] * scale, angles="xy", scale_units="xy", scale=1.0,
              color="c", width=0.003)
    _image_axes(ax, image_size, f"{title} (arrows magnified {scale:.3g} x)")
    return svg(fig)


@_literal_text
def scalar_map(grid, values, image_size, *, title: str, label: str, points=None, log: bool = True) -> str:
    """A scalar over a pixel grid (e.g. the projection uncertainty) with contours and, lightly, the
    observed points."""
    from matplotlib.colors import LogNorm

    W, H = image_size
    fig = _figure(7.5, 7.5 * H / W + 0.6)
    ax = fig.add_subplot()
    v = np.asarray(values, dtype=np.float64)
    ok = np.isfinite(v) & (v > 0)
    norm = None
    if log and ok.sum() > 1 and np.nanmax(v[ok]) > 2 * np.nanmin(v[ok]):
        norm = LogNorm(vmin=np.nanmin(v[ok]), vmax=np.nanmax(v[ok]))
    im = ax.imshow(np.where(ok, v, np.nan), extent=(-0.5, W - 0.5, H - 0.5, -0.5), cmap="viridis", norm=norm,
                   interpolation="bilinear")
    cb = fig.colorbar(im, ax=ax, shrink=0.8, label=label)
    if norm is not None:  # plain numbers: the default log labels are mathtext, which figures draw literally
        from matplotlib.ticker import FuncFormatter, LogFormatter

        cb.ax.yaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g}"))
        cb.ax.yaxis.set_minor_formatter(LogFormatter(labelOnlyBase=False))
    if ok.sum() > 4 and np.nanmax(v[ok]) > np.nanmin(v[ok]):
        lo, hi = np.nanmin(v[ok]), np.nanmax(v[ok])
        levels = np.geomspace(lo, hi, 9)[1:-1] if norm is not None else np.linspace(lo, hi, 9)[1:-1]
        cs = ax.contour(grid[..., 0], grid[..., 1], np.where(ok, v, np.nan), levels=levels, colors="w",
                        linewidths=0.6)
        ax.clabel(cs, fontsize=6, fmt="%.2g")
    if points is not None and len(points):
        p = points if len(points) <= MAX_OVERLAY else points[:: len(points) // MAX_OVERLAY + 1]
        ax.plot(p[:, 0], p[:, 1], ".", ms=0.8, color="r", alpha=0.5, rasterized=len(p) > 500)
    _image_axes(ax, image_size, title)
    return svg(fig)


def _up(P: np.ndarray) -> np.ndarray:
    """Camera-style (x right, y down, z forward) to plotting axes (x, z forward, -y up)."""
    P = np.asarray(P, dtype=np.float64)
    return np.stack([P[..., 0], P[..., 2], -P[..., 1]], -1)


def _frustum(ax, R, t, size: float, color, label: str | None = None):
    """Draw a camera (``cam_from_X`` pose R, t) as a small pyramid in frame X."""
    C = -R.T @ t
    corners = np.array([[-1, -0.75, 1.5], [1, -0.75, 1.5], [1, 0.75, 1.5], [-1, 0.75, 1.5]]) * size
    W = _up(corners @ R + C)  # R^T c + C
    Cu = _up(C)
    for w in W:
        ax.plot(*zip(Cu, w), color=color, lw=0.8)
    ax.plot(*np.vstack([W, W[:1]]).T, color=color, lw=0.8)
    if label:
        ax.text(*Cu, f" {label}", fontsize=7, color=color)


@_literal_text
def scene_3d(boards, cameras, *, title: str, unit: str) -> str:
    """Cameras and board poses in 3-D, from two viewpoints.

    ``boards``: list of (K, 3) board outlines in the plot frame; ``cameras``: list of
    ``(name, R, t)`` with ``cam_from_plot_frame`` poses. The plot frame is the camera frame (single
    camera), the rig frame or the world frame; it is drawn with its z axis forward and -y up.
    """
    from mpl_toolkits.mplot3d.art3d import Line3DCollection

    n_boards = len(boards)
    if n_boards > MAX_BOARDS_3D:
        boards = [boards[i] for i in np.linspace(0, n_boards - 1, MAX_BOARDS_3D).round().astype(int)]
        title = f"{title} ({len(boards)} of {n_boards} drawn)"
    fig = _figure(10.0, 4.8)
    pts = np.concatenate([b for b in boards] + [np.array([-R.T @ t for _, R, t in cameras])])
    span = float(np.max(np.ptp(pts, axis=0))) if len(pts) > 1 else 1.0
    colors = ["tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:pink", "tab:olive", "tab:cyan"]
    P = _up(pts)
    lo, hi = P.min(0), P.max(0)
    mid, r = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-9)
    # outlines of one length (the last vertex repeated, segments of length zero): matplotlib 3.9-3.10, the
    # newest on Python 3.10, autoscale a 3-D collection through np.array of its segments, which fails on
    # outlines of different lengths (partial views)
    outlines = [_up(np.vstack([b, b[:1]])) for b in boards]
    n_vertices = max((len(o) for o in outlines), default=0)
    outlines = [np.vstack([o, np.repeat(o[-1:], n_vertices - len(o), axis=0)]) for o in outlines]
    for k, (elev, azim, name) in enumerate(((20, -60, "oblique view"), (89, -90, "from above (x-z plane)"))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        ax.add_collection3d(Line3DCollection(outlines, colors="tab:blue", linewidths=0.6, alpha=0.7))
        for i, (cname, R, t) in enumerate(cameras):
            _frustum(ax, R, t, 0.05 * span, colors[i % len(colors)], cname)
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel(f"x [{unit}]", fontsize=7)
        ax.set_ylabel(f"z [{unit}] (forward)", fontsize=7)
        ax.set_zlabel(f"-y [{unit}] (up)", fontsize=7)
        ax.tick_params(labelsize=6)
        ax.set_xlim(mid[0] - r, mid[0] + r)
        ax.set_ylim(mid[1] - r, mid[1] + r)
        ax.set_zlim(mid[2] - r, mid[2] + r)
        ax.set_title(name, fontsize=9)
    fig.suptitle(title, fontsize=10)
    return svg(fig)


@_literal_text
def rig_top_view(names, centres, covs, *, unit: str, title: str) -> str:
    """The rig from above (x-z plane of the rig frame) with the 1-sigma ellipses of the camera
    centres, magnified so that they are visible (the factor is in the title)."""
    from matplotlib.patches import Ellipse

    centres = np.asarray(centres, dtype=np.float64)
    fig = _figure(6.5, 5.0)
    ax = fig.add_subplot()
    span = float(np.max(np.ptp(centres[:, [0, 2]], axis=0))) if len(centres) > 1 else 1.0
    sds = [np.sqrt(max(np.linalg.eigvalsh(c[np.ix_([0, 2], [0, 2])]).max(), 0.0)) for c in covs]
    big = max(sds) if sds else 0.0
    mag = 0.08 * span / big if big > 0 else 1.0
    for name, c, cov in zip(names, centres, covs):
        ax.plot(c[0], c[2], "o", color="tab:red")
        ax.annotate(f" {name}", (c[0], c[2]), fontsize=8)
        S = np.asarray(cov)[np.ix_([0, 2], [0, 2])]
        w, V = np.linalg.eigh(S)
        if w.max() > 0:
            ang = float(np.degrees(np.arctan2(V[1, -1], V[0, -1])))
            ax.add_patch(Ellipse((c[0], c[2]), 2 * mag * np.sqrt(max(w[-1], 0)), 2 * mag * np.sqrt(max(w[0], 0)),
                                 angle=ang, fill=False, ec="tab:blue", lw=1.0))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel(f"x [{unit}]")
    ax.set_ylabel(f"z [{unit}] (forward)")
    ax.margins(0.2)
    ax.set_title(f"{title}: 1-sigma ellipses of the camera centres magnified {mag:.3g} x", fontsize=10)
    ax.grid(True, lw=0.3)
    return svg(fig)


@_literal_text
def matrix(values, row_labels, col_labels, *, title: str, label: str) -> str:
    """A (rows x columns) table of numbers as a colour map (e.g. RMS per camera and frame; NaN = not seen)."""
    v = np.asarray(values, dtype=np.float64)
    nr, nc = v.shape
    fig = _figure(min(12.0, 3.0 + 0.25 * nc), 1.6 + 0.35 * nr)
    ax = fig.add_subplot()
    im = ax.imshow(v, aspect="auto", cmap="viridis", interpolation="nearest")
    ax.set_yticks(range(nr), row_labels, fontsize=8)
    if nc <= 60:
        ax.set_xticks(range(nc), col_labels, rotation=90, fontsize=6)
    else:
        ax.set_xlabel(f"{nc} frames in order")
    fig.colorbar(im, ax=ax, label=label)
    ax.set_title(title, fontsize=10)
    return svg(fig)
