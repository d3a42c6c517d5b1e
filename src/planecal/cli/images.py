"""``planecal undistort`` and ``planecal rectify``: remapped images and their maps, for every camera model.

    planecal undistort CAMERA IMAGES... -o DIR [--alpha A]
    planecal rectify RIG --cameras A,B IMAGES... -o DIR [--alpha A]

CAMERA is any camera file planecal reads (``camera.json``, ``rig.json:left``, an OpenCV YAML,
``camchain.yaml:cam0``, a ``.cameramodel``, ...), RIG any rig file (``rig.json``, an OpenCV
stereo YAML, a Kalibr camchain). The images keep their names in DIR (created if missing; its
folder must exist), except that ``rectify`` writes an image it matched to its camera by its folder
(``left/03.jpg``) to ``DIR/left/03.jpg`` (the two cameras' folders hold the same names); the maps
are written in DIR (:mod:`planecal.io.maps`). Every output path is checked, and the camera, the rig
and the camera names, before any image is read. The map functions' refusals are given in the
command line's words (:func:`map_error`).
"""

from __future__ import annotations

import os
import shlex
from pathlib import Path

from .._errors import InputError, OutputError
from .main import _number_type, add_quiet, check_outputs, command, eprint

__all__ = ["assign_images", "match_images", "check_output_folder", "map_error"]

_alpha = _number_type(float, lambda v: 0.0 <= v <= 1.0, "a number in [0, 1] (0: no black border, 1: every "
                      "source pixel kept)")


def check_output_folder(folder: str, outputs: list[tuple[Path, str | None]], inputs: list[str], force: bool,
                        command: str) -> None:
    """Check the output folder ``-o`` and every file to be written in it, before any work.

    ``outputs``: each file and the image it is made from (None: a map file); files may lie in
    ``folder`` or in a subfolder of it (``rectify``'s ``DIR/left/03.jpg``). The folder exists or can be
    created (its parent exists and takes new files), and so can each subfolder; the files follow
    :func:`planecal.cli.main.check_outputs` (not existing unless ``--force``, no two the same, none an
    input). ``command`` names the command in the hint of two images that would give one file.
    """
    from .._util import check_output_path

    p = Path(folder)
    if folder == "":
        raise OutputError("the output folder is empty", hint="name a folder, e.g. -o undistorted")
    if os.path.lexists(p) and not p.is_dir():
        raise OutputError(f"output {folder} is not a folder", hint="name a folder (it is created if missing)")
    if not p.is_dir():
        check_output_path(p, force=False)  # a new path in a folder that exists and takes files
    seen: dict[Path, str | None] = {}
    for f, src in outputs:
        if f in seen:
            a, b = seen[f], src
            if a is None or b is None:
                raise OutputError(f"two outputs would be {f}: the image {a or b} and a map file",
                                  hint="rename the image")
            raise OutputError(f"two outputs would be {f}: {a} and {b} have the same name",
                              hint=f"{command} images of one name in separate runs, or rename one")
        seen[f] = src
    for sub in sorted({f.parent for f, _ in outputs} - {p}):
        if os.path.lexists(sub) and not sub.is_dir():
            raise OutputError(f"output {sub} is not a folder (the images of camera {sub.name} go there)",
                              hint="remove or rename it, or name another -o folder")
        if p.is_dir() and not sub.is_dir():
            check_output_path(sub, force=False)  # created when the first image is written
    ready = [f for f, _ in outputs if f.parent.is_dir()]
    if ready:
        check_outputs(force, {str(f): str(f) for f in ready}, inputs=inputs)


def _setup_undistort(p):
    p.add_argument("camera", metavar="CAMERA",
                   help="a camera file: camera.json, an intrinsics file, rig.json:NAME, an OpenCV YAML/XML, "
                   "camchain.yaml:camN, a mrcal .cameramodel, cameras.txt:ID or a ROS camera_info")
    p.add_argument("images", nargs="+", metavar="IMAGES",
                   help="images of that camera, at its calibrated size: image files, folders of them or quoted globs")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="folder for the undistorted images (same names) and the maps (created if missing)")
    p.add_argument("--alpha", type=_alpha, default=None, metavar="A",
                   help="scale of the undistorted image: 0 only pixels every part of the image covers (no black "
                   "border), 1 every source pixel kept (default: the camera's own fx, fy, cx, cy, as cv2.undistort)")
    p.add_argument("--force", action="store_true", help="overwrite files in DIR")
    add_quiet(p)


