"""The simulation experiments of Ueshiba & Tomita, ICCV 2003, §4 (set-up: docs/experiments/ueshiba2003.md §1).

Set-up (:func:`~planecal.sim.rig_scene.ueshiba_scene`, our reconstruction of the missing Fig. 4):
three cameras 50 mm apart on a line, all looking at a point 500 mm away; ``k = 900``,
``u0 = v0 = 255``, ``a = 1.3888``, ``s = 0.001212``; a 10 x 14 grid at 18 mm in three poses
(plane 1 at ``F - d z`` tilted by ``theta`` about the rig y axis, plane 2 at ``F`` fronto-parallel,
plane 3 at ``F + d z`` tilted about the rig x axis); Gaussian pixel noise; camera 1 (the leftmost)
is the world frame. No distortion; the skew is estimated.

Methods (all through the public API :func:`planecal.solvers.rig.calibrate_rig`, pinhole model,
skew and aspect free):

* ``L``: L-proposed, the linear factorisation (``refine=False``; when NL runs too, L's values are
  read from the NL result's recorded initial solution, the same computation);
* ``NL``: NL-proposed, factorisation + joint maximum-likelihood refinement (eq. 16);
* ``SMZ``: per-camera Zhang + refinement, Sturm relative poses with the intrinsics fixed, and
  the joint refinement of all poses with the intrinsics fixed (``method="smz"``);
* ``L-appB``, ``NL-appB``: as L and NL with the scale factors by Appendix B only (the paper's
  estimator, for E3: it degenerates at d ~ 0, docs/methods/factorization.md §4);
* ``CRLB``: the Cramér-Rao bound ``sigma^2 (J^T J)^-1`` at the truth with the same bundle
  problem (:func:`~planecal.sim.rig_scene.rig_crlb`), skew free.

Quantities (errors as in the paper): ``k, a, s, u0, v0`` of camera 1 (absolute errors; ``k``,
``u0``, ``v0`` in pixels, ``a`` and ``s`` dimensionless), ``pos2, pos3`` (``||t_i - t_i_true||``, the
camera centre in camera 1's frame, mm) and ``rot2, rot3`` (angle of ``R_i R_i_true^T``, degrees).
Per swept value and method: the mean absolute error (the paper's "averaged results"), the RMS
error, both over the successful trials, and the number of failures. For the bound: the RMS
bound (``std``, or ``sqrt(trace cov)`` for the vector errors) and the mean absolute error an
efficient estimator would have (``sqrt(2/pi) std``; Monte Carlo of ``E||e||`` for vectors).

A trial *fails* for a method if it raises a :class:`~planecal.PlanecalError` (SMZ's non-PD IAC,
a refinement that does not converge) or if the factorisation fell back to per-camera Zhang (L,
NL: non-PD IAC of the factorised homographies). Errors are averaged over the other trials.

Experiments: :func:`fig5` (E1, intrinsics of camera 1 vs noise), :func:`fig6` (E2, position
and orientation of cameras 2 and 3 vs noise), :func:`fig7` (E3, focal length vs d, including
d = 0), :func:`fig8` (E4, focal length vs theta).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..._errors import InputError, PlanecalError
from ...geometry.pose import Pose
from ...solvers.rig import calibrate_rig
from ..harness import Runner, Study, TrialFailure, write_csv
from ..rig_scene import RigScene, paper_intrinsics, pose_errors, rig_crlb, synthesize, ueshiba_scene

__all__ = [
    "METHODS",
    "QUANTITY_UNITS",
    "SIGMAS",
    "RigExperimentRow",
    "run_sweep",
    "fig5",
    "fig6",
    "fig7",
    "fig8",
    "EXPERIMENTS",
    "csv_table",
    "to_csv",
    "format_table",
    "plot_rows",
]

METHODS = {
    "L": dict(refine=False),
    "NL": dict(),
    "SMZ": dict(method="smz"),
    "L-appB": dict(refine=False, refine_mu=False),
    "NL-appB": dict(refine_mu=False),
}
QUANTITY_UNITS = {
    "k": "px", "a": "", "s": "", "u0": "px", "v0": "px",
    "pos2": "mm", "pos3": "mm", "rot2": "deg", "rot3": "deg",
}
_LINEAR_OF = {"NL": "L", "NL-appB": "L-appB"}
#: Noise levels (px) of E1 and E2 (:func:`fig5`, :func:`fig6`) and of their tables in docs/data.
SIGMAS = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5)
E1_QUANTITIES = ("k", "a", "s", "u0", "v0")
E2_QUANTITIES = ("pos2", "pos3", "rot2", "rot3")


@dataclass
class RigExperimentRow:
    """One swept value of a rig experiment.

    Attributes
    ----------
    variable, value
        Swept variable (``sigma_px``, ``d_mm`` or ``theta_deg``) and its value.
    methods, quantities
        Methods run and quantities reported (output order).
    mae, rms
        ``method -> quantity ->`` mean absolute error and RMS error over the successful trials.
    failures
        ``method ->`` number of failed trials.
    trials
        Trials run.
    crlb_rms, crlb_mae
        ``quantity ->`` Cramér-Rao bound on the RMS error and the corresponding mean absolute
        error of an efficient estimator.
    sigma_ratio
        ``method ->`` median sigma5/sigma4 of the rescaled measurement matrix (factorisation
        methods).
    failure_messages
        ``method ->`` messages of the failures.
    """

    variable: str
    value: float
    methods: list[str]
    quantities: list[str]
    mae: dict[str, dict[str, float]]
    rms: dict[str, dict[str, float]]
    failures: dict[str, int]
    trials: int
    crlb_rms: dict[str, float]
    crlb_mae: dict[str, float]
    sigma_ratio: dict[str, float] = field(default_factory=dict)
    failure_messages: dict[str, list[str]] = field(default_factory=dict)
    errors: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def ratio(self, method: str, q: str) -> float:
        """``rms / crlb_rms`` of quantity ``q`` for ``method``."""
        return self.rms[method][q] / self.crlb_rms[q]


def _truth(scene: RigScene) -> dict[str, float]:
    k, a, s, u0, v0 = paper_intrinsics(scene.cameras[0].params)
    return {"k": k, "a": a, "s": s, "u0": u0, "v0": v0}


def _errors(params0, cam_from_ref: dict, scene: RigScene, truth: dict[str, float]) -> dict[str, float]:
    est = paper_intrinsics(params0)
    out = {q: float(abs(e - truth[q])) for q, e in zip(E1_QUANTITIES, est)}
    pos, ang = pose_errors([cam_from_ref[n] for n in scene.names], scene)
    for i in range(1, len(scene.names)):
        out[f"pos{i + 1}"] = float(pos[i])
        out[f"rot{i + 1}"] = float(ang[i])
    return out


def _bound(scene: RigScene, sigma: float) -> tuple[dict[str, float], dict[str, float]]:
    if sigma <= 0:
        qs = list(E1_QUANTITIES) + [f"{p}{i + 1}" for i in range(1, len(scene.names)) for p in ("pos", "rot")]
        return {q: 0.0 for q in qs}, {q: 0.0 for q in qs}
    cr = rig_crlb(scene, sigma)
    rms, mae = {}, {}
    for q in E1_QUANTITIES:
        rms[q] = cr.intrinsics_std[0][q]
        mae[q] = float(np.sqrt(2.0 / np.pi) * rms[q])
    for i in range(1, len(scene.names)):
        rms[f"pos{i + 1}"] = cr.position_rms(i)
        mae[f"pos{i + 1}"] = cr.norm_mean(cr.centre_cov[i])
        rms[f"rot{i + 1}"] = float(np.degrees(cr.orientation_rms(i)))
        mae[f"rot{i + 1}"] = float(np.degrees(cr.norm_mean(cr.rotation_cov[i])))
    return rms, mae


@dataclass(frozen=True)
class _SweepValue:
    """A setting of a sweep: the scene, the noise, the truth and the methods."""

    scene: RigScene
    sigma: float
    truth: dict[str, float]
    methods: tuple[str, ...]


def _rig_trial(st: _SweepValue, rng: np.random.Generator, index: int):
    """One noise realisation, calibrated by every method.

    Returns ``(failures, done)``: ``failures`` the ``(method, message)`` of the methods that
    raised, ``done`` the ``(method, fallback, sigma5/sigma4, errors)`` of the others (the
    linear solution of a refinement read from its recorded start, see the module docstring).
    """
    scene = st.scene
    obs = synthesize(scene, st.sigma, rng)
    done: dict[str, tuple] = {}
    fails = []
    for m in st.methods:
        if m in done:
            continue
        try:
            res = calibrate_rig(obs, distortion="none", skew=True, **METHODS[m])
        except PlanecalError as exc:
            fails.append((m, f"trial {index}: {type(exc).__name__}: {exc.message}"))
            continue
        fb = res.init.get("fallback")
        fr = res.init.get("factorization", {}).get("sigma5_over_sigma4")
        p0 = res.cameras[scene.names[0]].camera.params
        done[m] = (fb, fr, _errors(p0, res.cam_from_ref, scene, st.truth))
        lin = _LINEAR_OF.get(m)
        if lin in st.methods and lin not in done:
            # the linear solution this refinement started from (same computation as refine=False)
            ini = res.initial
            poses = {n: Pose.from_dict(d) for n, d in ini["cam_from_ref"].items()}
            done[lin] = (fb, fr, _errors(ini["params"][scene.names[0]], poses, scene, st.truth))
    return fails, [(m, *v) for m, v in done.items()]


def run_sweep(
    variable: str,
    values: Sequence[float],
    *,
    trials: int = 100,
    seed: int = 2003,
    sigma: float = 0.5,
    d: float = 50.0,
    theta_deg: float = 15.0,
    methods: Sequence[str] = ("L", "NL", "SMZ"),
    quantities: Sequence[str] | None = None,
    scene_options: dict | None = None,
    runner: Runner | None = None,
) -> list[RigExperimentRow]:
    """Monte-Carlo sweep of one variable of the paper's set-up.

    Parameters
    ----------
    variable
        ``"sigma_px"``, ``"d_mm"`` or ``"theta_deg"``.
    values
        Values of the swept variable.
    trials
        Trials per value (paper: 100). Each value gets an independent seed (the
        :mod:`~planecal.sim.harness` sweep); trial i of a value sees the same noise for every
        method.
    sigma, d, theta_deg
        The fixed values of the other variables.
    methods
        Keys of :data:`METHODS`.
    quantities
        Reported quantities (default: all).
    scene_options
        Further keyword arguments of :func:`~planecal.sim.rig_scene.ueshiba_scene`.
    runner
        Where the trials run (:class:`~planecal.sim.harness.Runner`; default in-process).
    """
    if variable not in ("sigma_px", "d_mm", "theta_deg"):
        raise InputError(f"unknown swept variable {variable!r}")
    bad = [m for m in methods if m not in METHODS]
    if bad:
        raise InputError(f"unknown method(s) {', '.join(bad)}; use {', '.join(METHODS)}")
    if int(trials) < 1:
        raise InputError(f"trials must be >= 1, got {trials}")
    settings, bounds = [], []
    for value in values:
        sg, dd, th = sigma, d, theta_deg
        if variable == "sigma_px":
            sg = float(value)
        elif variable == "d_mm":
            dd = float(value)
        else:
            th = float(value)
        scene = ueshiba_scene(d=dd, theta_deg=th, **(scene_options or {}))
        settings.append(_SweepValue(scene, sg, _truth(scene), tuple(methods)))
        bounds.append(_bound(scene, sg))
    out = (runner or Runner()).run(Study(_rig_trial, int(trials), seed, settings))
    rows = []
    for value, (crlb_rms, crlb_mae), outcomes in zip(values, bounds, out):
        qs = list(quantities) if quantities is not None else list(crlb_rms)
        errs = {m: [] for m in methods}
        fails = {m: [] for m in methods}
        ratios = {m: [] for m in methods}
        for i, oc in enumerate(outcomes):
            if isinstance(oc, TrialFailure):  # the simulation itself failed: every method fails
                for m in methods:
                    fails[m].append(str(oc))
                continue
            trial_fails, done = oc
            for m, msg in trial_fails:
                fails[m].append(msg)
            for m, fb, fr, e in done:
                if fb and m != "SMZ":
                    fails[m].append(f"trial {i}: factorisation fallback: {fb}")
                    continue
                errs[m].append([e[q] for q in qs])
                if fr is not None:
                    ratios[m].append(fr)
        mae, rms, arrays = {}, {}, {}
        for m in methods:
            a = np.asarray(errs[m], dtype=np.float64).reshape(-1, len(qs))
            arrays[m] = a
            mae[m] = {q: float(np.mean(a[:, k])) if len(a) else float("nan") for k, q in enumerate(qs)}
            rms[m] = {q: float(np.sqrt(np.mean(a[:, k] ** 2))) if len(a) else float("nan") for k, q in enumerate(qs)}
        rows.append(
            RigExperimentRow(
                variable=variable,
                value=float(value),
                methods=list(methods),
                quantities=qs,
                mae=mae,
                rms=rms,
                failures={m: len(fails[m]) for m in methods},
                trials=int(trials),
                crlb_rms={q: crlb_rms[q] for q in qs},
                crlb_mae={q: crlb_mae[q] for q in qs},
                sigma_ratio={m: float(np.median(ratios[m])) for m in methods if ratios[m]},
                failure_messages={m: fails[m] for m in methods if fails[m]},
                errors=arrays,
            )
        )
    return rows


def fig5(trials: int = 100, seed: int = 2005, *, sigmas: Sequence[float] | None = None,
         methods: Sequence[str] = ("L", "NL", "SMZ"), **kw) -> list[RigExperimentRow]:
    """E1 (Fig. 5): errors of camera 1's intrinsics (k, a, s, u0, v0) vs noise (d = 50, theta = 15).

    Default noise levels 0, 0.25, ..., 1.5 px (:data:`SIGMAS`; at 0 every method is exact), and
    the default seed, as ``docs/data/ueshiba2003_fig5.csv`` (``benchmarks/bench_rig.py``).
    """
    sig = SIGMAS if sigmas is None else sigmas
    return run_sweep("sigma_px", sig, trials=trials, seed=seed, methods=methods, quantities=E1_QUANTITIES, **kw)


def fig6(trials: int = 100, seed: int = 2005, *, sigmas: Sequence[float] | None = None,
         methods: Sequence[str] = ("L", "NL", "SMZ"), **kw) -> list[RigExperimentRow]:
    """E2 (Fig. 6): position (mm) and orientation (deg) errors of cameras 2 and 3 vs noise.

    Same simulation (and, with the same seed, the same trials) as :func:`fig5`; the defaults
    are those of ``docs/data/ueshiba2003_fig6.csv``.
    """
    sig = SIGMAS if sigmas is None else sigmas
    return run_sweep("sigma_px", sig, trials=trials, seed=seed, methods=methods, quantities=E2_QUANTITIES, **kw)


def fig7(trials: int = 100, seed: int = 2007, *, ds: Sequence[float] | None = None, sigma: float = 0.5,
         methods: Sequence[str] = ("L", "NL", "SMZ", "L-appB", "NL-appB"), **kw) -> list[RigExperimentRow]:
    """E3 (Fig. 7): focal-length error of camera 1 vs the plane separation d (0 ... 100 mm, theta = 15).

    Includes d = 0, where the paper's Appendix-B scale factors degenerate (``L-appB``,
    ``NL-appB``) and the sigma_2 refinement of docs/methods/factorization.md §4 does not (``L``, ``NL``).
    """
    vals = (0.0, 5.0, 10.0, 25.0, 50.0, 75.0, 100.0) if ds is None else ds
    return run_sweep("d_mm", vals, trials=trials, seed=seed, sigma=sigma, methods=methods, quantities=("k",), **kw)


def fig8(trials: int = 100, seed: int = 2008, *, thetas: Sequence[float] | None = None, sigma: float = 1.0,
         methods: Sequence[str] = ("L", "NL", "SMZ"), **kw) -> list[RigExperimentRow]:
    """E4 (Fig. 8): focal-length error of camera 1 vs the plane tilt theta (d = 50), with failure counts."""
    vals = (2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 45.0) if thetas is None else thetas
    return run_sweep("theta_deg", vals, trials=trials, seed=seed, sigma=sigma, methods=methods, quantities=("k",),
                     **kw)


#: CLI names -> experiment functions (``planecal simulate ueshiba2003-fig5`` ...).
EXPERIMENTS = {
    "ueshiba2003-fig5": fig5,
    "ueshiba2003-fig6": fig6,
    "ueshiba2003-fig7": fig7,
    "ueshiba2003-fig8": fig8,
}


# ---------------------------------------------------------------------- output
def _columns(rows: Sequence[RigExperimentRow]) -> list[tuple[str, str, str]]:
    r0 = rows[0]
    cols = []
    for m in r0.methods:
        for q in r0.quantities:
            cols.append((f"{m}:{q}", "mae", m + "\x00" + q))
    for q in r0.quantities:
        cols.append((f"CRLB:{q}", "crlb_mae", q))
    for m in r0.methods:
        cols.append((f"{m}:failures", "failures", m))
    return cols


def csv_table(rows: Sequence[RigExperimentRow]) -> tuple[list[str], list[list]]:
    """CSV columns and records of experiment rows (see :func:`to_csv`)."""
    cols = _columns(rows)
    records = []
    for r in rows:
        rec = [r.value]
        for _, kind, key in cols:
            if kind == "mae":
                m, q = key.split("\x00")
                rec.append(r.mae[m][q])
            elif kind == "crlb_mae":
                rec.append(r.crlb_mae[key])
            else:
                rec.append(int(r.failures[key]))
        records.append(rec)
    return [rows[0].variable] + [c[0] for c in cols], records


def to_csv(rows: Sequence[RigExperimentRow], path: str | os.PathLike | None = None, *, force: bool = False) -> str:
    """CSV of experiment rows: the swept variable, then one column per (method, quantity).

    Columns ``<method>:<quantity>`` hold the mean absolute error over the successful trials
    (units of :data:`QUANTITY_UNITS`), ``CRLB:<quantity>`` the mean absolute error of an
    efficient estimator at the Cramér-Rao bound, ``<method>:failures`` the failure counts.
    Written atomically to ``path`` if given (refusing to overwrite unless ``force``;
    :func:`~planecal.sim.harness.write_csv`); the text is returned.
    """
    if not rows:
        raise InputError("no rows to write")
    header, records = csv_table(rows)
    return write_csv(header, records, path, force=force)


def format_table(rows: Sequence[RigExperimentRow]) -> str:
    """Text table: per swept value and quantity, each method's mean absolute error, the CRLB's,
    NL's efficiency ``rms/crlb_rms`` and the failure counts."""
    if not rows:
        return "(no rows)"
    r0 = rows[0]
    lines = []
    for q in r0.quantities:
        unit = QUANTITY_UNITS.get(q, "")
        head = f"{q + (' [' + unit + ']' if unit else ''):>12} {r0.variable:>10} |" + "".join(
            f" {m:>9}" for m in r0.methods) + f" | {'CRLB':>9}"
        if "NL" in r0.methods:
            head += f" | {'NL/CRLB':>7}"
        lines += [head, "-" * len(head)]
        for r in rows:
            s = f"{'':>12} {r.value:>10g} |" + "".join(f" {r.mae[m][q]:9.4g}" for m in r.methods)
            s += f" | {r.crlb_mae[q]:9.4g}"
            if "NL" in r.methods:
                s += f" | {r.ratio('NL', q):7.3f}" if r.crlb_rms[q] > 0 else f" | {'':>7}"
            lines.append(s)
        lines.append("")
    fl = "failures: " + "; ".join(
        f"{r.value:g}: " + ", ".join(f"{m} {r.failures[m]}/{r.trials}" for m in r.methods) for r in rows)
    lines.append(fl)
    return "\n".join(lines)


def plot_rows(rows: Sequence[RigExperimentRow], path: str | os.PathLike, *, title: str = "",
              quantities: Sequence[str] | None = None, log: bool = False) -> None:
    """Plot mean absolute errors vs the swept variable, one panel per quantity (needs matplotlib)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    qs = list(quantities or rows[0].quantities)
    n = len(qs)
    ncol = min(n, 3)
    nrow = -(-n // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.2 * ncol, 3.3 * nrow), squeeze=False)
    x = [r.value for r in rows]
    styles = {"L": "o-", "NL": "s-", "SMZ": "^-", "L-appB": "o:", "NL-appB": "s:"}
    for ax, q in zip(axes.ravel(), qs):
        for m in rows[0].methods:
            ax.plot(x, [r.mae[m][q] for r in rows], styles.get(m, ".-"), label=m, ms=4)
        ax.plot(x, [r.crlb_mae[q] for r in rows], "k--", label="CRLB", lw=1)
        unit = QUANTITY_UNITS.get(q, "")
        ax.set_title(f"{q}" + (f" [{unit}]" if unit else ""))
        ax.set_xlabel(rows[0].variable)
        if log:
            ax.set_yscale("log")
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
