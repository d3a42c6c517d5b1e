"""Two-plane benchmark: the wall time of one ``calibrate_twoplane`` call (Wei & Ma 1994).

Usage::

    python benchmarks/bench_twoplane.py               # 20 repeats per configuration
    python benchmarks/bench_twoplane.py --repeats 5

Data: one noisy realisation of the replica of Wei & Ma's experiment
(:func:`planecal.sim.experiments.weima1994.simulate_replica`, seed 0), its first camera, the two
calibration planes ``Dis36`` and ``Dis71``. Timed, alternately with repeats (min and median wall
time): mapping orders 1, 2 and 3, each without and with the perspectivity constraint. A wall-clock
figure depends on the machine and its load; compare configurations within one run.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from common import format_table, time_interleaved  # noqa: E402
from planecal.sim.experiments.weima1994 import simulate_replica  # noqa: E402
from planecal.solvers.twoplane import calibrate_twoplane  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args(argv)
    rep = simulate_replica(rng=np.random.default_rng(0))
    obs = next(iter(rep.observations.values()))
    fns = {}
    for order in (1, 2, 3):
        for pers in (False, True):
            fns[f"order {order}{' + perspectivity' if pers else ''}"] = (
                lambda o=order, p=pers: calibrate_twoplane(obs, planes=("Dis36", "Dis71"), order=o, perspectivity=p))
    times, last = time_interleaved(fns, args.repeats)
    rows = [[name, f"{t.min * 1e3:.1f}", f"{t.median * 1e3:.1f}",
             " / ".join(f"{v:.3g}" for v in last[name].projection_rms_px)]
            for name, t in times.items()]
    print(format_table("calibrate_twoplane, replica camera 1, planes Dis36 + Dis71",
                       ["configuration", "min ms", "median ms", "projection RMS px (plane 1 / 2)"], rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
