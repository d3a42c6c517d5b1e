"""Plain-text summaries of calibration results (what the CLI prints)."""

from __future__ import annotations

import numpy as np

from ..solvers.results import CalibrationResult

__all__ = ["format_calibration", "format_rig", "format_value", "parameter_entries", "parameter_lines", "baseline",
           "sigma0_text", "held_parameters"]


def format_value(value: float, std: float | None = None) -> str:
    """``value ± std`` with as many digits as the uncertainty warrants (2 significant in std)."""
    if std is None or not np.isfinite(std) or std <= 0:
        return f"{value:.6g}"
    digits = max(0, int(-np.floor(np.log10(std))) + 1)
    if digits > 12 or abs(value) < 1e-3 or abs(value) >= 1e7:
        return f"{value:.4e} ± {std:.2e}"
    return f"{value:.{digits}f} ± {std:.{digits}f}"


def sigma0_text(sigma0: float, redundancy: int, why: str = "") -> str:
    """``sigma0 0.1234 px (redundancy R)``, or ``sigma0 not estimated (WHY)`` when it is not finite (no
    adjustment, e.g. a rig with ``--refine none``, or no redundancy): "nan" is not a value for a user."""
    if np.isfinite(sigma0):
        return f"sigma0 {sigma0:.4f} px (redundancy {redundancy})"
    return f"sigma0 not estimated ({why or f'redundancy {redundancy}'})"


def parameter_entries(camera, free_names, std: dict, *, tied_aspect: bool = False,
                      estimated_by: dict | None = None) -> list[tuple[str, str, str]]:
    """``(name, value text, how)`` per model parameter: how it was estimated ("" for a parameter of the
    final adjustment, in ``free_names`` and the covariance).

    ``estimated_by`` (a result's ``options["estimated_by"]``): parameter -> how it was estimated outside
    the final adjustment, e.g. an earlier stage of Tsai's method ("centre search"), a tie ("tied: fx = sx
    fy, sx given") or a closed form without covariance ("closed form, no standard deviation"); an infinite
    std adds "standard deviation unbounded: not determined". With ``tied_aspect`` (``fix_aspect``) ``fy``
    moves with ``fx``: "tied to fx, fy/fx fixed". Anything else: "fixed" (skew and distortion terms held
    at 0 included).
    """
    stages = estimated_by if isinstance(estimated_by, dict) else {}
    out = []
    for name, value in zip(camera.param_names, camera.params):
        s = std.get(name)
        if name in free_names:
            out.append((name, format_value(value, s), ""))
        elif isinstance(stages.get(name), str):
            unbounded = s is not None and np.isinf(s)  # (NaN: no std available, which the stage text says)
            out.append((name, format_value(value, s), stages[name]
                        + ("; standard deviation unbounded: not determined" if unbounded else "")))
        elif name == "fy" and tied_aspect:
            text = format_value(value, s) if s is not None and np.isfinite(s) and s > 0 else f"{value:.6g}"
            out.append((name, text, "tied to fx, fy/fx fixed"))
        else:
            out.append((name, f"{value:.6g}", "fixed"))
    return out


def parameter_lines(camera, free_names, std: dict, *, tied_aspect: bool = False, indent: str = "  ",
                    estimated_by: dict | None = None) -> list[str]:
    """One line per model parameter: ``value ± std`` if estimated, else ``value (how)``
    (:func:`parameter_entries`: "fixed", "tied to fx, ...", or the way ``estimated_by`` names)."""
    width = max(len(n) for n in camera.param_names)
    return [f"{indent}{name:<{width}}  {text}" + (f"  ({how})" if how else "")
            for name, text, how in parameter_entries(camera, free_names, std, tied_aspect=tied_aspect,
                                                     estimated_by=estimated_by)]


def skipped_lines(observations, *, names_shown: int = 8) -> list[str]:
    """The images (or views) an observations file records as skipped, grouped by reason, one line per
    reason: ``"2 images skipped: left10.jpg, left15.jpg (chessboard ... not found)"`` (at most
    ``names_shown`` names per reason, then how many more); ``[]`` when none were skipped."""
    skipped = list(getattr(observations, "skipped", None) or [])
    if not skipped:
        return []
    reasons = getattr(observations, "skipped_reasons", None) or {}
    groups: dict[str, list[str]] = {}
    for name in skipped:
        groups.setdefault(str(reasons.get(name) or "no reason recorded"), []).append(str(name))
    lines = []
    for why, names in groups.items():
        shown = ", ".join(names[:names_shown]) + (f" and {len(names) - names_shown} more" if len(names) > names_shown
                                                  else "")
        lines.append(f"{len(names)} image{'s' if len(names) > 1 else ''} skipped: {shown} ({why})")
    return lines


