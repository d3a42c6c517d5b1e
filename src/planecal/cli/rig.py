"""``planecal calibrate-rig``: multi-camera rig calibration (Ueshiba & Tomita 2003).

    planecal calibrate-rig --camera left=left*.jpg --camera right=right*.jpg --target T -o rig.json
    planecal calibrate-rig --camera cam0=cam_0.mp4 --camera cam1=cam_1.mp4 --target T -o rig.json
    planecal calibrate-rig rig_observations.json -o rig.json

Each ``--camera NAME=INPUT`` takes an image glob, a folder of images or a video (read by
:mod:`planecal.sources`). Frames are matched across cameras by frame number: the last number in
an image's file name (``left03.jpg`` <-> ``right03.jpg``), the frame number in a video (frame 123
of ``cam_0.mp4`` <-> frame 123 of ``cam_1.mp4``, so the videos must start together). A frame seen
by only some cameras still counts.
``--model fish=kb4,front=opencv5`` gives each camera its own model (a mixed rig); ``--model kb4``
one model for all. ``--distortion`` and ``--fix`` take the same per-camera form
(``--distortion left=k1,k2,k3,right=k1,k2``, ``--fix left=k3``; a camera not named gets the default),
the command line's spelling of the API's dict camera name -> value.
``--intrinsics left=left.yml`` keeps a camera's intrinsics calibrated beforehand (any camera file:
planecal's, an OpenCV YAML/XML, ``camchain.yaml:cam0``, ...); ``--refine-intrinsics`` refines them
with their covariance as a prior.
"""

from __future__ import annotations

import re
from pathlib import Path

from .._errors import DetectionError, InputError, PlanecalError
from .main import (
    FLAG_NAMES,
    TARGET_HELP,
    add_input_options,
    add_model_options,
    add_output,
    add_quiet,
    add_weak_data_options,
    check_input_options,
    check_model_options,
    check_outputs,
    check_target_of_file,
    cli_error,
    cli_hint,
    cli_text,
    command,
    fix_list,
    model_kwargs,
    print_summary,
    refuse_unused,
    scan_inputs,
    target_file,
    weak_data_kwargs,
)

__all__ = ["frame_id", "rig_observations_from_images", "check_rig_options"]


def frame_id(path: str | Path) -> str:
    """The frame id of an image: the last number in its file name (``left03.jpg`` -> ``"3"``)."""
    nums = re.findall(r"\d+", Path(path).stem)
    if not nums:
        raise InputError(
            f"cannot match {Path(path).name} to a frame: its name has no number",
            hint="name the images of one board pose with the same number in every camera, e.g. left03.jpg, right03.jpg",
        )
    return str(int(nums[-1]))


#: The options ``calibrate-rig`` takes per camera as ``NAME=VALUE,...`` (the API's dict camera name ->
#: value), with an example; a value of ``--distortion`` and ``--fix`` is itself a list of names.
PER_CAMERA = {"model": "fish=kb4,front=opencv5", "distortion": "left=k1,k2,k3,right=k1,k2",
              "fix": "left=k3,right=k2,k3"}


def _parse_per_camera(text: str, flag: str, *, lists: bool = False) -> list[tuple[str, str]]:
    """``"fish=kb4,front=opencv5"`` -> ``[("fish", "kb4"), ("front", "opencv5")]``; with ``lists``
    (``--distortion``, ``--fix``: a value is a list of names) an item without ``=`` continues the
    camera before it: ``"left=k1,k2,right=k1"`` -> ``[("left", "k1,k2"), ("right", "k1")]``."""
    example = f"e.g. {flag} {PER_CAMERA[flag.removeprefix('--')]}"
    out: list[tuple[str, str]] = []
    for item in (s.strip() for s in text.split(",") if s.strip()):
        name, eq, value = item.partition("=")
        if lists and not eq and out:
            out[-1] = (out[-1][0], f"{out[-1][1]},{item}")
            continue
        if not eq or not name.strip() or not value.strip():
            raise InputError(f"{flag} {text!r}: expected NAME=VALUE pairs or one value for all cameras",
                             hint=example)
        if name.strip() in dict(out):
            raise InputError(f"{flag} {text!r}: camera {name.strip()!r} given twice", hint=example)
        out.append((name.strip(), value.strip()))
    return out


