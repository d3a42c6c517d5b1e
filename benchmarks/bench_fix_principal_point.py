"""The cost of ``fix_principal_point`` (``--fix-principal-point``) beside OpenCV's ``CALIB_FIX_PRINCIPAL_POINT``.

docs/weak_data.md, "A fixed principal point": with ``fix_principal_point=True`` planecal solves with
``(cx, cy)`` held at the image centre and then once more with them free, from that solution, to test
whether the views reject the held centre (:func:`planecal.solvers.aspect.fixed_centre_warnings`). This
measures what that second solve costs. Usage::

    python benchmarks/bench_fix_principal_point.py            # 20 and 500 views, 9 / 3 alternated repeats
    python benchmarks/bench_fix_principal_point.py --quick    # smoke run

The data are those of ``bench_single.py``'s speed part (a 1280 x 960 camera with barrel distortion, a
10 x 7 grid at 30 mm, 0.3 px noise); its principal point (652, 471) is 12.5, -8.5 px from the image
centre, so the check warns. Also timed: the same data with the principal point at the centre (the held
value right: the second solve starts at its optimum). Four calls, alternated: planecal with and without
``fix_principal_point``, ``cv2.calibrateCamera`` with and without ``CALIB_FIX_PRINCIPAL_POINT`` (which
holds the centre of the camera matrix OpenCV builds itself: the image centre).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import cv2

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_fix_aspect import print_table, time_held  # noqa: E402
from bench_single import SPEED_CAMERA  # noqa: E402


def run(views: int, repeats: int, centred: bool, seed: int) -> dict:
    cam = SPEED_CAMERA
    W, H = cam.image_size
    if centred:
        p = list(cam.params)
        p[2], p[3] = (W - 1) / 2.0, (H - 1) / 2.0
        cam = dataclasses.replace(cam, params=tuple(p))
    timing, results = time_held(cam, views, repeats, seed, "planecal fix_pp", {"fix_principal_point": True},
                                "OpenCV FIX_PP", cv2.CALIB_FIX_PRINCIPAL_POINT)
    return {"views": views, "offset": (cam.params[2] - (W - 1) / 2.0, cam.params[3] - (H - 1) / 2.0),
            "min_s": {k: t.min for k, t in timing.items()},
            "warned": any("principal point held" in w for w in results["planecal fix_pp"].warnings)}


def _row(r: dict) -> str:
    t = r["min_s"]
    return (f"| {r['views']} | {r['offset'][0]:.1f}, {r['offset'][1]:.1f} | {t['planecal']:.3f} s | "
            f"{t['planecal fix_pp']:.3f} s | {t['planecal fix_pp'] / t['planecal']:.2f}x | "
            f"{t['OpenCV']:.3f} s | {t['OpenCV FIX_PP']:.3f} s | "
            f"{t['planecal fix_pp'] / t['OpenCV FIX_PP']:.2f} | {r['warned']} |")


def main(argv=None) -> int:
    return print_table(argv, __doc__, 20261218,
                       "| views | centre offset [px] | planecal | planecal fix_pp | extra | OpenCV | "
                       "OpenCV FIX_PRINCIPAL_POINT | fix_pp / OpenCV's | warned |", (False, True), run, _row)


if __name__ == "__main__":
    raise SystemExit(main())