def _nothing_removed(options) -> list[str]:
    """The line saying that outlier rejection ran and removed nothing (it said nothing at all)."""
    rej = (options or {}).get("reject_outliers")
    if not isinstance(rej, dict) or "k" not in rej:
        return []
    return [f"outlier rejection at {rej['k']:g} sigma0: no point above it, none removed"]


def format_calibration(result: CalibrationResult, *, worst: int = 3) -> str:
    """Summary: model, every parameter (± sigma, or fixed), RMS, sigma0, worst views, stop reason, outliers."""
    cam = result.camera
    lines = [
        f"model {cam.model}, image {cam.image_size[0]} x {cam.image_size[1]} px, "
        f"{len(result.view_names)} views, {result.n_points} points",
    ]
    opts = result.options if isinstance(result.options, dict) else {}
    lines += parameter_lines(cam, result.free_names, result.std, tied_aspect=bool(opts.get("fix_aspect")),
                             estimated_by=opts.get("estimated_by"))
    pf = result.paper_frame()
    if pf is not None:
        lines.append(
            "  paper frame (y up): x0 = {:.3f}, y0 = {:.3f}, P2 = {:.4e}".format(pf["x0"], pf["y0"], pf["P2"])
        )
    lines.append(f"RMS reprojection error {result.rms:.4f} px, {sigma0_text(result.sigma0, result.redundancy)}")
    ws = ", ".join(f"{n} {r:.3f} px" for n, r in result.worst_views(worst))
    lines.append(f"worst views: {ws}")
    lines.append(f"optimiser: {result.stop_reason} after {result.iterations} iterations")
    for name, why in (result.init or {}).get("skipped_views", {}).items():
        lines.append(f"view {name} left out: {why}")
    if result.outliers:
        lines.append(f"{len(result.outliers)} point(s) with a residual coordinate above 3 sigma0 "
                     "(kept; see the result file)")
    if result.board is not None:
        bs = result.board_std
        lines.append(f"board refined: {len(result.board)} points, median std {np.median(bs):.3g} (board units)")
    starts = (result.init or {}).get("starts") or []
    if len(starts) > 1:
        def cost(r):
            return f"cost {r['cost']:.6g}" if np.isfinite(r.get("cost", np.nan)) else r.get("status", "")

        lines.append(f"start: {result.init.get('start')} won; " + "; ".join(f"{r['start']}: {cost(r)}" for r in starts))
    if result.removed_points:
        lines.append(f"{len(result.removed_points)} point(s) removed as outliers (removed_points in the result file)")
    else:
        lines += _nothing_removed(result.options)
    pick = (result.init or {}).get("distortion_selection")
    if pick:
        lines.append(f"distortion chosen automatically: {','.join(pick['chosen']) or 'none'} ({pick['reason']})")
    sel = (result.init or {}).get("model_selection")
    if sel:
        lines.append(f"model chosen automatically: {sel['chosen']}, {sel['reason']}")
        lines.append("  candidate        RMS px   sigma0 px   held-out RMS px")
        for c in sel["candidates"]:
            if "error" in c:
                lines.append(f"  {c['model']:<14} failed: {c['error']}")
            else:
                lines.append(f"  {c['model']:<14} {c['rms']:8.4f}   {c['sigma0']:9.4f}   {c['held_out_rms']:15.4f}")
    lines += [f"WARNING: {w}" for w in result.warnings]
    return "\n".join(lines)


def baseline(rig, name: str) -> tuple[float, float]:
    """Distance of camera ``name``'s centre from the reference camera's, and its standard deviation.

    The centre is ``-R^T t`` of ``cam_from_ref``, so the distance is ``|t|``; its variance is
    ``u^T Cov(t) u`` with ``u = t/|t|`` (first order), from the (6, 6) extrinsic covariance.
    Board units; NaN std when no covariance is available.
    """
    t = np.asarray(rig.cam_from_ref[name].t, dtype=np.float64)
    d = float(np.linalg.norm(t))
    cov = rig.extrinsic_cov.get(name) if isinstance(rig.extrinsic_cov, dict) else None
    if cov is None or d == 0:
        return d, float("nan")
    u = t / d
    var = float(u @ np.asarray(cov, dtype=np.float64)[3:, 3:] @ u)
    return d, float(np.sqrt(var)) if var >= 0 else float("nan")


