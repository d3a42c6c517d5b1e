"""The simulation experiments of Zhang Yong-jun, Zhang Zu-xun & Zhang Jian-qing 2003, §3.1.

Set-up and results: docs/experiments/zhang2003.md (§2 the set-up). Every experiment synthesises
observations of the 500-point grid (:func:`~planecal.sim.scene.paper_board`) by the paper's
camera (f = 4457 px, (u0, v0) = (650, 515), 1300 x 1030, no distortion), adds i.i.d. Gaussian
pixel noise and runs the paper's pipeline through the public API::

    planecal.calibrate(obs, distortion=("K1", "K2", "P1", "P2"), init="principal-lines", min_views=2)

i.e. 2D-DLT -> principal lines -> principal point -> f (eq. 11/12 LS) -> exterior (eqs.
14-16) -> bundle adjustment of the full 8-parameter interior model ``fx fy x0 y0 K1 K2 P1 P2``
(eqs. 17-18) and every pose (the simulation has no distortion, but the paper's model is
estimated). Reported per swept value, over the successful trials:

* the RMS of (estimate - truth) of ``f = (fx + fy)/2`` (the paper's single f), ``x0 = cx`` and
  ``y0 = -cy`` (photogrammetric y up; the error magnitude equals cy's), pixels;
* the Cramér-Rao bound of each for the same parametrisation (:func:`~planecal.sim.crlb.crlb`);
  for random poses ``sqrt(mean over trials of the per-trial CRLB variance)``;
* the paper's published values where they exist (Table 1), and the number of failures.

Experiments:

* E1 :func:`fig1` -- 5 fixed images (:func:`~planecal.sim.scene.paper_poses`), sigma 0.1 to
  1.5 px in steps of 0.1;
* E2 :func:`fig2` -- principal point displaced by 0..30 px (step 5), sigma 0.3; ``reading``
  ``"principal-line"``: x0 = 650 + d and y0 on image 1's principal line of the undisplaced
  truth (our reading, docs/experiments/zhang2003.md §4), ``"fixed-y0"``: x0 = 650 + d, y0 = 515;
* E3 :func:`table1` -- 2..15 images, sigma 0.5, new random poses every trial
  (:func:`~planecal.sim.scene.random_views`); :data:`TABLE1_PAPER` holds Table 1 verbatim;
* E4 :func:`table2_sim` -- the Table 2 camera and distortion, 8 views of a 30 x 30 grid at
  15 mm with 0.1 mm design noise, 0.08 px image noise, rigorous bundle
  (``calibrate(..., refine_board=0.1)``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from ..._errors import InputError
from ...geometry.pose import Pose
from ...models.camera import Camera
from ...solvers.principal_lines import principal_lines
from ...solvers.single import calibrate
from ..crlb import crlb
from ..harness import Runner, Study, write_csv
from ..montecarlo import MonteCarloSummary, Trial, run_trials, summarize
from ..scene import (
    PAPER_PP,
    paper_board,
    paper_camera,
    paper_poses,
    planar_grid,
    random_views,
    synthesize,
    table2_camera,
)

__all__ = [
    "QUANTITIES",
    "ESTIMATOR_OPTIONS",
    "TABLE1_PAPER",
    "TABLE2_PAPER",
    "SEEDS",
    "ExperimentRow",
    "Table2Row",
    "Table2Summary",
    "paper_quantities",
    "estimate_paper",
    "fig1",
    "fig2",
    "fig2_principal_point",
    "table1",
    "TiltBound",
    "crlb_vs_tilt",
    "table2_poses",
    "table2_sim",
    "csv_table",
    "to_csv",
    "format_table",
    "format_table2",
]

#: The reported quantities (pixels).
QUANTITIES = ("f", "x0", "y0")
#: Estimator options of every experiment (the paper's pipeline and interior model).
ESTIMATOR_OPTIONS = {"distortion": ("K1", "K2", "P1", "P2"), "init": "principal-lines", "min_views": 2}
#: Table 1 of the paper, verbatim: images -> RMS error (px) of f, x0, y0 at sigma = 0.5 px.
TABLE1_PAPER = {
    2: (2.360, 1.840, 1.690),
    3: (1.400, 1.090, 0.920),
    4: (1.390, 1.090, 0.880),
    5: (1.230, 0.890, 0.760),
    6: (1.170, 0.710, 0.563),
    7: (0.991, 0.658, 0.770),
    8: (1.069, 0.574, 0.741),
    9: (0.970, 0.496, 0.651),
    10: (0.967, 0.554, 0.715),
    11: (0.900, 0.568, 0.620),
    12: (0.600, 0.485, 0.439),
    13: (0.475, 0.426, 0.536),
    14: (0.464, 0.303, 0.390),
    15: (0.418, 0.220, 0.360),
}
#: Table 2 of the paper, "RMS error" row (a-posteriori standard deviations), photogrammetric frame.
TABLE2_PAPER = {
    "fx": 0.201, "fy": 0.228, "cx": 0.080, "cy": 0.081,
    "K1": 0.1162e-9, "K2": 0.1828e-15, "P1": 0.4654e-7, "P2": 0.1251e-7,
}
_VARIABLES = {"fig1": "sigma_px", "fig2": "pp_offset_px", "table1": "n_images"}
#: Master seeds of the committed tables (docs/data/zhang2003_*.csv: 2003 + 1 ... 5, the seeds of
#: ``benchmarks/zhang2003_experiments.py``), the defaults of the experiment functions and of
#: ``planecal simulate``.
SEEDS = {"fig1": 2004, "fig2a": 2005, "fig2b": 2006, "table1": 2007, "table2_sim": 2008}
_FIG2_SEED_KEYS = {"principal-line": "fig2a", "fixed-y0": "fig2b"}


@dataclass
class ExperimentRow:
    """One swept value of an experiment.

    Attributes
    ----------
    variable, value
        Swept variable (``sigma_px``, ``pp_offset_px`` or ``n_images``) and its value.
    f_rms, x0_rms, y0_rms
        RMS over the successful trials of (estimate - truth), pixels.
    f_crlb, x0_crlb, y0_crlb
        Cramér-Rao bound on those RMS values (pixels).
    f_paper, x0_paper, y0_paper
        The paper's published values, or None.
    failures
        Trials in which planecal raised an error (see ``failure_messages``).
    trials
        Trials run.
    f_bias, x0_bias, y0_bias
        Mean error (pixels).
    f_nrms, x0_nrms, y0_nrms
        ``sqrt(mean (e_i / crlb_i)^2)``: RMS of the errors in units of each trial's own bound
        (1 for an efficient estimator; relative sampling error ``~1/sqrt(2 n)``).
    f_neff, x0_neff, y0_neff
        Effective number of trials of the ``rms / crlb`` comparison
        (:meth:`~planecal.sim.montecarlo.MonteCarloSummary.effective_trials`; = trials for
        fixed poses): its relative sampling error is about ``1/sqrt(2 neff)``.
    failure_messages
        ``"trial i: ErrorType: message"`` of every failure.
    """

    variable: str
    value: float
    f_rms: float
    x0_rms: float
    y0_rms: float
    f_crlb: float
    x0_crlb: float
    y0_crlb: float
    f_paper: float | None = None
    x0_paper: float | None = None
    y0_paper: float | None = None
    failures: int = 0
    trials: int = 0
    f_bias: float = float("nan")
    x0_bias: float = float("nan")
    y0_bias: float = float("nan")
    f_nrms: float = float("nan")
    x0_nrms: float = float("nan")
    y0_nrms: float = float("nan")
    f_neff: float = float("nan")
    x0_neff: float = float("nan")
    y0_neff: float = float("nan")
    failure_messages: list[str] = field(default_factory=list)

    def ratio(self, q: str) -> float:
        """``rms / crlb`` of quantity ``q`` (``f``, ``x0`` or ``y0``)."""
        return getattr(self, f"{q}_rms") / getattr(self, f"{q}_crlb")


# ---------------------------------------------------------------------- helpers
def paper_quantities(params) -> dict[str, float]:
    """The paper's ``f = (fx + fy)/2``, ``x0 = cx``, ``y0 = -cy`` of a pixel-frame parameter vector."""
    p = np.asarray(params, dtype=np.float64)
    return {"f": 0.5 * (p[0] + p[1]), "x0": float(p[2]), "y0": float(-p[3])}


