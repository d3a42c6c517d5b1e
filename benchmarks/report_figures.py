"""The figures and tables of docs/report.md: report screenshots, projection uncertainty against Monte
Carlo, and the diff of the OpenCV sample camera calibrated from two disjoint halves of its images.

Writes ``docs/figures/report_single.png``, ``report_rig.png``, ``report_twoplane.png`` (screenshots of
the reports in headless Chromium), ``report_diff_opencv_left.png`` (the diff page) and prints the
Markdown tables of docs/report.md.

Usage::

    python benchmarks/report_figures.py [--trials 400] [--skip-screenshots]

The Monte-Carlo tables: (1) a synthetic OpenCV camera (tests/report/conftest.py's) calibrated from 12
views, re-calibrated ``--trials`` times with planecal.calibrate (initialisation included) from new
noise on the same views; (2) the OpenCV sample camera (13 left images): parametric bootstrap, the
bundle re-solved from re-noised fitted observations (monte_carlo_projection); (3) the right camera of
the OpenCV stereo sample as a rig (bootstrap).
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

import planecal
from planecal.models import Camera
from planecal.report.browser import open_in_chromium
from planecal.report.diff import image_grid, projection_diff
from planecal.report.html import render_diff_page, write_report
from planecal.report.uncertainty import monte_carlo_projection, reproject, rms_stdev
from planecal.sim.scene import planar_grid, random_views, synthesize
from planecal.solvers.reconstruct import rebuild_bundle

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "data" / "opencv_stereo_chessboard"
FIG = ROOT / "docs" / "figures"
TARGET = "chessboard:9x6:30mm"


def _frame(name: str) -> str:
    return str(int("".join(ch for ch in Path(name).stem if ch.isdigit())))


def opencv_left():
    t = planecal.parse_target(TARGET)
    return planecal.detect_images(sorted(str(p) for p in DATA.glob("left*.jpg")), t)


def opencv_rig():
    t = planecal.parse_target(TARGET)
    cams = {}
    for side in ("left", "right"):
        obs = planecal.detect_images(sorted(str(p) for p in DATA.glob(f"{side}*.jpg")), t)
        for v in obs.views:
            v.name = _frame(v.name)
        cams[side] = obs
    return planecal.calibrate_rig(planecal.RigObservations(cams))


def twoplane():
    from planecal.sim.experiments.weima1994 import VARIANTS, simulate_replica

    rep = simulate_replica(VARIANTS["radial"], np.random.default_rng(5))
    obs = rep.observations["left"]
    keep = [i for i, v in enumerate(obs.views) if v.name in ("Dis36", "Dis71")]
    return planecal.calibrate_twoplane(obs.subset(keep)).camera


def screenshot(html_path: Path, png: Path, height: int = 2600, hide: tuple[str, ...] = ()) -> None:
    """A screenshot of the top of the page, optionally with some sections hidden (a copy is shot)."""
    from PIL import Image

    raw = png.with_suffix(".raw.png")
    if hide:
        css = "".join(f"#{h}{{display:none}}" for h in hide)
        shown = html_path.with_name(html_path.stem + ".shown.html")
        shown.write_text(html_path.read_text().replace("</style>", css + "</style>", 1))
        html_path = shown
    run = open_in_chromium(html_path, screenshot=raw, window=(1400, height))
    if run.console:
        sys.exit(f"console messages in {html_path}: {run.console[:2]}")
    im = Image.open(raw)
    im = im.resize((1000, int(im.height * 1000 / im.width)), Image.LANCZOS)
    im.save(png, optimize=True)
    raw.unlink()
    print(f"-> {png} ({png.stat().st_size // 1024} kB; sections {run.body_attributes().get('data-report-ok')})")


def table(rows, header) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def grid_rows(q, pred, mc):
    rows = []
    for (u, v), p, m in zip(q, pred, mc):
        rows.append([f"({u:.0f}, {v:.0f})", f"{p:.4f}", f"{m:.4f}", f"{m / p:.3f}"])
    return rows


def mc_synthetic(trials: int) -> None:
    cam = Camera("opencv5", np.array([530.0, 531.0, 321.0, 238.0, 0.0, -0.28, 0.07, 0.001, -0.0005, 0.0]),
                 (640, 480))
    board = planar_grid(9, 6, 30.0)
    rng = np.random.default_rng(21)
    poses = random_views(rng, 12, cam, board, distance=(350.0, 500.0))
    sigma = 0.2
    res0 = planecal.calibrate(synthesize(cam, poses, board, sigma, rng))
    rb0 = rebuild_bundle(res0)
    q = image_grid(cam.image_size, (5, 4)).reshape(-1, 2)
    q = np.clip(q, 40, None)
    q[:, 0] = np.minimum(q[:, 0], 600)
    q[:, 1] = np.minimum(q[:, 1], 440)
    dists = (400.0, None)
    pred = {d: planecal.projection_uncertainty(res0, q, d) * (sigma / res0.sigma0) for d in dists}
    samples = {d: [] for d in dists}
    for _ in range(trials):
        st = rebuild_bundle(planecal.calibrate(synthesize(cam, poses, board, sigma, rng))).state
        for d in dists:
            samples[d].append(reproject(rb0, st, q, d))
    for d in dists:
        s = np.array(samples[d])
        dev = s - s.mean(0)
        mc = rms_stdev(np.einsum("tni,tnj->nij", dev, dev) / (trials - 1))
        ok = np.isfinite(pred[d]) & np.isfinite(mc)
        where = "infinity" if d is None else f"{d:g} mm"
        print(f"\nSynthetic camera, {trials} full re-calibrations, distance {where} "
              f"(max |ratio - 1| = {np.max(np.abs(mc[ok] / pred[d][ok] - 1)):.3f}):\n")
        print(table(grid_rows(q[ok], pred[d][ok], mc[ok]), ["pixel", "predicted sigma [px]", "Monte Carlo [px]",
                                                              "ratio"]))


def mc_bootstrap(result, label: str, trials: int, camera=None, distances=(None,)) -> None:
    size = (result.cameras[camera].camera if camera else result.camera).image_size
    q = image_grid(size, (5, 4)).reshape(-1, 2)
    q = np.clip(q, 40, None)
    q[:, 0] = np.minimum(q[:, 0], size[0] - 40)
    q[:, 1] = np.minimum(q[:, 1], size[1] - 40)
    for d in distances:
        mc = monte_carlo_projection(result, q, d, camera=camera, trials=trials, seed=1)
        ok = np.isfinite(mc.predicted) & np.isfinite(mc.stdev)
        where = "infinity" if d is None else f"{d:g} mm"
        print(f"\n{label}, {trials} bootstrap re-solves, distance {where} "
              f"(max |ratio - 1| = {np.max(np.abs(mc.stdev[ok] / mc.predicted[ok] - 1)):.3f}):\n")
        print(table(grid_rows(q[ok], mc.predicted[ok], mc.stdev[ok]),
                    ["pixel", "predicted sigma [px]", "Monte Carlo [px]", "ratio"]))


def diff_experiment(left, shots: bool) -> None:
    a = planecal.calibrate(left.subset(list(range(0, len(left), 2))))
    b = planecal.calibrate(left.subset(list(range(1, len(left), 2))))
    d = projection_diff(a, b, grid=(40, 30))
    print(f"\nOpenCV sample, left camera: A = views {', '.join(left.names[0::2])}; "
          f"B = views {', '.join(left.names[1::2])}\n")
    from planecal.report.html import diff_rows

    print(table([list(r) for r in diff_rows(d)], ["", "difference [px]", "predicted [px]"]))
    print(f"\nA: fx {a.params['fx']:.2f} ± {a.std['fx']:.2f}, k1 {a.params['k1']:.4f} ± {a.std['k1']:.4f}, "
          f"RMS {a.rms:.3f}; B: fx {b.params['fx']:.2f} ± {b.std['fx']:.2f}, k1 {b.params['k1']:.4f} ± "
          f"{b.std['k1']:.4f}, RMS {b.rms:.3f}")
    if shots:
        with tempfile.TemporaryDirectory() as tmp:
            page = Path(tmp) / "diff.html"
            page.write_text(render_diff_page(d, "left, even views", "left, odd views"))
            screenshot(page, FIG / "report_diff_opencv_left.png", height=1900)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--trials", type=int, default=400)
    ap.add_argument("--skip-screenshots", action="store_true")
    a = ap.parse_args()
    left = opencv_left()
    single = planecal.calibrate(left)
    rig = opencv_rig()
    if not a.skip_screenshots:
        with tempfile.TemporaryDirectory() as tmp:
            for kind, res in (("single", single), ("rig", rig), ("twoplane", twoplane())):
                page = write_report(res, Path(tmp) / f"{kind}.html")
                # for the rig, its own sections (per camera, per frame) rather than its parameter tables
                screenshot(page, FIG / f"report_{kind}.png", hide=("parameters",) if kind == "rig" else ())
    diff_experiment(left, not a.skip_screenshots)
    mc_synthetic(a.trials)
    mc_bootstrap(single, "OpenCV sample camera (13 left images)", a.trials, distances=(None, 400.0))
    mc_bootstrap(rig, "OpenCV stereo sample as a rig, camera right", a.trials, camera="right", distances=(400.0,))
    return 0


if __name__ == "__main__":
    sys.exit(main())
