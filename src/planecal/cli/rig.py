"""``planecal calibrate-rig``: multi-camera rig calibration (Ueshiba & Tomita 2003).

    planecal calibrate-rig --camera left=left*.jpg --camera right=right*.jpg --target T -o rig.json
    planecal calibrate-rig rig_observations.json -o rig.json

Frames are matched across cameras by the number in the file name (``left03.jpg`` <-> ``right03.jpg``);
a frame seen by only some cameras still counts. ``--model fish=kb4,front=opencv5`` gives each camera
its own model (a mixed rig); ``--model kb4`` one model for all.
"""

from __future__ import annotations

import glob
import re
from pathlib import Path

from .._errors import DetectionError, InputError
from .main import ProgressBar, add_model_options, add_output, check_output, command, eprint, model_kwargs

__all__ = ["frame_id", "rig_observations_from_images"]


def frame_id(path: str | Path) -> str:
    """The frame id of an image: the last number in its file name (``left03.jpg`` -> ``"3"``)."""
    nums = re.findall(r"\d+", Path(path).stem)
    if not nums:
        raise InputError(
            f"cannot match {Path(path).name} to a frame: its name has no number",
            hint="name the images of one board pose with the same number in every camera, e.g. left03.jpg, right03.jpg",
        )
    return str(int(nums[-1]))


def _parse_per_camera(text: str, flag: str) -> list[tuple[str, str]]:
    """``"fish=kb4,front=opencv5"`` -> ``[("fish", "kb4"), ("front", "opencv5")]``."""
    out = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        name, eq, value = item.partition("=")
        if not eq or not name.strip() or not value.strip():
            raise InputError(f"{flag} {text!r}: expected NAME=VALUE pairs or one value for all cameras",
                             hint=f"e.g. {flag} fish=kb4,front=opencv5")
        out.append((name.strip(), value.strip()))
    return out


def _parse_camera(spec: str) -> tuple[str, list[str]]:
    if "=" not in spec:
        raise InputError(f"--camera needs NAME=GLOB, got {spec!r}", hint="e.g. --camera left='data/left*.jpg'")
    name, pattern = spec.split("=", 1)
    name = name.strip()
    if not name:
        raise InputError(f"--camera {spec!r}: empty camera name")
    files = sorted(glob.glob(pattern)) if any(ch in pattern for ch in "*?[") else [pattern]
    files = [f for f in files if Path(f).is_file()]
    if not files:
        raise InputError(f"--camera {name}: no files match {pattern!r}")
    return name, files


def rig_observations_from_images(specs: list[str], target: str, *, quiet: bool = False):
    """Detect the target in every camera's images and name the views by frame id."""
    from ..observations import RigObservations
    from ..targets import detect_images, parse_target

    t = parse_target(target)
    cams = {}
    for spec in specs:
        name, files = _parse_camera(spec)
        if name in cams:
            raise InputError(f"camera {name!r} given twice")
        ids = [frame_id(f) for f in files]
        dup = sorted({i for i in ids if ids.count(i) > 1}, key=int)
        if dup:
            raise InputError(f"camera {name}: several images for frame(s) {', '.join(dup)}")
        try:
            obs = detect_images(files, t, progress=ProgressBar(f"{name}: detecting", quiet), min_views=1,
                                warn=lambda m: eprint(f"warning: {m}"))
        except DetectionError as exc:
            raise DetectionError(
                f"camera {name} never sees the target {t.spec} in its {len(files)} image(s)",
                hint=exc.hint or "check the --camera glob and the pattern size (chessboards count inner corners)",
            ) from None
        by_name = {Path(f).name: i for f, i in zip(files, ids)}
        for v in obs.views:
            v.name = by_name[v.name]
        if obs.skipped and not quiet:
            eprint(f"{name}: target not found in {len(obs.skipped)} image(s), skipped: {', '.join(obs.skipped)}")
        cams[name] = obs
    if len(cams) < 2:
        raise InputError("a rig needs at least two --camera arguments")
    return RigObservations(cams)


def _setup(p):
    p.add_argument("observations", nargs="?", help="a rig observations file (instead of --camera)")
    p.add_argument("--camera", action="append", default=[], metavar="NAME=GLOB",
                   help="a camera and its images (repeat for every camera)")
    p.add_argument("--target", default=None, help="target of the images, e.g. chessboard:9x6:30mm")
    p.add_argument("--reference", default=None, help="camera whose frame is the rig frame (default: the first)")
    p.add_argument("--method", default="factorization", choices=["factorization", "smz"],
                   help="linear initialisation: the paper's factorisation (default) or the per-camera SMZ baseline")
    p.add_argument("--no-skew", action="store_true", help="fix the skew at 0 (the rig default estimates it)")
    p.add_argument("--save-observations", default=None, help="also write the detected rig observations")
    add_output(p)
    add_model_options(p)
    p.add_argument("-q", "--quiet", action="store_true")


@command("calibrate-rig", _setup)
def cmd_calibrate_rig(a) -> int:
    """Calibrate a camera rig (factorisation of homographies + joint refinement)."""
    from ..observations import RigObservations
    from ..report.summary import format_rig
    from ..solvers.rig import calibrate_rig

    check_output(a.output, a.force)
    check_output(a.save_observations, a.force)
    if a.observations and a.camera:
        raise InputError("give either a rig observations file or --camera arguments, not both")
    if a.observations:
        rig_obs = RigObservations.load(a.observations)
    elif a.camera:
        if not a.target:
            raise InputError("--camera images need --target", hint="e.g. --target chessboard:9x6:30mm")
        rig_obs = rig_observations_from_images(a.camera, a.target, quiet=a.quiet)
        if a.save_observations:
            rig_obs.save(a.save_observations, force=a.force)
    else:
        raise InputError(
            "no input", hint="pass --camera NAME=GLOB (twice or more) with --target, or a rig observations file"
        )
    kw = model_kwargs(a)
    kw.pop("init")  # the rig has its own linear start (--method)
    kw["skew"] = not a.no_skew  # the rig estimates the skew by default, as the paper does
    if kw["model"] and "=" in kw["model"]:  # per camera: --model fish=kb4,front=opencv5
        kw["model"] = dict(_parse_per_camera(kw["model"], "--model"))
    res = calibrate_rig(rig_obs, reference=a.reference, method=a.method, **kw)
    units = {o.units for o in rig_obs.cameras.values()}
    if len(units) == 1 and None not in units:
        res.options.setdefault("units", units.pop())
    res.save(a.output, force=a.force)
    if not a.quiet:
        print(format_rig(res))
        print(f"-> {a.output}")
    return 0