def estimate_paper(obs, **options):
    """Run the paper's estimator (:data:`ESTIMATOR_OPTIONS`, overridable) on observations."""
    kw = dict(ESTIMATOR_OPTIONS)
    kw.update(options)
    return calibrate(obs, **kw)


def _row(variable: str, value: float, s: MonteCarloSummary, paper=None) -> ExperimentRow:
    vals = {}
    for q in QUANTITIES:
        vals[f"{q}_rms"] = s.rms(q)
        vals[f"{q}_crlb"] = s.bound_rms(q)
        vals[f"{q}_bias"] = s.bias(q)
        vals[f"{q}_nrms"] = s.normalized_rms(q)
        vals[f"{q}_neff"] = s.effective_trials(q)
    if paper is not None:
        vals.update(f_paper=paper[0], x0_paper=paper[1], y0_paper=paper[2])
    return ExperimentRow(variable, float(value), failures=len(s.failures), trials=s.n_trials,
                         failure_messages=s.failure_messages(), **vals)


@dataclass(frozen=True)
class _FixedPoses:
    """A setting of E1/E2: the camera, the fixed poses, the grid, the noise and the bound."""

    camera: Camera
    poses: list[Pose]
    board: np.ndarray
    sigma: float
    options: dict
    bound: dict[str, float]
    truth: dict[str, float]