def _parse_camera(spec: str) -> tuple[str, list[Path]]:
    """``NAME=INPUT`` -> the camera name and its image and video files (globs and folders expanded)."""
    from ..sources import expand_inputs

    if "=" not in spec:
        raise InputError(f"--camera needs NAME=INPUT, got {spec!r}",
                         hint="e.g. --camera left='data/left*.jpg', --camera left=left_folder, --camera left=left.mp4")
    from ..observations import check_camera_name

    name, pattern = spec.split("=", 1)
    name = name.strip()
    if not name:
        raise InputError(f"--camera {spec!r}: empty camera name")
    check_camera_name(name, f"--camera {spec!r}: the camera name")
    if not pattern.strip():
        raise InputError(f"--camera {spec!r}: no input after '='",
                         hint=f"e.g. --camera {name}='data/{name}*.jpg', a folder or a video")
    try:
        files = expand_inputs([pattern])
    except InputError as exc:
        raise InputError(f"--camera {name}: {exc.message}", exc.hint) from None
    return name, files


#: Videos of a rig whose frame rates make frame numbers drift apart by more than this many frames over
#: their length do not pair one instant by frame number (30 and 29.97 fps: 1.8 frames by frame 1800).
FPS_DRIFT_FRAMES = 0.5


def _check_frame_rates(inputs: list[tuple[str, list[Path]]], video_suffixes) -> list:
    """Refuse the cameras' videos whose frame rates differ so that their frame numbers drift apart by more than
    :data:`FPS_DRIFT_FRAMES` over their common length (frame k of a 10 fps and of a 20 fps video are k / 20 s
    apart: the rig pairs them as one instant, and the calibration fits board poses that moved).

    Returns, per camera of ``inputs``, the :class:`~planecal.sources.FrameSource` of its files if it has videos
    (None if not), for its scan to take over: the videos' headers are read here, once."""
    from ..sources import FrameSource

    rates, counts, sources = {}, {}, [None] * len(inputs)
    for k, (name, files) in enumerate(inputs):
        videos = [f for f in files if f.suffix.lower() in video_suffixes]
        if videos:
            try:
                source = sources[k] = FrameSource(files)
            except InputError as exc:  # (a video that cannot be opened: named as the scan would)
                raise InputError(f"--camera {name}: {exc.message}", exc.hint) from None
            for path, fps in source.fps.items():
                if fps > 0:
                    rates[(name, path)] = fps
                    counts[(name, path)] = source.frame_counts.get(path, 0)
    if len(rates) < 2:
        return sources
    worst = None
    keys = list(rates)
    for i, a in enumerate(keys):  # every pair of the cameras' videos (not only the slowest with the fastest)
        for b in keys[i + 1:]:
            if a[0] == b[0]:
                continue  # (two videos of one camera are not paired with each other)
            fa, fb = sorted((rates[a], rates[b]))
            known = [n for n in (counts[a], counts[b]) if n > 0]
            # the frames the two have in common; a container that states no frame count: judged by the rates
            # alone, frames by the rate difference's own scale (0.1 % is 1 frame in 1000)
            n = min(known) if known else 1000
            drift = n * (fb - fa) / fb
            if worst is None or drift > worst[0]:
                worst = (drift, n, *(sorted((a, b), key=lambda k: rates[k])))
    drift, n, a, b = worst
    if drift > FPS_DRIFT_FRAMES:
        raise InputError(
            f"the videos of camera {a[0]} ({a[1].name}, {rates[a]:g} frames/s) and camera {b[0]} ({b[1].name}, "
            f"{rates[b]:g} frames/s) run at different frame rates: a rig pairs its cameras' frames by number, and "
            f"frame k of the two is not one instant (by frame {n} they are {drift:.3g} frames apart)",
            hint="record the cameras at one frame rate (synchronised), or resample one video to the other's rate, "
                 "or give images of the frames taken together, numbered once per frame")
    return sources


