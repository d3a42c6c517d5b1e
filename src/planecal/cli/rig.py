"""``planecal calibrate-rig``: multi-camera rig calibration (Ueshiba & Tomita 2003).

    planecal calibrate-rig --camera left=left*.jpg --camera right=right*.jpg --target T -o rig.json
    planecal calibrate-rig --camera cam0=cam_0.mp4 --camera cam1=cam_1.mp4 --target T -o rig.json
    planecal calibrate-rig rig_observations.json -o rig.json

Each ``--camera NAME=INPUT`` takes an image glob, a folder of images or a video (read by
:mod:`planecal.sources`). Frames are matched across cameras by frame number: the last number in
an image's file name (``left03.jpg`` <-> ``right03.jpg``), the frame number in a video (frame 123
of ``cam_0.mp4`` <-> frame 123 of ``cam_1.mp4``, so the videos must start together). A frame seen
by only some cameras still counts.
"""

from __future__ import annotations

import re
from pathlib import Path

from .._errors import DetectionError, InputError
from .main import (
    add_input_options,
    add_model_options,
    add_output,
    check_input_options,
    check_output,
    cli_hint,
    command,
    model_kwargs,
    scan_inputs,
)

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


def _parse_camera(spec: str) -> tuple[str, list[Path]]:
    """``NAME=INPUT`` -> the camera name and its image and video files (globs and folders expanded)."""
    from ..sources import expand_inputs

    if "=" not in spec:
        raise InputError(f"--camera needs NAME=INPUT, got {spec!r}",
                         hint="e.g. --camera left='data/left*.jpg', --camera left=left_folder, --camera left=left.mp4")
    name, pattern = spec.split("=", 1)
    name = name.strip()
    if not name:
        raise InputError(f"--camera {spec!r}: empty camera name")
    try:
        files = expand_inputs([pattern])
    except InputError as exc:
        raise InputError(f"--camera {name}: {exc.message}", exc.hint) from None
    return name, files


def rig_observations_from_images(specs: list[str], target: str, *, quiet: bool = False, every: int = 1,
                                 jobs: int | None = None):
    """Detect the target in every camera's images and videos and name the views by frame id."""
    from ..observations import RigObservations
    from ..sources import VIDEO_SUFFIXES
    from ..targets import parse_target

    t = parse_target(target)
    cams = {}
    for spec in specs:
        name, files = _parse_camera(spec)
        if name in cams:
            raise InputError(f"camera {name!r} given twice")
        images = [f for f in files if f.suffix.lower() not in VIDEO_SUFFIXES]
        ids = [frame_id(f) for f in images]
        dup = sorted({i for i in ids if ids.count(i) > 1}, key=int)
        if dup:
            raise InputError(f"camera {name}: several images for frame(s) {', '.join(dup)}")
        scan = scan_inputs(files, t, quiet=quiet, label=f"{name}: detecting", every=every, jobs=jobs)
        try:
            obs = scan.observations(min_views=1)
        except DetectionError as exc:
            raise DetectionError(
                f"camera {name} never sees the target {t.spec} in its {len(scan.detections)} image(s)",
                hint=cli_hint(exc.hint) or "check the --camera input and the pattern size (chessboards count inner "
                "corners)",
            ) from None
        by_name = {n: str(scan.frames[n]) if n in scan.frames else frame_id(scan.paths[n]) for n in scan.detections}
        seen: dict[str, str] = {}
        for n in obs.names:
            if by_name[n] in seen:
                raise InputError(f"camera {name}: {seen[by_name[n]]} and {n} are both frame {by_name[n]}",
                                 hint="give each camera one video, or images numbered once per frame")
            seen[by_name[n]] = n
        for v in obs.views:
            v.name = by_name[v.name]
        cams[name] = obs
    if len(cams) < 2:
        raise InputError("a rig needs at least two --camera arguments")
    return RigObservations(cams)


def _setup(p):
    p.add_argument("observations", nargs="?", help="a rig observations file (instead of --camera)")
    p.add_argument("--camera", action="append", default=[], metavar="NAME=INPUT",
                   help="a camera and its images: a glob, a folder or a video (repeat for every camera)")
    p.add_argument("--target", default=None, help="target of the images, e.g. chessboard:9x6:30mm")
    p.add_argument("--reference", default=None, help="camera whose frame is the rig frame (default: the first)")
    p.add_argument("--method", default="factorization", choices=["factorization", "smz"],
                   help="linear initialisation: the paper's factorisation (default) or the per-camera SMZ baseline")
    p.add_argument("--no-skew", action="store_true", help="fix the skew at 0 (the rig default estimates it)")
    p.add_argument("--save-observations", default=None, help="also write the detected rig observations")
    add_output(p)
    add_input_options(p)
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
    check_input_options(a)
    if a.observations and a.camera:
        raise InputError("give either a rig observations file or --camera arguments, not both")
    if a.observations:
        rig_obs = RigObservations.load(a.observations)
    elif a.camera:
        if not a.target:
            raise InputError("--camera images need --target", hint="e.g. --target chessboard:9x6:30mm")
        rig_obs = rig_observations_from_images(a.camera, a.target, quiet=a.quiet, every=a.every, jobs=a.jobs)
        if a.save_observations:
            rig_obs.save(a.save_observations, force=a.force)
    else:
        raise InputError(
            "no input", hint="pass --camera NAME=INPUT (twice or more) with --target, or a rig observations file"
        )
    kw = model_kwargs(a)
    kw.pop("init")  # the rig has its own linear start (--method)
    kw["skew"] = not a.no_skew  # the rig estimates the skew by default, as the paper does
    res = calibrate_rig(rig_obs, reference=a.reference, method=a.method, **kw)
    units = {o.units for o in rig_obs.cameras.values()}
    if len(units) == 1 and None not in units:
        res.options.setdefault("units", units.pop())
    res.save(a.output, force=a.force)
    if not a.quiet:
        print(format_rig(res))
        print(f"-> {a.output}")
    return 0