def _fixed_poses(camera: Camera, poses: list[Pose], board: np.ndarray, sigma: float, options: dict) -> _FixedPoses:
    bound = crlb(camera, poses, board, sigma)
    return _FixedPoses(camera, poses, board, sigma, options, {q: bound[q] for q in QUANTITIES},
                       paper_quantities(camera.params))


def _fixed_pose_trial(st: _FixedPoses, rng: np.random.Generator, index: int) -> Trial:
    obs = synthesize(st.camera, st.poses, st.board, st.sigma, rng)
    res = estimate_paper(obs, **st.options)
    return Trial(paper_quantities(res.camera.params), st.truth, st.bound, {"sigma0": res.sigma0})


# ---------------------------------------------------------------------- E1
def fig1(
    trials: int = 100,
    seed: int = 2004,
    *,
    sigmas: Sequence[float] | None = None,
    camera: Camera | None = None,
    poses: Sequence[Pose] | None = None,
    board=None,
    options: dict | None = None,
    runner: Runner | None = None,
) -> list[ExperimentRow]:
    """E1 (Fig. 1): RMS errors of f, x0, y0 versus the image noise, 5 fixed images.

    Parameters
    ----------
    trials
        Independent trials per noise level (paper: 100).
    seed
        Master seed; each level gets an independent child (``SeedSequence`` spawning). The
        default, 2004, is the seed of ``docs/data/zhang2003_fig1.csv`` (:data:`SEEDS`).
    sigmas
        Noise levels, pixels (default 0.1, 0.2, ..., 1.5).
    camera, poses, board
        Default :func:`paper_camera`, :func:`paper_poses`, :func:`paper_board`.
    options
        Overrides of :data:`ESTIMATOR_OPTIONS`.
    runner
        Where the trials run (:class:`~planecal.sim.harness.Runner`; default in-process).
    """
    sig = np.round(np.arange(1, 16) * 0.1, 10) if sigmas is None else np.asarray(sigmas, dtype=np.float64)
    cam = paper_camera() if camera is None else camera
    P = paper_poses() if poses is None else list(poses)
    B = paper_board() if board is None else np.asarray(board, dtype=np.float64)
    settings = [_fixed_poses(cam, P, B, float(s), options or {}) for s in sig]
    out = (runner or Runner()).run(Study(_fixed_pose_trial, trials, seed, settings))
    return [_row("sigma_px", s, summarize(o, QUANTITIES)) for s, o in zip(sig, out)]


