"""Plain-text summaries of calibration results (what the CLI prints)."""

from __future__ import annotations

import numpy as np

from ..solvers.results import CalibrationResult

__all__ = ["format_calibration", "format_value"]


def format_value(value: float, std: float | None = None) -> str:
    """``value ± std`` with as many digits as the uncertainty warrants (2 significant in std)."""
    if std is None or not np.isfinite(std) or std <= 0:
        return f"{value:.6g}"
    digits = max(0, int(-np.floor(np.log10(std))) + 1)
    if digits > 12 or abs(value) < 1e-3 or abs(value) >= 1e7:
        return f"{value:.4e} ± {std:.2e}"
    return f"{value:.{digits}f} ± {std:.{digits}f}"


def format_calibration(result: CalibrationResult, *, worst: int = 3) -> str:
    """Summary: model, parameters ± sigma, RMS, sigma0, worst views, stop reason, outliers."""
    cam = result.camera
    lines = [
        f"model {cam.model}, image {cam.image_size[0]} x {cam.image_size[1]} px, "
        f"{len(result.view_names)} views, {result.n_points} points",
    ]
    width = max(len(n) for n in cam.param_names)
    for name, value in zip(cam.param_names, cam.params):
        s = result.std.get(name, 0.0)
        if name not in result.free_names:
            if value == 0.0 and name not in ("fx", "fy", "cx", "cy"):
                continue
            lines.append(f"  {name:<{width}}  {value:.6g}  (fixed)")
        else:
            lines.append(f"  {name:<{width}}  {format_value(value, s)}")
    pf = result.paper_frame()
    if pf is not None:
        lines.append(
            "  paper frame (y up): x0 = {:.3f}, y0 = {:.3f}, P2 = {:.4e}".format(pf["x0"], pf["y0"], pf["P2"])
        )
    lines.append(f"RMS reprojection error {result.rms:.4f} px, sigma0 {result.sigma0:.4f} px "
                 f"(redundancy {result.redundancy})")
    ws = ", ".join(f"{n} {r:.3f} px" for n, r in result.worst_views(worst))
    lines.append(f"worst views: {ws}")
    lines.append(f"optimiser: {result.stop_reason} after {result.iterations} iterations")
    for name, why in (result.init or {}).get("skipped_views", {}).items():
        lines.append(f"view {name} left out: {why}")
    if result.outliers:
        lines.append(f"{len(result.outliers)} point(s) with a residual above 3 sigma0 (kept; see the result file)")
    if result.board is not None:
        bs = result.board_std
        lines.append(f"board refined: {len(result.board)} points, median std {np.median(bs):.3g} (board units)")
    return "\n".join(lines)


def format_rig(rig) -> str:
    """Summary of a :class:`~planecal.solvers.rig.RigResult`: per camera intrinsics ± sigma,
    poses relative to the reference with their sigma, RMS per camera and the worst frames."""
    lines = [
        f"rig of {len(rig.cameras)} cameras, {len(rig.frames)} frames, method {rig.method}, "
        f"reference {rig.reference}",
    ]
    for name, cam in rig.cameras.items():
        c = cam.camera
        lines.append(f"camera {name}: model {c.model}, {c.image_size[0]} x {c.image_size[1]} px, "
                     f"{len(cam.view_names)} views, RMS {cam.rms:.4f} px")
        for pname, value in zip(c.param_names, c.params):
            if pname in cam.free_names:
                lines.append(f"  {pname:<5} {format_value(value, cam.std.get(pname))}")
        if name != rig.reference:
            p = rig.cam_from_ref[name]
            s = rig.std[name]
            rv = np.degrees(p.rotvec)
            lines.append(
                "  cam_from_ref: rotvec [deg] "
                + ", ".join(format_value(v, e) for v, e in zip(rv, s["rotvec_deg"]))
            )
            lines.append("                t " + ", ".join(format_value(v, e) for v, e in zip(p.t, s["t"])))
            lines.append(f"                baseline {np.linalg.norm(p.center):.4f}")
    worst = sorted(rig.frame_rms.items(), key=lambda kv: -kv[1])[:3]
    lines.append(f"RMS reprojection error {rig.rms:.4f} px, sigma0 {rig.sigma0:.4f} px (redundancy {rig.redundancy})")
    lines.append("worst frames: " + ", ".join(f"{n} {r:.3f} px" for n, r in worst))
    lines.append(f"optimiser: {rig.stop_reason} after {rig.iterations} iterations")
    fb = rig.init.get("fallback") if isinstance(rig.init, dict) else None
    if fb:
        lines.append(f"note: initialisation fell back to {fb}")
    if rig.outliers:
        lines.append(f"{len(rig.outliers)} point(s) with a residual above 3 sigma0 (kept; see the result file)")
    return "\n".join(lines)