def held_parameters(rig, name: str) -> tuple[dict, dict | None]:
    """``(std, estimated_by)`` for :func:`parameter_entries` of rig camera ``name``: where the joint
    refinement held its intrinsics at an estimate whose covariance the result records
    (``options["held_covariance"]``: intrinsics given with a covariance and kept fixed, or the per-camera
    start of ``refine="poses"``), their standard deviations from that covariance and how they were
    obtained, which the page and ``show`` print instead of "fixed" (the poses' standard deviations and the
    projection uncertainty include that covariance). Otherwise the camera's own ``std`` and None."""
    cam = rig.cameras[name]
    opts = rig.options if isinstance(rig.options, dict) else {}
    rec = (opts.get("held_covariance") or {}).get(name)
    try:
        names = [str(n) for n in rec["names"]]
        C = np.asarray(rec["covariance"], dtype=np.float64)
        if C.shape != (len(names), len(names)):
            raise ValueError
    except (TypeError, KeyError, ValueError):  # (none recorded, or not in this form: as before)
        return cam.std, None
    given = ((opts.get("intrinsics") or {}).get(name) or {}).get("source")
    how = f"held as given in {given}" if given else "held at the camera's own calibration, the start"
    std = dict(cam.std)
    std.update({n: float(np.sqrt(max(C[i, i], 0.0))) for i, n in enumerate(names)})
    return std, {n: how for n in names if n not in cam.free_names}


def format_rig(rig) -> str:
    """Summary of a :class:`~planecal.solvers.rig.RigResult`: per camera every intrinsic (± sigma or
    fixed), poses relative to the reference with their sigma, the baseline with its unit and sigma,
    RMS per camera and the worst frames."""
    opts = rig.options if isinstance(rig.options, dict) else {}
    unit = opts.get("units") or "board units"
    lines = [
        f"rig of {len(rig.cameras)} cameras, {len(rig.frames)} frames, method {rig.method}, "
        f"reference {rig.reference}",
    ]
    refine = opts.get("refine")
    if refine == "poses":
        start = "per-camera SMZ calibrations" if rig.method == "smz" else "linear start"
        held = "; their covariance included in the poses' standard deviations" if opts.get("held_covariance") else ""
        lines.append(f"intrinsics held at the {start} in the joint refinement (--refine full refines them){held}")
    elif refine == "none":
        lines.append("no joint refinement: the linear start (--refine full refines it)")
    for name, k in (opts.get("intrinsics") or {}).items():  # intrinsics calibrated beforehand
        if k.get("fixed"):
            how = "kept fixed" + (", their covariance included in the poses' standard deviations"
                                  if k.get("propagated") else "")
        elif k.get("prior"):
            how = "refined, with the file's covariance as a prior"
        else:
            how = "refined from them"
        lines.append(f"camera {name}: intrinsics given ({k.get('source')}), {how}")
    for name, cam in rig.cameras.items():
        c = cam.camera
        lines.append(f"camera {name}: model {c.model}, {c.image_size[0]} x {c.image_size[1]} px, "
                     f"{len(cam.view_names)} views, RMS {cam.rms:.4f} px")
        tied = opts.get("fix_aspect", {})
        tied = bool(tied.get(name)) if isinstance(tied, dict) else bool(tied)
        std, held = held_parameters(rig, name)
        lines += parameter_lines(c, cam.free_names, std, tied_aspect=tied, estimated_by=held)
        if name != rig.reference:
            p = rig.cam_from_ref[name]
            s = rig.std[name]
            rv = np.degrees(p.rotvec)
            lines.append(
                "  cam_from_ref: rotvec [deg] "
                + ", ".join(format_value(v, e) for v, e in zip(rv, s["rotvec_deg"]))
            )
            lines.append(f"                t [{unit}] " + ", ".join(format_value(v, e) for v, e in zip(p.t, s["t"])))
            b, bs = baseline(rig, name)
            lines.append(f"                baseline {format_value(b, bs)} {unit}")
    worst = sorted(rig.frame_rms.items(), key=lambda kv: -kv[1])[:3]
    lines.append(f"RMS reprojection error {rig.rms:.4f} px, "
                 + sigma0_text(rig.sigma0, rig.redundancy, "no joint refinement" if refine == "none" else ""))
    lines.append("worst frames: " + ", ".join(f"{n} {r:.3f} px" for n, r in worst))
    lines.append(f"optimiser: {rig.stop_reason} after {rig.iterations} iterations")
    fb = rig.init.get("fallback") if isinstance(rig.init, dict) else None
    if fb:
        lines.append(f"note: initialisation fell back to {fb}")
    turned = rig.init.get("turned_views") if isinstance(rig.init, dict) else None
    if turned:
        lines.append("note: the board looks the same turned, so its point order follows each image; turned to agree "
                     "with the other cameras: " + "; ".join(f"camera {n}: {len(f)} view(s)" for n, f in turned.items()))
    if rig.outliers:
        lines.append(f"{len(rig.outliers)} point(s) with a residual coordinate above 3 sigma0 "
                     "(kept; see the result file)")
    if rig.removed_points:
        per = {}
        for p in rig.removed_points:
            per[p[0]] = per.get(p[0], 0) + 1
        lines.append(f"{len(rig.removed_points)} point(s) removed as outliers ("
                     + ", ".join(f"camera {n}: {k}" for n, k in per.items()) + "; removed_points in the result file)")
    else:
        lines += _nothing_removed(getattr(rig, "options", None))
    lines += [f"WARNING: {w}" for w in rig.warnings]
    return "\n".join(lines)