def _remap_all(items, force: bool, quiet: bool, label: str, first) -> tuple[int, list]:
    """Remap every ``(path, pixel map, output path)``; unreadable or odd-sized images are skipped with a warning.

    ``first()`` (which creates the folder and writes the maps, returning their paths) is called
    just before the first remapped image is written, so that a run in which no image can be
    remapped writes nothing (and leaves the maps of an earlier run in place). Returns the number
    of images written and what ``first()`` returned.
    """
    from ..io.maps import read_image, write_image
    from ..models.maps import remappable
    from .main import ProgressBar

    bar = ProgressBar(label, quiet)
    done, written = 0, []
    for i, (src, m, out) in enumerate(items):
        img = read_image(src)
        ok = False
        if img is None:
            eprint(f"warning: {src} cannot be read as an image; skipped")
        elif img.shape[1::-1] != tuple(m.camera.image_size):
            eprint(f"warning: {src} is {img.shape[1]}x{img.shape[0]} pixels, the camera's images are "
                   f"{m.camera.image_size[0]}x{m.camera.image_size[1]}; skipped")
        elif not remappable(img):
            eprint(f"warning: {src} holds {img.dtype} pixels{f' in {img.shape[2]} channels' if img.ndim == 3 else ''}, "
                   "which cannot be resampled (uint8, uint16, int16 or float images of 1 to 4 channels can); skipped")
        else:
            remapped = m.apply(img)
            if not done:
                written = first()
            write_image(out, remapped, force=force)
            done += 1
            ok = True
        bar(i, len(items), Path(src).name, ok)
    if not done:
        raise InputError("no image could be remapped; nothing was written",
                         hint="give images of the calibrated camera at its size")
    return done, written


def check_map_size(cameras: dict, where: str) -> None:
    """The maps of every camera (its full image) must be within the decoder's pixel limit
    (``PLANECAL_MAX_IMAGE_PIXELS``): a camera file with a huge ``image_size`` would otherwise fail
    with an out-of-memory error after the first allocations."""
    from ..sources import max_image_pixels

    limit = max_image_pixels()
    for name, cam in cameras.items():
        w, h = cam.image_size
        if w * h > limit:
            who = f" camera {name}" if name else ""
            raise InputError(f"{where}:{who} images of {w} x {h} px ({w * h / 1e6:.4g} MP) are larger than the "
                             f"limit of {limit / 1e6:.4g} MP (PLANECAL_MAX_IMAGE_PIXELS): the maps would not fit in "
                             "memory",
                             hint="check image_size in the camera file, or raise PLANECAL_MAX_IMAGE_PIXELS")


def _image_files(images: list[str], command: str) -> list[str]:
    """The image files of the command line's inputs, as ``detect`` and ``calibrate`` read them: files, folders
    (the images directly inside, natural order) and quoted globs (:func:`planecal.sources.expand_inputs`).
    A video is refused: the remapped images are written as image files, one per input image."""
    from ..sources import VIDEO_SUFFIXES, expand_inputs

    files = [str(p) for p in expand_inputs(images)]
    for f in files:
        if Path(f).suffix.lower() in VIDEO_SUFFIXES:
            raise InputError(f"{f} is a video: {command} remaps image files",
                             hint=f"extract its frames as images first (e.g. ffmpeg -i {shlex.quote(f)} "
                                  "frames/%06d.png) and "
                                  f"{command} those")
    return files