# ---------------------------------------------------------------------- E2
def fig2_principal_point(offset: float, reading: str = "principal-line", *, poses: Sequence[Pose] | None = None,
                         board=None) -> tuple[float, float]:
    """True principal point ``(u0, v0)`` (pixels) of E2 for a displacement ``offset`` (px).

    ``reading="principal-line"``: ``u0 = 650 + offset`` and ``v0`` on the principal line
    (eq. 13) of image 1 computed from the exact homography of the undisplaced truth;
    ``"fixed-y0"``: ``u0 = 650 + offset``, ``v0 = 515``.
    """
    u0 = PAPER_PP[0] + float(offset)
    if reading == "fixed-y0":
        return u0, PAPER_PP[1]
    if reading != "principal-line":
        raise InputError(f"unknown reading {reading!r}; use 'principal-line' or 'fixed-y0'")
    P = paper_poses() if poses is None else list(poses)
    cam = paper_camera("pinhole")
    p1 = P[0]
    H = cam.K @ np.column_stack([p1.R[:, 0], p1.R[:, 1], p1.t])
    Lx, Ly, Lc = principal_lines(H[None])[0]
    return u0, float((Lc - Lx * u0) / Ly)


def fig2(
    trials: int = 100,
    seed: int | None = None,
    *,
    reading: str = "principal-line",
    offsets: Sequence[float] = (0, 5, 10, 15, 20, 25, 30),
    sigma: float = 0.3,
    poses: Sequence[Pose] | None = None,
    board=None,
    options: dict | None = None,
    runner: Runner | None = None,
) -> list[ExperimentRow]:
    """E2 (Fig. 2): RMS errors versus the displacement of the principal point, sigma 0.3 px.

    See :func:`fig2_principal_point` for the two readings of the paper's set-up. The poses
    (default :func:`paper_poses`) stay fixed; the camera's principal point moves. ``seed``:
    default that of the reading's table in docs/data (:data:`SEEDS`: 2005 for
    ``"principal-line"``, 2006 for ``"fixed-y0"``). ``runner``: where the trials run.
    """
    if reading not in _FIG2_SEED_KEYS:
        raise InputError(f"unknown reading {reading!r}; use 'principal-line' or 'fixed-y0'")
    if seed is None:
        seed = SEEDS[_FIG2_SEED_KEYS[reading]]
    P = paper_poses() if poses is None else list(poses)
    B = paper_board() if board is None else np.asarray(board, dtype=np.float64)
    settings = []
    for d in offsets:
        u0, v0 = fig2_principal_point(d, reading, poses=P)
        base = paper_camera()
        p = base.params.copy()
        p[2], p[3] = u0, v0
        settings.append(_fixed_poses(Camera(base.model, p, base.image_size), P, B, sigma, options or {}))
    out = (runner or Runner()).run(Study(_fixed_pose_trial, trials, seed, settings))
    return [_row("pp_offset_px", d, summarize(o, QUANTITIES)) for d, o in zip(offsets, out)]


# ---------------------------------------------------------------------- E3
def table1(
    trials: int = 100,
    seed: int = 2007,
    *,
    n_images: Sequence[int] = tuple(range(2, 16)),
    sigma: float = 0.5,
    board=None,
    view_options: dict | None = None,
    options: dict | None = None,
    summaries: list | None = None,
    runner: Runner | None = None,
) -> list[ExperimentRow]:
    """E3 (Table 1): RMS errors versus the number of images, sigma 0.5 px.

    Every trial draws new poses with :func:`~planecal.sim.scene.random_views` (tilt 15-35
    deg, azimuth [0, 360), roll [-180, 180), distance 1.9-2.1 m, >= 80 % of the points in the
    image; ``view_options`` overrides). The CRLB column is ``sqrt(mean CRLB_i^2)`` over the
    successful trials, each trial's bound computed at its own poses. The default ``seed``,
    2007, is that of ``docs/data/zhang2003_table1.csv`` (:data:`SEEDS`). If ``summaries`` is a
    list, the :class:`~planecal.sim.montecarlo.MonteCarloSummary` of every image count is
    appended to it (per-trial errors and bounds, for diagnostics). ``runner``: where the
    trials run.
    """
    cam = paper_camera()
    B = paper_board() if board is None else np.asarray(board, dtype=np.float64)
    truth = paper_quantities(cam.params)
    settings = [_RandomPoses(cam, B, int(n), sigma, view_options or {}, options or {}, truth) for n in n_images]
    out = (runner or Runner()).run(Study(_random_pose_trial, trials, seed, settings))
    rows = []
    for n, o in zip(n_images, out):
        summ = summarize(o, QUANTITIES)
        if summaries is not None:
            summaries.append(summ)
        rows.append(_row("n_images", n, summ, TABLE1_PAPER.get(int(n))))
    return rows


