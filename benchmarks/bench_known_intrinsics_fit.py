"""Known rig intrinsics with fx off by a factor: the focal length their views imply, and what
calibrate_rig does (the figures of planecal.solvers.known_intrinsics.FOCAL_FIT_FACTOR / PNP_RMS_LIMIT).

72 synthetic 2-camera rigs (pinhole and opencv5; 3, 5, 8 frames; tilts up to 10, 25, 45 degrees;
0.2 and 1 px noise; two seeds each); camera 0's intrinsics given with fx, fy times 1, 1.2, 0.8,
2, 0.5, 100, 0.01. Prints per factor the range of given fx / implied focal length and the
outcomes of calibrate_rig. Run: PYTHONPATH=src python benchmarks/bench_known_intrinsics_fit.py (~2 min).
"""

import argparse

import numpy as np

from planecal import PlanecalError, calibrate_rig
from planecal.models import Camera
from planecal.sim.rig_scene import random_rig_scene, synthesize
from planecal.solvers.known_intrinsics import implied_focal

argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()  # (--help; no options)
facs = [1.0, 1.2, 0.8, 2.0, 0.5, 100.0, 0.01]
ratios = {f: [] for f in facs}
outcome = {f: {} for f in facs}
k = 0
for model in ("pinhole", "opencv5"):
    for frames in (3, 5, 8):
        for tilt in (10.0, 25.0, 45.0):
            for noise in (0.2, 1.0):
                for _seed in range(2):
                    k += 1
                    rng = np.random.default_rng(1000 + k)
                    sc = random_rig_scene(2, frames, rng, skew=False, model=model, max_tilt_deg=tilt)
                    ro = synthesize(sc, noise, rng)
                    n, true = sc.names[0], sc.cameras[0]
                    for fac in facs:
                        p = true.params.copy()
                        p[:2] *= fac
                        cam = Camera(true.model, p, true.image_size)
                        f = implied_focal(cam, ro.cameras[n])
                        ratios[fac].append(cam.K[0, 0] / f)
                        if fac in (1.0, 1.2, 0.8, 100.0, 0.01):
                            try:
                                calibrate_rig(ro, intrinsics={n: cam})
                                o = "ok"
                            except PlanecalError as e:
                                o = type(e).__name__ + (": fit" if "do not fit" in e.message else ": " + e.message[:50])
                            outcome[fac][o] = outcome[fac].get(o, 0) + 1
print("sets", k)
for fac in facs:
    r = np.array(ratios[fac])
    print(f"x{fac}: ratio min {np.nanmin(r):.3g} median {np.nanmedian(r):.3g} max {np.nanmax(r):.3g} "
          f"nan {np.isnan(r).sum()}  {outcome[fac]}")