@command("undistort", _setup_undistort)
def cmd_undistort(a) -> int:
    """Undistort images of a camera (any model) and write the maps (.npz, OpenCV-readable TIFF and YAML)."""
    from ..io.maps import map_paths, write_map
    from ..io.readers import load_camera, split_spec
    from ..models.maps import undistort_map

    out = Path(a.output)
    a.images = _image_files(a.images, "undistort")
    files = [(out / Path(f).name, f) for f in a.images] + [(q, None) for q in map_paths(out, "undistort")]
    check_output_folder(a.output, files, [*a.images, str(split_spec(a.camera)[0])], a.force, "undistort")
    camera = load_camera(a.camera)
    check_map_size({"": camera}, a.camera)
    try:
        m = undistort_map(camera, alpha=a.alpha)
    except InputError as exc:
        raise map_error(exc) from None
    from ..io.forms import output_folder


    def first():
        output_folder(out)
        return write_map(out, "undistort", m, force=a.force)

    n, written = _remap_all([(f, m, out / Path(f).name) for f in a.images], a.force, a.quiet, "undistorting", first)
    if not a.quiet:
        K = m.K
        print(f"{n} image(s) undistorted ({camera.model} -> pinhole fx {K[0, 0]:.2f} fy {K[1, 1]:.2f} "
              f"cx {K[0, 2]:.2f} cy {K[1, 2]:.2f}) -> {out}/")
        print(f"maps -> {', '.join(str(p) for p in written)}")
    return 0


# ----------------------------------------------------------------------------- rectify
def match_images(images: list[str], names: tuple[str, str]) -> dict[str, tuple[str, bool]]:
    """Image path -> (camera name, whether its folder named it): by the camera name in the file name,
    else in the nearest folder name.

    ``left03.jpg`` goes to ``left`` (by its file name), ``cam1/0001.png`` to ``cam1`` (by its folder);
    when one name contains the other (``cam1``, ``cam10``) the longer match wins.

    Raises
    ------
    InputError
        An image whose path names neither camera, or both.
    """
    out = {}
    for f in images:
        parts = [Path(f).name] + [q.name for q in Path(f).parents if q.name][:3]
        hit = None
        for k, part in enumerate(parts):
            found = [n for n in names if n in part]
            found = [n for n in found if not any(n != m and n in m for m in found)]
            if len(found) == 1:
                hit = (found[0], k > 0)
                break
            if len(found) > 1:
                raise InputError(f"cannot tell which camera took {f}: its name contains both {names[0]!r} and "
                                 f"{names[1]!r}", hint="name each image (or its folder) after one camera")
        if hit is None:
            raise InputError(f"cannot tell which camera took {f}: neither {names[0]!r} nor {names[1]!r} is in its "
                             "name or folder", hint=f"name the images after the cameras, e.g. {names[0]}01.png and "
                             f"{names[1]}01.png, or put them in folders {names[0]}/ and {names[1]}/")
        out[f] = hit
    return out


def assign_images(images: list[str], names: tuple[str, str]) -> dict[str, str]:
    """Image path -> camera name (:func:`match_images` without how it was matched)."""
    return {f: cam for f, (cam, _) in match_images(images, names).items()}


def map_error(exc: InputError, default: str = "the camera's own focal length and principal point") -> InputError:
    """A refusal of the map functions (``undistort_map``, ``rectify``) in the command line's words: their
    hints name ``alpha=...`` and a camera matrix given explicitly (``K_new``), which the command line
    has no option for; it has ``--alpha A`` and no ``--alpha`` (the command's ``default`` camera)."""
    import re

    def cli(text: str) -> str:
        if re.fullmatch(r"\s*give (?:K_new|the new camera matrix explicitly)\s*", text):
            return f"drop --alpha (the new camera is then {default})"
        # the last alternative of a list ("; or give ...", ", or give ..."): the command line's own
        text, n = re.subn(r"; or give (?:K_new|the new camera matrix explicitly)\b",
                          f"; or drop --alpha (the new camera is then {default})", text)
        cut = 0
        if not n:
            text, cut = re.subn(r",? or give (?:K_new|the new camera matrix explicitly)\b", "", text)
        if cut and ", " in text and " or " not in text:  # (the list lost its "or" with the matrix)
            head, _, last = text.rpartition(", ")
            text = f"{head} or {last}"
        text = re.sub(r"\buse alpha=None\b", "drop --alpha", text)
        text = re.sub(r"\balpha=None\b", "no --alpha", text)
        text = re.sub(r"\balpha=([0-9.]+)", r"--alpha \1", text)
        text = re.sub(r"\bor a (larger|smaller) alpha\b", r"or use a \1 --alpha", text)
        return re.sub(r"\ba (larger|smaller) alpha\b", r"a \1 --alpha", text)

    exc.message = re.sub(r"\balpha=([0-9.]+)", r"--alpha \1", exc.message)
    exc.hint = cli(exc.hint) if exc.hint is not None else exc.hint
    exc.args = (exc.message,)
    return exc


