"""The cost of ``fix_aspect`` (``--fix-aspect``) beside OpenCV's ``CALIB_FIX_ASPECT_RATIO``.

Issue 10 (the fixed aspect ratio's check, docs/weak_data.md "A fixed aspect ratio"): with
``fix_aspect=True`` planecal solves the problem with ``fy = r fx`` and then once more with ``fy``
free, from that solution, to test whether the views contradict the ratio
(:mod:`planecal.solvers.aspect`). This measures what that second solve costs. Usage::

    python benchmarks/bench_fix_aspect.py            # 20 and 500 views, 9 / 3 alternated repeats
    python benchmarks/bench_fix_aspect.py --quick    # smoke run

The data are those of ``bench_single.py``'s speed part (a 1280 x 960 camera of fy/fx = 0.998 with
barrel distortion, a 10 x 7 grid at 30 mm, 0.3 px noise), so the ratio held (1, square pixels,
as OpenCV without a start) is wrong by 0.2 %: the check solves with ``fy`` free and warns at
20 views and more. Also timed: the same data with ``fx = fy`` in the truth (the ratio right: the
check's second solve starts at its optimum). Four calls, alternated: planecal with and without
``fix_aspect``, ``cv2.calibrateCamera`` with and without ``CALIB_FIX_ASPECT_RATIO`` (both tools
estimate fx [fy] cx cy k1 k2 p1 p2 k3, skew 0).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_single import SPEED_BOARD_PITCH, SPEED_CAMERA, SPEED_POSES, grid, random_dataset  # noqa: E402
from common import machine_info, time_interleaved  # noqa: E402
from planecal import calibrate  # noqa: E402


def time_held(cam, views: int, repeats: int, seed: int, label: str, held: dict, cv_label: str, cv_flag: int):
    """The four calls of these benchmarks on ``bench_single``'s speed data of ``cam``, alternated
    (:func:`common.time_interleaved`): planecal without and with the option ``held`` (``label``),
    ``cv2.calibrateCamera`` without and with ``cv_flag`` (``cv_label``). Returns (timing, results)."""
    ds = random_dataset(np.random.default_rng([seed, views]), cam, grid(10, 7, SPEED_BOARD_PITCH), views,
                        SPEED_POSES, 0.3)
    obs = ds.observations()
    obj, img = ds.opencv_inputs()
    size = cam.image_size
    fns = {
        "planecal": lambda: calibrate(obs),
        label: lambda: calibrate(obs, **held),
        "OpenCV": lambda: cv2.calibrateCamera(obj, img, size, None, None),
        cv_label: lambda: cv2.calibrateCamera(obj, img, size, None, None, flags=cv_flag),
    }
    return time_interleaved(fns, repeats, warmup=1)


def print_table(argv, doc: str, seed: int, header: str, variants, run, row) -> int:
    """The command line of these benchmarks (``--quick``, ``--seed``) and their table: ``run(views,
    repeats, variant, seed)`` for 20 and 500 views (``--quick``: 20 and 100) and each variant, one
    ``row(result)`` each under the ``|``-separated ``header``."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=seed)
    a = ap.parse_args(argv)
    m = machine_info()
    print(f"machine: {m['cpu_model']}, {m['usable_cpus']} CPUs, load {m['load_average_1_5_15']}")
    plan = [(20, 3), (100, 1)] if a.quick else [(20, 9), (500, 3)]
    print(header)
    print("|" + "---|" * (header.count("|") - 1))
    for views, reps in plan:
        for variant in variants:
            print(row(run(views, reps, variant, a.seed)), flush=True)
    return 0


def run(views: int, repeats: int, square: bool, seed: int) -> dict:
    cam = SPEED_CAMERA
    if square:
        p = list(cam.params)
        p[1] = p[0]
        cam = dataclasses.replace(cam, params=tuple(p))
    timing, results = time_held(cam, views, repeats, seed, "planecal fix_aspect", {"fix_aspect": True},
                                "OpenCV FIX_ASPECT_RATIO", cv2.CALIB_FIX_ASPECT_RATIO)
    r_fix = results["planecal fix_aspect"]
    return {"views": views, "truth fy/fx": cam.params[1] / cam.params[0],
            "min_s": {k: t.min for k, t in timing.items()}, "median_s": {k: t.median for k, t in timing.items()},
            "aspect_warned": any("aspect" in w for w in r_fix.warnings),
            "rms": {"planecal": results["planecal"].rms, "planecal fix_aspect": r_fix.rms,
                    "OpenCV": results["OpenCV"][0], "OpenCV FIX_ASPECT_RATIO": results["OpenCV FIX_ASPECT_RATIO"][0]}}


def _row(r: dict) -> str:
    t = r["min_s"]
    return (f"| {r['views']} | {r['truth fy/fx']:.4f} | {t['planecal']:.3f} s | {t['planecal fix_aspect']:.3f} s | "
            f"{t['planecal fix_aspect'] / t['planecal']:.2f}x | {t['OpenCV']:.3f} s | "
            f"{t['OpenCV FIX_ASPECT_RATIO']:.3f} s | "
            f"{t['planecal fix_aspect'] / t['OpenCV FIX_ASPECT_RATIO']:.2f} | {r['aspect_warned']} |")


def main(argv=None) -> int:
    return print_table(argv, __doc__, 20261217,
                       "| views | truth fy/fx | planecal | planecal fix_aspect | extra | OpenCV | "
                       "OpenCV FIX_ASPECT_RATIO | fix_aspect / OpenCV's | aspect warned |", (False, True), run, _row)


if __name__ == "__main__":
    raise SystemExit(main())