def rig_observations_from_images(specs: list[str], target: str, *, quiet: bool = False, every: int = 1,
                                 jobs: int | None = None):
    """Detect the target in every camera's images and videos and name the views by frame id."""
    from ..observations import RigObservations
    from ..sources import VIDEO_SUFFIXES
    from ..targets import parse_target

    t = parse_target(target)
    cams = {}
    inputs = [_parse_camera(spec) for spec in specs]
    sources = _check_frame_rates(inputs, VIDEO_SUFFIXES)  # (the cameras' videos are opened once, there)
    for (name, files), source in zip(inputs, sources):
        if name in cams:
            raise InputError(f"camera {name!r} given twice")
        images = [f for f in files if f.suffix.lower() not in VIDEO_SUFFIXES]
        ids = [frame_id(f) for f in images]
        dup = sorted({i for i in ids if ids.count(i) > 1}, key=int)
        if dup:
            two = [f.name for f, i in zip(images, ids) if i == dup[0]][:2]
            raise InputError(
                f"camera {name}: several images for frame(s) {', '.join(dup)}, e.g. {two[0]} and {two[1]} are both "
                f"frame {dup[0]} (an image's frame is the last number in its file name)",
                hint="name the images with the frame number last (frame_cam0_003.png, not frame_003_cam0.png), "
                     "or give each camera its own folder of images numbered once per frame")
        scan = scan_inputs(files if source is None else source, t, quiet=quiet, label=f"{name}: detecting",
                           every=every, jobs=jobs)
        try:
            obs = scan.observations(min_views=1)
        except DetectionError as exc:
            if scan.found:  # found, but no view usable: the scan's own message says why
                raise DetectionError(f"camera {name}: {exc.message}", cli_hint(exc.hint)) from None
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


# the options each (--method, --refine) combination uses; the others are refused, not ignored
_ALL = {"distortion", "model", "skew", "fix_aspect", "fix_principal_point", "fix", "refine_board", "board_sigma_z",
        "image_sigma", "loss", "loss_scale", "max_iterations"}
_START = {"skew", "fix_aspect", "fix_principal_point"}  # applied to the linear start
_SMZ = {"distortion", "model", "skew", "fix_aspect", "fix_principal_point", "fix", "max_iterations"}
_WEAK = {"strict", "reject_outliers"}  # they need a refinement (sigma0, the covariance)
RIG_OPTIONS = {
    ("factorization", "full"): _ALL | _WEAK,
    ("factorization", "poses"): _START | {"loss", "loss_scale", "max_iterations"} | _WEAK,
    ("factorization", "none"): _START,
    ("smz", "full"): _ALL | _WEAK,
    ("smz", "poses"): _SMZ | {"loss", "loss_scale"} | _WEAK,
    ("smz", "none"): _SMZ,
}
DEFAULT_REFINE = {"factorization": "full", "smz": "poses"}


def _setup(p):
    p.add_argument("observations", nargs="?",
                   help="a rig observations file (planecal-rig-observations), instead of --camera")
    p.add_argument("--camera", action="append", default=[], metavar="NAME=INPUT",
                   help="a camera and its images: an image glob, a folder of images or a video (repeat for "
                   "every camera; a rig has at least two)")
    p.add_argument("--target", default=None, help=f"the board in the --camera images: {TARGET_HELP}")
    p.add_argument("--reference", default=None, metavar="NAME",
                   help="camera whose frame is the rig frame (default: the first)")
    p.add_argument("--method", default="factorization", choices=["factorization", "smz"],
                   help="linear start: factorization (the paper's factorisation of all homographies, default) or "
                   "smz (per-camera Zhang calibrations and relative poses, the paper's baseline)")
    p.add_argument("--refine", default=None, choices=["full", "poses", "none"],
                   help="joint refinement: full (intrinsics, camera and board poses; the default of --method "
                   "factorization), poses (intrinsics kept at the linear start; the default of --method smz) or "
                   "none (report the linear start)")
    p.add_argument("--intrinsics", action="append", default=[], metavar="NAME=FILE",
                   help="intrinsics of camera NAME calibrated beforehand, kept fixed (repeat per camera): any camera "
                   "file planecal reads (camera.json, an OpenCV YAML/XML written by cv2.FileStorage, "
                   "camchain.yaml:cam0, rig.json:left, ...); the rig then starts from PnP poses")
    p.add_argument("--refine-intrinsics", action="store_true",
                   help="refine the --intrinsics cameras too, from their values and, when the file has a covariance "
                   "(planecal results do), with it as a prior")
    p.add_argument("--save-observations", default=None, metavar="FILE",
                   help="also write the rig observations detected in the --camera images")
    add_output(p, what="result file to write (planecal-rig)")
    add_input_options(p)
    add_model_options(p, rig=True)
    add_weak_data_options(p)
    add_quiet(p)