@dataclass(frozen=True)
class _RandomPoses:
    """A setting of E3: ``n`` new random views in every trial."""

    camera: Camera
    board: np.ndarray
    n: int
    sigma: float
    view_options: dict
    options: dict
    truth: dict[str, float]


def _random_pose_trial(st: _RandomPoses, rng: np.random.Generator, index: int) -> Trial:
    P = random_views(rng, st.n, st.camera, st.board, **st.view_options)
    bound = crlb(st.camera, P, st.board, st.sigma)
    obs = synthesize(st.camera, P, st.board, st.sigma, rng)
    res = estimate_paper(obs, **st.options)
    return Trial(paper_quantities(res.camera.params), st.truth, {q: bound[q] for q in QUANTITIES},
                 {"sigma0": res.sigma0})


# ---------------------------------------------------------------------- bound vs tilt
@dataclass
class TiltBound:
    """CRLB of f, x0, y0 (pixels) for ``n_images`` views at one tilt (see :func:`crlb_vs_tilt`)."""

    tilt_deg: float
    n_images: int
    sigma: float
    free: tuple[str, ...]
    f: float
    x0: float
    y0: float
    min_visible: float


def crlb_vs_tilt(
    tilts_deg: Sequence[float] = (10, 15, 20, 25, 30, 35, 40, 45, 50, 60),
    *,
    n_images: int = 5,
    sigma: float = 0.5,
    distance: float = 2000.0,
    free: Sequence[str] = ("fx", "fy", "cx", "cy", "K1", "K2", "P1", "P2"),
) -> list[TiltBound]:
    """How the bound on f, x0, y0 depends on the tilt of the views (paper's camera and grid).

    ``n_images`` views at ``distance`` from the grid origin, all tilted by the same angle, in
    evenly spread directions (azimuths ``10 + 360 k / n`` deg) with the rolls of the fixed
    poses repeated; every grid point is counted if it is inside the image. Used to judge
    which geometry the paper's published errors would need.
    """
    from ..scene import PAPER_ROLLS, view_on_sphere, visible_fraction

    cam = paper_camera()
    B = paper_board()
    out = []
    for t in tilts_deg:
        P = [view_on_sphere((0.0, 0.0, 0.0), distance, np.radians(t), np.radians(10.0 + 360.0 * k / n_images),
                            float(PAPER_ROLLS[k % len(PAPER_ROLLS)])) for k in range(n_images)]
        b = crlb(cam, P, B, sigma, free=free)
        vis = min(visible_fraction(cam, p, B) for p in P)
        out.append(TiltBound(float(t), n_images, sigma, tuple(free), b["f"], b["x0"], b["y0"], vis))
    return out


# ---------------------------------------------------------------------- E4
@dataclass
class Table2Row:
    """One interior parameter of the E4 simulation (pixel frame; units of the parameter).

    Attributes
    ----------
    name
        Parameter (``fx fy cx cy K1 K2 P1 P2``).
    truth
        True value (Table 2's estimate, pixel frame: ``cy = v0``, ``P2_pix = -P2``).
    rms
        RMS over the trials of (estimate - truth).
    mean_std
        Mean a-posteriori standard deviation reported by the bundle (sigma0-scaled).
    crlb
        Cramér-Rao bound of the rigorous bundle (board as weighted unknowns).
    paper_std
        Table 2's "RMS error" row.
    """

    name: str
    truth: float
    rms: float
    mean_std: float
    crlb: float
    paper_std: float