def _setup_rectify(p):
    p.add_argument("rig", metavar="RIG", help="a rig file: rig.json (planecal calibrate-rig), an OpenCV stereo "
                   "YAML/XML or a Kalibr camchain")
    p.add_argument("--cameras", required=True, metavar="A,B",
                   help="the two cameras to rectify, e.g. left,right (A's rectified frame is the stereo frame)")
    p.add_argument("images", nargs="+", metavar="IMAGES",
                   help="images of both cameras; each goes to the camera whose name is in its file name (left03.jpg, "
                   "written as DIR/left03.jpg) or folder (left/03.jpg, written as DIR/left/03.jpg)")
    p.add_argument("-o", "--output", required=True, metavar="DIR",
                   help="folder for the rectified images (an image named after its camera keeps its name, one in a "
                   "camera's folder goes to DIR/CAMERA/), the maps and rectification.yml (created if missing)")
    p.add_argument("--alpha", type=_alpha, default=None, metavar="A",
                   help="0: only pixels both cameras see (no black border), 1: every pixel of both images kept "
                   "(default: the cameras' focal length, the image centres in view)")
    p.add_argument("--force", action="store_true", help="overwrite files in DIR")
    add_quiet(p)


@command("rectify", _setup_rectify)
def cmd_rectify(a) -> int:
    """Rectify images of two rig cameras (epipolar lines become rows) and write the maps and R1 R2 P1 P2 Q."""
    from ..io.forms import output_folder
    from ..io.maps import RECTIFICATION_FILE, check_baseline, map_paths, write_map, write_rectification
    from ..io.readers import load_rig, split_spec
    from ..io.rigs import rectify

    names = tuple(s.strip() for s in a.cameras.split(",") if s.strip())
    if len(names) != 2:
        raise InputError(f"--cameras needs two names, got {a.cameras!r}", hint="e.g. --cameras left,right")
    if names[0] == names[1]:
        raise InputError(f"--cameras names the camera {names[0]!r} twice: a stereo pair is two different cameras")
    out = Path(a.output)
    a.images = _image_files(a.images, "rectify")
    matched = match_images(a.images, names)
    target = {f: out / (cam if by_folder else "") / Path(f).name for f, (cam, by_folder) in matched.items()}
    files = ([(target[f], f) for f in a.images]
             + [(q, None) for n in names for q in map_paths(out, f"rectify_{n}")] + [(out / RECTIFICATION_FILE, None)])
    check_output_folder(a.output, files, [*a.images, str(split_spec(a.rig)[0])], a.force, "rectify")
    rig = load_rig(a.rig)
    for n in names:
        if n not in rig.cameras:
            raise InputError(f"no camera {n!r} in the rig {a.rig} (cameras: {', '.join(rig.camera_names)})",
                             hint=f"name two of {', '.join(rig.camera_names)} in --cameras")
    check_map_size({n: rig.cameras[n] for n in names}, a.rig)
    check_baseline(rig.relative_pose(names[1], names[0]).t, rig.units, names, a.rig)
    try:
        rect = rectify(rig, names[0], names[1], alpha=a.alpha)
    except InputError as exc:
        raise map_error(exc, "the cameras' focal length, with the image centres in view") from None

    def first():
        output_folder(out)
        for sub in sorted({q.parent for q in target.values()} - {out}):  # DIR/left/ of left/03.jpg
            output_folder(sub)
        written = [write_rectification(out, rect, units=rig.units, force=a.force)]
        for n in names:
            written += write_map(out, f"rectify_{n}", rect.map(n), force=a.force)
        return written

    count, written = _remap_all([(f, rect.map(matched[f][0]), target[f]) for f in a.images], a.force, a.quiet,
                                "rectifying", first)
    if not a.quiet:
        subs = sorted({q.parent.name for q in target.values() if q.parent != out})
        f = rect.P1[0, 0]
        print(f"{count} image(s) rectified ({names[0]}, {names[1]}: {'vertical' if rect.vertical else 'horizontal'} "
              f"pair, f {f:.2f} px, baseline {rect.baseline:.4g}{' ' + rig.units if rig.units else ''}) -> {out}/"
              + (f" (in {', '.join(f'{n}/' for n in subs)})" if subs else ""))
        print(f"maps -> {', '.join(str(p) for p in written)}")
    return 0