def _check_options(a) -> list[tuple[str, list[Path]]]:
    """Every argument of ``calibrate-rig`` checked before any work; returns the parsed --camera specs."""
    if a.observations and a.camera:
        raise InputError("give either a rig observations file or --camera arguments, not both")
    if not a.observations and not a.camera:
        raise InputError(
            "no input", hint="pass --camera NAME=INPUT (twice or more) with --target, or a rig observations file"
        )
    if a.save_observations and not a.camera:
        raise InputError(f"--save-observations writes the observations detected in --camera images; "
                         f"{a.observations} is already an observations file", hint="drop --save-observations")
    if a.camera and not a.target:
        raise InputError("--camera images need --target", hint="e.g. --target chessboard:9x6:30mm")
    specs = [_parse_camera(spec) for spec in a.camera]
    names = [n for n, _ in specs]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"camera {dup[0]!r} given twice", hint="give each camera one --camera NAME=INPUT")
    if len(specs) == 1:
        raise InputError(f"a rig needs at least two cameras, got one (--camera {names[0]}=...)",
                         hint="give --camera once per camera; calibrate a single camera with planecal calibrate")
    check_rig_options(a, names)
    return specs


def check_rig_options(a, names: list[str]) -> None:
    """The rig's own and model options of ``calibrate-rig`` checked against each other and against the
    camera ``names`` (when known before the inputs are read; also by ``planecal batch`` for its
    ``[[rig]]`` entries): ``--reference``, ``--model NAME=MODEL``, ``--intrinsics`` (each file read
    into ``a.known``), the options the ``--method`` / ``--refine`` combination uses."""
    if names and a.reference is not None and a.reference not in names:
        raise InputError(f"--reference {a.reference!r} is not a camera of the rig (cameras: {', '.join(names)})",
                         hint=f"name one of {', '.join(names)}")
    mode = a.refine or DEFAULT_REFINE[a.method]
    context = f"--method {a.method} --refine {mode}" + ("" if a.refine else " (the default)")
    a.known = _parse_intrinsics(a.intrinsics, names)
    if a.refine_intrinsics and not a.intrinsics:
        raise InputError("--refine-intrinsics refines the cameras given by --intrinsics, but there are none",
                         hint="add --intrinsics NAME=FILE or drop --refine-intrinsics")
    if a.refine_intrinsics and mode != "full":
        raise InputError(f"--refine-intrinsics has no effect with {context}", hint="use --refine full")
    refuse_unused(a, context, RIG_OPTIONS[(a.method, mode)], {o: ["--refine full"] for o in sorted(_ALL)}
                  | {o: ["--refine full", "--refine poses"] for o in sorted(_WEAK)})
    check_rig_models(a, names)