@dataclass
class Table2Summary:
    """Result of :func:`table2_sim`."""

    rows: list[Table2Row]
    sigma0_mean: float
    rms_mean: float
    per_view_rms_max: float
    trials: int
    failures: int
    failure_messages: list[str]
    points_per_view: float


def table2_poses(n: int = 8, seed: int = 2002, board=None) -> list[Pose]:
    """The 8 fixed views of E4 (our choice): :func:`random_views` at 1.25-1.4 m, >= 50 % visible.

    Drawn once from ``default_rng(seed)``; closer than E1-E3 so that, as in the paper, about
    500 of the 900 grid points (510-590 with the defaults) are inside each image.
    """
    B = planar_grid(30, 30, 15.0) if board is None else board
    return random_views(np.random.default_rng(seed), n, table2_camera(), B, distance=(1250.0, 1400.0),
                        min_visible=0.5)


def table2_sim(
    trials: int = 20,
    seed: int = 2008,
    *,
    sigma: float = 0.08,
    design_sigma: float = 0.1,
    n_views: int = 8,
    grid: tuple[int, int, float] = (30, 30, 15.0),
    runner: Runner | None = None,
) -> Table2Summary:
    """E4: simulated Table 2 with the rigorous bundle (board points as weighted unknowns).

    Truth: :func:`~planecal.sim.scene.table2_camera`; board: ``grid`` = 30 x 30 points at
    15 mm (centred), whose true coordinates differ from the design by i.i.d.
    N(0, ``design_sigma``) in X, Y and Z (flatness; 0.1 mm, docs/experiments/zhang2003.md §6); 8 fixed views
    (:func:`table2_poses`); image noise ``sigma``. Estimator: the paper's pipeline with
    ``refine_board=design_sigma`` and the a-priori ``image_sigma=sigma`` weighting the board
    priors. The bound is the CRLB of that rigorous bundle at the true board. The default
    ``seed``, 2008, is that of ``docs/data/zhang2003_table2_sim.csv`` (:data:`SEEDS`). The reduced
    system holds every board point (3 x 900 unknowns), so a trial takes several seconds.
    """
    cam = table2_camera()
    design = planar_grid(grid[0], grid[1], grid[2])
    P = table2_poses(n_views, board=design)
    bound = crlb(cam, P, design, sigma, board_sigma=design_sigma)
    names = ("fx", "fy", "cx", "cy", "K1", "K2", "P1", "P2")
    idx = [cam.lens.index(n) for n in names]
    truth = {n: float(cam.params[i]) for n, i in zip(names, idx)}
    trial = partial(_table2_trial, cam, P, design, sigma, design_sigma, names, truth, {n: bound[n] for n in names})
    s = run_trials(trial, trials, seed, names=names, runner=runner)
    rows = []
    for n in names:
        mean_std = float(np.mean([e["std"][n] for e in s.extras])) if s.extras else float("nan")
        paper = TABLE2_PAPER[n]
        rows.append(Table2Row(n, truth[n], s.rms(n), mean_std, bound[n], paper))
    ex = s.extras

    def _mean(key):
        return float(np.mean([e[key] for e in ex])) if ex else float("nan")

    return Table2Summary(rows, _mean("sigma0"), _mean("rms"), float(max((e["per_view_rms_max"] for e in ex),
                         default=float("nan"))), s.n_trials, len(s.failures), s.failure_messages(), _mean("points"))


def _table2_trial(cam: Camera, P: list[Pose], design: np.ndarray, sigma: float, design_sigma: float,
                  names: tuple[str, ...], truth: dict, bound: dict, rng: np.random.Generator, index: int) -> Trial:
    board = design + rng.normal(0.0, design_sigma, design.shape)
    obs = synthesize(cam, P, board, sigma, rng, design=design)
    res = estimate_paper(obs, refine_board=design_sigma, image_sigma=sigma)
    est = {n: float(res.camera.params[cam.lens.index(n)]) for n in names}
    extra = {"sigma0": res.sigma0, "rms": res.rms, "per_view_rms_max": float(np.max(res.per_view_rms)),
             "std": {n: res.std[n] for n in names}, "points": obs.n_points / len(obs)}
    return Trial(est, truth, bound, extra)