def check_rig_models(a, names: list[str]) -> None:
    """The model options of ``calibrate-rig`` checked for every camera's model, in the flags' words:
    ``--model`` / ``--distortion`` / ``--fix`` ``NAME=...`` of a camera of the rig that has no
    ``--intrinsics`` (those fix the model; with ``--refine-intrinsics`` the terms and fixed parameters
    apply to them, as in the API), and ``--fix`` / ``--start`` / ... against each camera's model and
    terms, the defaults of the cameras no ``NAME=...`` names too. ``names``: the rig's cameras, when
    known (the ``--camera`` names; the observations' once read, :func:`calibrate_rig_from_args`)."""
    skew = {} if a.skew is not None else {"skew": "--skew (the calibrate-rig default)"}
    kw = _rig_model_kwargs(a)
    from ..solvers.rig.calibrate import refuse_single_camera_choices

    refuse_single_camera_choices(kw["distortion"], kw["model"])
    known = getattr(a, "known", None) or {}
    per = {opt: kw[opt] for opt in PER_CAMERA if isinstance(kw[opt], dict)}
    for opt, values in per.items():
        flag = FLAG_NAMES[opt]
        if names:
            stray = [n for n in values if n not in names]
            if stray:
                raise InputError(f"{flag} {stray[0]}=...: {stray[0]!r} is not a camera of the rig (cameras: "
                                 f"{', '.join(names)})", hint=f"name one of {', '.join(names)}")
        fixed = [n for n in values if n in known and (opt == "model" or not a.refine_intrinsics)]
        if fixed:
            n = fixed[0]
            v = values[n] if isinstance(values[n], str) else ",".join(values[n])
            raise InputError(f"{flag} {n}={v}: camera {n!r} has its intrinsics from --intrinsics "
                             f"{n}={known[n].source}, which give its model and parameters",
                             hint=f"drop {n}={v} from {flag}, or drop --intrinsics {n}=..."
                             + ("" if opt == "model" else ", or refine them with --refine-intrinsics"))
    defaults = {"model": None, "distortion": None, "fix": []}

    def own(n):  # camera n's model, terms and fixed parameters (None: the cameras no NAME=... names)
        return tuple((kw[o].get(n, defaults[o]) if n is not None else defaults[o]) if o in per else kw[o]
                     for o in PER_CAMERA)

    if not per:
        cams = [None]
    elif names:  # every camera estimated (known ones keep their model)
        cams = [n for n in names if n not in known]
    else:  # the cameras named; the others once the observations are read
        cams = [n for n in dict.fromkeys(n for v in per.values() for n in v) if n not in known]
    groups: dict[tuple, list] = {}
    for n in cams:
        model, distortion, fix = own(n)
        groups.setdefault((model, distortion, tuple(fix)), []).append(n)
    for (model, distortion, fix), who in groups.items():
        try:
            check_model_options(kw | {"model": model, "distortion": distortion, "fix": list(fix)}
                                | weak_data_kwargs(a), names=FLAG_NAMES | skew)
        except InputError as exc:
            if not per:
                raise
            what = f" (model {model})"
            if model is None:
                from ..solvers.options import select_model

                try:
                    what = f" (model {select_model(distortion, None, names=FLAG_NAMES)[0]}, the default)"
                except InputError:  # (terms no model has: the message names them)
                    what = ""
            hint = exc.hint or ("--fix holds the parameter in every camera: give it for the cameras whose model "
                                "has it (--fix NAME=PARAMS,...), or give each camera a model that has it "
                                "(--model NAME=MODEL,...)" if "--fix" in exc.message and "fix" not in per else None)
            raise InputError(f"camera{'s' if len(who) > 1 else ''} {', '.join(who)}{what}: {exc.message}",
                             hint=hint) from None


def _parse_intrinsics(items: list[str], names: list[str]) -> dict:
    """``--intrinsics NAME=FILE`` (repeated) -> camera name -> KnownIntrinsics, every file read now
    (a file that is no camera fails before any detection); ``names``: the --camera names, if any."""
    from ..io.readers import load_intrinsics

    out = {}
    for item in items:
        name, eq, spec = item.partition("=")
        name, spec = name.strip(), spec.strip()
        if not eq or not name or not spec:
            raise InputError(f"--intrinsics needs NAME=FILE, got {item!r}", hint="e.g. --intrinsics left=left.yml")
        if name in out:
            raise InputError(f"--intrinsics {name}=... given twice", hint="give each camera one --intrinsics")
        if names and name not in names:
            raise InputError(f"--intrinsics {name}=...: {name!r} is not a camera of the rig (cameras: "
                             f"{', '.join(names)})", hint="use a NAME of --camera NAME=GLOB")
        try:
            out[name] = load_intrinsics(spec)
        except PlanecalError as exc:
            raise type(exc)(f"--intrinsics {name}={spec}: {exc.message}", exc.hint) from None
    return out


def intrinsics_files(items: list[str]) -> list[str]:
    """The files of ``--intrinsics NAME=FILE[:CAMERA]`` arguments (inputs: no output may replace them)."""
    from ..io.readers import split_spec

    return [str(split_spec(spec.strip())[0]) for _, eq, spec in (i.partition("=") for i in items or [])
            if eq and spec.strip()]