# ---------------------------------------------------------------------- output
def _columns(rows: Sequence[ExperimentRow], diagnostics: bool) -> list[str]:
    var = rows[0].variable
    cols = [var, "f_rms", "x0_rms", "y0_rms", "f_crlb", "x0_crlb", "y0_crlb"]
    if any(r.f_paper is not None for r in rows):
        cols += ["f_paper", "x0_paper", "y0_paper"]
    cols.append("failures")
    if diagnostics:
        cols += ["trials"] + [f"{q}_{k}" for k in ("bias", "nrms", "neff") for q in QUANTITIES]
    return cols


def csv_table(rows: Sequence[ExperimentRow], *, diagnostics: bool = False) -> tuple[list[str], list[list]]:
    """CSV columns and records of experiment rows (see :func:`to_csv`)."""
    cols = _columns(rows, diagnostics)
    records = []
    for r in rows:
        records.append([(int(r.value) if c == "n_images" else r.value) if c == r.variable else getattr(r, c)
                        for c in cols])
    return cols, records


def to_csv(rows: Sequence[ExperimentRow], path: str | os.PathLike | None = None, *, force: bool = False,
           diagnostics: bool = False) -> str:
    """CSV text of experiment rows (:func:`~planecal.sim.harness.write_csv`), written atomically to ``path``.

    Columns: the swept variable (``sigma_px``, ``pp_offset_px`` or ``n_images``), then
    ``f_rms,x0_rms,y0_rms,f_crlb,x0_crlb,y0_crlb``, then ``f_paper,x0_paper,y0_paper`` if any
    row has published values, then ``failures``; with ``diagnostics`` also ``trials``, the
    biases, the normalised RMS values and the effective trial counts. Pixels throughout; a
    statistic over no successful trial is an empty cell. An existing file is replaced only
    with ``force`` (:class:`~planecal.OutputExistsError` otherwise).
    """
    if not rows:
        raise InputError("no rows to write")
    header, records = csv_table(rows, diagnostics=diagnostics)
    return write_csv(header, records, path, force=force)


def format_table(rows: Sequence[ExperimentRow]) -> str:
    """Text table: per swept value, ours / CRLB (ratio) and the paper's value, pixels."""
    if not rows:
        return "(no rows)"
    var = rows[0].variable
    has_paper = any(r.f_paper is not None for r in rows)
    head = f"{var:>12}"
    for q in QUANTITIES:
        head += f" | {q + ' ours':>8} {'CRLB':>7} {'ratio':>5}" + (f" {'paper':>6}" if has_paper else "")
    head += " | fail"
    lines = [head, "-" * len(head)]
    for r in rows:
        s = f"{r.value:>12g}"
        for q in QUANTITIES:
            rm, cb = getattr(r, f"{q}_rms"), getattr(r, f"{q}_crlb")
            s += f" | {rm:8.3f} {cb:7.3f} {rm / cb:5.2f}"
            if has_paper:
                p = getattr(r, f"{q}_paper")
                s += f" {p:6.3f}" if p is not None else f" {'':>6}"
        s += f" | {r.failures:>2}/{r.trials}"
        lines.append(s)
    return "\n".join(lines)


def format_table2(summary: Table2Summary) -> str:
    """Text table of :func:`table2_sim`: RMS, mean a-posteriori std, CRLB and Table 2's row."""
    lines = [
        f"E4 (Table 2 simulation): {summary.trials} trials, {summary.failures} failures, "
        f"{summary.points_per_view:.0f} points/view, mean sigma0 {summary.sigma0_mean:.4f} px, "
        f"mean reprojection RMS {summary.rms_mean:.4f} px, max per-view RMS {summary.per_view_rms_max:.4f} px",
        f"{'param':>5} | {'truth':>12} {'RMS err':>10} {'mean std':>10} {'CRLB':>10} {'paper std':>10}",
    ]
    for r in summary.rows:
        lines.append(f"{r.name:>5} | {r.truth:12.6g} {r.rms:10.4g} {r.mean_std:10.4g} {r.crlb:10.4g} "
                     f"{r.paper_std:10.4g}")
    return "\n".join(lines)