def _rig_model_kwargs(a) -> dict:
    """The model keyword arguments of ``calibrate_rig``; ``--model fish=kb4,front=opencv5``,
    ``--distortion left=k1,k2,k3,right=k1,k2`` and ``--fix left=k3`` give each camera its own (a dict
    camera name -> value, :data:`PER_CAMERA`; the cameras a dict does not name get the default)."""
    kw = model_kwargs(a, skew_default=True)
    if kw["model"] and "=" in kw["model"]:
        kw["model"] = dict(_parse_per_camera(kw["model"], "--model"))
    if isinstance(kw["distortion"], str) and "=" in kw["distortion"]:
        kw["distortion"] = dict(_parse_per_camera(kw["distortion"], "--distortion", lists=True))
    fixes = [a.fix] if isinstance(a.fix, str) else list(a.fix or [])
    if any("=" in v for v in fixes):
        if not all("=" in v for v in fixes):
            raise InputError(f"--fix {' --fix '.join(fixes)}: give --fix for all cameras or per camera "
                             "(NAME=PARAMS), not both", hint=f"e.g. --fix {PER_CAMERA['fix']}")
        kw["fix"] = {}
        for v in fixes:  # (repeated --fix NAME=...: one dict; a camera named twice is refused)
            for n, terms in _parse_per_camera(v, "--fix", lists=True):
                if n in kw["fix"]:
                    raise InputError(f"--fix {n}=... given twice", hint=f"e.g. --fix {PER_CAMERA['fix']}")
                kw["fix"][n] = fix_list(terms)
    return kw


def calibrate_rig_from_args(a, rig_obs):
    """``calibrate_rig`` with the options of ``planecal calibrate-rig`` (also used by ``planecal batch``).

    The result records the board unit of the observations (:func:`~planecal.solvers.rig.calibrate_rig`).
    """
    from ..solvers.rig import calibrate_rig

    known = getattr(a, "known", None)
    if known is None:  # planecal batch: the --intrinsics files read here
        known = _parse_intrinsics(getattr(a, "intrinsics", []) or [], [])
    unknown = [n for n in known if n not in rig_obs.cameras]
    if unknown:
        raise InputError(f"--intrinsics {unknown[0]}=...: {unknown[0]!r} is not a camera of the rig (cameras: "
                         f"{', '.join(rig_obs.cameras)})", hint="use a camera name of the observations")
    a.known = known
    check_rig_models(a, list(rig_obs.cameras))  # (now that the cameras are known: each one's model)
    try:
        res = calibrate_rig(rig_obs, reference=a.reference, method=a.method,
                            refine=True if a.refine is None else a.refine, intrinsics=known or None,
                            refine_intrinsics=bool(getattr(a, "refine_intrinsics", False)), **_rig_model_kwargs(a),
                            **weak_data_kwargs(a))
    except PlanecalError as exc:
        raise cli_error(exc, {"refine_intrinsics": "--refine-intrinsics", "intrinsics=": "--intrinsics"}) from None
    return res  # (calibrate_rig records the board unit in options["units"])


@command("calibrate-rig", _setup)
def cmd_calibrate_rig(a) -> int:
    """Calibrate a camera rig (factorisation of homographies + joint refinement, Ueshiba & Tomita 2003)."""
    from ..observations import RigObservations
    from ..report.summary import format_rig
    from ..targets.observed import read_observations

    specs = _check_options(a)
    images = [f for _, files in specs for f in files]
    check_outputs(a.force, {"-o": a.output, "--save-observations": a.save_observations},
                  inputs=[a.observations, *images, *target_file(a.target), *intrinsics_files(a.intrinsics)],
                  examples={"-o": "rig.json", "--save-observations": "rig_observations.json"})
    check_input_options(a, images, observations=bool(a.observations))
    if a.observations:
        rig_obs = read_observations(a.observations, RigObservations)
        if a.target:
            check_target_of_file(a.target, [o.target for o in rig_obs.cameras.values()], a.observations, a.quiet)
    else:
        rig_obs = rig_observations_from_images(a.camera, a.target, quiet=a.quiet, every=a.every or 1, jobs=a.jobs)
        if a.save_observations:  # written as soon as detected: a calibration that fails keeps them
            rig_obs.save(a.save_observations, force=a.force)
    res = calibrate_rig_from_args(a, rig_obs)
    res.save(a.output, force=a.force)
    print_summary(cli_text(format_rig(res)), a.quiet)
    if not a.quiet:
        print(f"-> {a.output}")
    return 0
