"""planecal command line: a thin layer over the public API.

    planecal detect IMAGES... --target T -o observations.json
    planecal calibrate IMAGES... --target T -o camera.json
    planecal calibrate observations.json -o camera.json
    planecal convert zhang1998 DIR -o observations.json
    planecal export camera.json --format opencv|opencv-fisheye|json|kalibr|mrcal|colmap|ros -o camera.yml
    planecal undistort CAMERA IMAGES... -o DIR [--alpha A]
    planecal rectify RIG --cameras A,B IMAGES... -o DIR
    planecal simulate EXPERIMENT [--trials N] [--csv FILE]

Every command exits 0 on success, 2 on bad input (with ``error:`` and ``hint:`` lines on
stderr, no traceback), 3 when an optimisation does not converge, 130 when interrupted.
Every output path is checked before any work (:func:`check_outputs`); outputs are written
atomically, only over regular files (a symlink is written through to its target), and an
existing file is not overwritten without ``--force``. An option that a command or method does
not use is an error, not silently ignored (docs/bad_input.md).
"""

from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import threading
import traceback
from collections.abc import Callable, Iterable
from pathlib import Path

from .._errors import InputError, OutputError, PlanecalError
from .progress import Progress

__all__ = ["main", "build_parser", "command_of", "check_outputs", "FLAG_NAMES", "COMMAND_MODULES"]

_COMMANDS: dict[str, tuple[Callable, Callable]] = {}


def command(name: str, setup: Callable):
    """Register a subcommand: ``setup(subparser)`` adds arguments; the decorated function runs it."""

    def deco(fn):
        _COMMANDS[name] = (setup, fn)
        return fn

    return deco


# ----------------------------------------------------------------------------- helpers
def eprint(*args, **kw) -> None:
    print(*args, file=sys.stderr, **kw)


def _identity(path: str) -> tuple:
    """What makes two paths the same file: (device, inode) of an existing file, else its real path."""
    try:
        st = os.stat(path)
        return (st.st_dev, st.st_ino)
    except OSError:
        return (os.path.realpath(path),)


def input_files(inputs: Iterable[str | os.PathLike | None]) -> list[str]:
    """The files a command reads from its input arguments, for :func:`check_outputs`.

    A folder or a glob pattern stands for the files it expands to (the images of a folder, the
    files a glob matches: :func:`planecal.sources.expand_inputs`), a file for itself; what does
    not exist or expands to nothing gives nothing here (the command's reading of its inputs
    names that problem). None and empty arguments are left out.
    """
    out: list[str] = []
    for item in inputs:
        if item is None or not os.fspath(item):
            continue
        text = os.fspath(item)
        if os.path.isdir(text) or (not os.path.lexists(text) and any(ch in text for ch in "*?[")):
            from ..sources import expand_inputs  # (only then: it loads OpenCV)

            try:
                out += [os.fspath(f) for f in expand_inputs([text])]
            except InputError:
                pass
        else:
            out.append(text)
    return out


def target_file(target: str | None) -> list[str]:
    """``[target]`` if the ``--target`` argument names an existing file (a target YAML or JSON), else ``[]``
    (the file is an input of the command: no output may replace it)."""
    return [target] if target and os.path.isfile(target) else []


def check_outputs(force: bool, outputs: dict[str, str | None], inputs: Iterable[str | os.PathLike] = (), *,
                  examples: dict[str, str] | None = None) -> None:
    """Check every output of a command before any work (one rule for every command).

    ``outputs`` maps the option (``-o``, ``--csv``, ...) to its path (None: not given). Each
    must be a regular file or a new path in a folder that takes new files (a symlink counts
    as its target; folders, devices, FIFOs and sockets are refused; see
    :func:`planecal._util.check_output_path`), not exist unless ``force``, and be neither
    the same file as another output nor as one of ``inputs`` (folders and globs among them
    stand for the files they expand to: :func:`input_files`). ``examples`` maps an option to
    a file name of what it writes (``--csv``: ``table.csv``), which the refusal of a folder
    suggests inside it (default: :data:`OUTPUT_EXAMPLES`).

    Raises
    ------
    OutputError, OutputExistsError
        The first problem found, naming the path (and the options, for two that clash).
    """
    from .._util import check_output_path  # here: _util loads numpy, which planecal --version does not need

    seen: dict[tuple, str] = {}
    ins = {_identity(f): f for f in input_files(inputs)}
    examples = OUTPUT_EXAMPLES | dict(examples or {})
    for opt, path in outputs.items():
        if path is None:
            continue
        if opt in examples and os.path.isdir(path):  # (a folder: the hint names a file of the right kind)
            raise OutputError(f"output {opt} {path} is a folder",
                              hint=f"name a file inside it, e.g. {Path(path) / examples[opt]}")
        check_output_path(path, force=force)
        key = _identity(path)
        if key in seen:
            raise OutputError(f"{seen[key]} and {opt} name the same file {path}",
                              hint="give each output its own file")
        if key in ins:
            raise OutputError(f"output {opt} {path} is also an input file of this command ({ins[key]})",
                              hint="write the output to another file")
        seen[key] = opt


#: A file name of what each output option writes, for the hint when a folder is given instead.
OUTPUT_EXAMPLES = {"--csv": "table.csv", "--save-observations": "observations.json"}


def check_output(path: str | None, force: bool) -> None:
    """``check_outputs(force, {"-o": path})`` (kept for the commands that have one output)."""
    check_outputs(force, {"-o": path})


class ProgressBar(Progress):
    """A progress bar on stderr (tqdm on a terminal; nothing with ``quiet``; one closing line in a log).

    ``ProgressBar(label, quiet)(i, n, name, found)`` after item ``i`` of ``n``: see
    :class:`planecal.cli.progress.Progress`.
    """


# ----------------------------------------------------------------------------- argument types
def _number_type(convert: Callable, ok: Callable, what: str) -> Callable:
    """An argparse type: ``convert(text)`` that ``ok`` accepts, else an error saying it must be ``what``."""

    def parse(text: str):
        try:
            v = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text!r}")
        return v

    return parse


#: argparse types: an integer >= 1, a finite number > 0, a number in [0, 1)
positive_int = _number_type(int, lambda v: v >= 1, "an integer of at least 1")
positive_float = _number_type(float, lambda v: math.isfinite(v) and v > 0, "a positive finite number")
fraction = _number_type(float, lambda v: 0.0 <= v < 1.0, "a fraction in [0, 1)")


def add_output(p: argparse.ArgumentParser, required: bool = True, what: str = "output file") -> None:
    p.add_argument("-o", "--output", required=required, metavar="FILE",
                   help=f"{what}; written atomically (a symlink is written through to its target)")
    p.add_argument("--force", action="store_true", help="overwrite the output file(s) if they exist")


def add_quiet(p: argparse.ArgumentParser) -> None:
    p.add_argument("-q", "--quiet", action="store_true",
                   help="print nothing but warnings and errors (on stderr)")


#: How the option validators of the solvers spell the options on the command line.
FLAG_NAMES = {
    "distortion": "--distortion",
    "model": "--model",
    "skew": "--skew",
    "no_skew": "--no-skew",
    "fix_aspect": "--fix-aspect",
    "fix_principal_point": "--fix-principal-point",
    "fix": "--fix",
    "init": "--init",
    "refine_board": "--refine-board",
    "board_sigma_z": "--board-sigma-z",
    "image_sigma": "--image-sigma",
    "loss": "--loss",
    "loss_scale": "--loss-scale",
    "max_iterations": "--max-iterations",
    "reject_outliers": "--reject-outliers",
    "strict": "--strict",
    "start": "--start",
}


def _model_names() -> str:
    from ..models import available_models

    return ", ".join(available_models())


def add_model_options(p: argparse.ArgumentParser, *, rig: bool = False) -> None:
    """The model options of ``calibrate`` and ``calibrate-rig`` (the names of the Python API).

    The rig estimates the skew by default, a single camera does not; ``--skew`` and
    ``--no-skew`` exclude each other. ``--init`` is for a single camera only (the rig has its
    own linear start, ``--method``).
    """
    g = p.add_argument_group("model options (the same names as the Python API)")
    g.add_argument(
        "--distortion",
        default=None,
        metavar="TERMS",
        help="distortion terms to estimate: OpenCV names k1,k2,p1,p2,k3,k4,k5,k6,s1,s2,s3,s4, "
        "the paper's K1,K2,P1,P2, Wei & Ma's k1p" + (" or 'none'" if rig else ", 'none', or 'auto' (of none, k1, "
        "k1,k2, k1,p1,p2, k1,k2,k3, k1,k2,p1,p2 and k1,k2,p1,p2,k3 the one of most terms whose radial terms each lie "
        "more than 3 sigma from zero and p1,p2 jointly, and whose held-out views' RMS is not worse, beyond 1 %% and "
        "3 sigma, than that of a passing one with fewer terms; docs/weak_data.md)")
        + " (default: all terms of --model, else k1,k2,p1,p2,k3" + (")" if rig else "; k1p for --method classic)")
        + ("; NAME=TERMS,... gives each camera its own (left=k1,k2,k3,right=k1,k2; a camera not named gets the "
           "default)" if rig else ""),
    )
    skew_default = rig
    g.add_argument("--model", default=None, metavar="NAME",
                   help=f"force a lens model, one of {_model_names()} (default: the smallest model holding "
                   "the --distortion terms; a model alone estimates all its terms)" + (
                       "; NAME=MODEL,... gives each camera its own" if rig else
                       "; 'auto': calibrate opencv5 and the wide-angle models and, of those whose held-out views' "
                       "RMS is not worse, beyond 1 %% and 3 sigma, than the lowest, keep the best determined (no "
                       "parameter undetermined or on a bound), then opencv5 in a tie with wide-angle models, "
                       "then the one with fewer parameters within 1 %%"))
    sk = g.add_mutually_exclusive_group()
    sk.add_argument("--skew", dest="skew", action="store_const", const=True, default=None,
                    help="estimate the skew" + (" (default)" if skew_default else ""))
    sk.add_argument("--no-skew", dest="skew", action="store_const", const=False,
                    help="fix the skew at 0" + ("" if skew_default else " (default)"))
    g.add_argument("--fix-aspect", action="store_true",
                   help="hold fy/fx fixed (fy tied to fx) at " + ("1, square pixels (the linear start's estimate is "
                   "not kept)" if rig else "the ratio of --start fx and fy when both are given, else 1 (square "
                   "pixels; the closed-form start's estimate is not kept)") + "; a result the views contradict warns")
    g.add_argument("--fix-principal-point", action="store_true", help="keep (cx, cy) at the image centre")
    g.add_argument("--fix", action="append", default=[], metavar="NAMES",
                   help="parameters to keep at their initial values, comma-separated; may be repeated "
                   "(--fix k1 --fix k2 = --fix k1,k2); each must be estimated otherwise"
                   + ("; NAME=NAMES,... holds them in one camera (left=k3,right=k2,k3)" if rig else ""))
    if not rig:
        g.add_argument("--init", default=None, choices=["principal-lines", "zhang"],
                       help="initialisation: principal-lines (the paper's, default) or zhang (Zhang's IAC "
                       "closed form)")
    g.add_argument("--refine-board", type=positive_float, default=None, metavar="SIGMA",
                   help="rigorous bundle: board points are weighted unknowns with this a-priori sigma (board units)")
    g.add_argument("--board-sigma-z", type=positive_float, default=None, metavar="SIGMA",
                   help="a-priori sigma of the board flatness (board units; needs --refine-board, "
                   "default: its SIGMA)")
    g.add_argument("--image-sigma", type=positive_float, default=None, metavar="PX",
                   help="a-priori image sigma in pixels that weights the board priors (needs --refine-board; "
                   "default: estimated with the board, sigma0 of the refined solution iterated until it settles)")
    g.add_argument("--loss", default=None, choices=["linear", "huber", "cauchy"],
                   help="loss on each point's residual: linear (least squares, default), huber or cauchy (robust)")
    g.add_argument("--loss-scale", type=positive_float, default=None, metavar="PX",
                   help="scale of the robust loss in pixels (needs --loss huber or cauchy; default 1)")
    g.add_argument("--max-iterations", type=positive_int, default=None, metavar="N",
                   help="bundle-adjustment iteration limit (default: the method's, 200 for the bundles)")


def fix_list(values: list[str] | str | None) -> list[str]:
    """``--fix`` values (repeated and/or comma-separated) as one list."""
    if values is None:
        return []
    if isinstance(values, str):
        values = [values]
    return [s.strip() for v in values for s in v.split(",") if s.strip()]


def model_kwargs(a: argparse.Namespace, *, skew_default: bool = False) -> dict:
    """The Python API's keyword arguments of the model options (defaults filled in)."""
    kw = dict(
        distortion=a.distortion,
        model=a.model,
        skew=skew_default if a.skew is None else a.skew,
        fix_aspect=a.fix_aspect,
        fix_principal_point=a.fix_principal_point,
        fix=fix_list(a.fix),
        refine_board=a.refine_board,
        board_sigma_z=a.board_sigma_z,
        image_sigma=a.image_sigma,
        loss=a.loss or "linear",
        loss_scale=1.0 if a.loss_scale is None else a.loss_scale,
    )
    if hasattr(a, "init"):
        kw["init"] = a.init or "principal-lines"
    if a.max_iterations is not None:
        kw["max_iterations"] = a.max_iterations
    return kw


def check_model_options(kw: dict, names: dict[str, str] | None = None) -> None:
    """Validate the model keyword arguments ``kw`` before any work, in the words of the command line.

    The validators of the solvers' entry points (:mod:`planecal.solvers.options`), with the
    flag names. Options that need another one are found here too: ``--loss-scale`` without a
    robust ``--loss``, ``--board-sigma-z`` / ``--image-sigma`` without ``--refine-board``.
    """
    from ..models import get_model
    from ..solvers.options import check_common_options, check_fix, select_model

    names = FLAG_NAMES | dict(names or {})
    if str(kw.get("distortion")).strip().lower() == "auto":  # the terms are the choice's
        if kw["model"] == "auto":
            raise InputError("--distortion auto and --model auto cannot go together",
                             hint="choose the model with --model auto, or its OpenCV terms with --distortion auto")
        kw = kw | {"distortion": None}
    if kw["model"] == "auto":  # the candidates' terms are the choice's
        for opt in ("distortion", "fix", "start"):
            if kw.get(opt):
                raise InputError(f"--model auto chooses the model and its terms itself; --{opt} cannot go with it",
                                 hint="name a model (e.g. --model kb4) to pass terms, fixed parameters or starts")
    else:
        model_name, terms = select_model(kw["distortion"], kw["model"], names=names)
        lens = get_model(model_name)
        check_fix(lens.param_names, terms, kw["fix"], skew=kw["skew"], fix_aspect=kw["fix_aspect"],
                  fix_principal_point=kw["fix_principal_point"], names=names)
        if kw.get("start"):
            lens.check_ranges(kw["start"], "--start: ")
    check_common_options(loss=kw["loss"], loss_scale=kw["loss_scale"], refine_board=kw["refine_board"],
                         board_sigma_z=kw["board_sigma_z"], image_sigma=kw["image_sigma"],
                         max_iterations=kw.get("max_iterations", 200), names=names,
                         reject_outliers=kw.get("reject_outliers"))


def given(a: argparse.Namespace, dest: str) -> bool:
    """True if the option ``dest`` was given on the command line (its default is None, False or [])."""
    v = getattr(a, dest, None)
    return v is not None and v is not False and v != []


def flag(a: argparse.Namespace, dest: str) -> str:
    """The flag of ``dest`` as given (``--skew`` / ``--no-skew`` for the skew)."""
    if dest == "skew":
        return "--skew" if a.skew else "--no-skew"
    return "--" + dest.replace("_", "-")


def refuse_unused(a: argparse.Namespace, context: str, uses: set[str], users: dict[str, list[str]]) -> None:
    """An option given but not used in ``context`` (e.g. ``--method mmatrix``) is an error naming both.

    ``uses``: the options ``context`` takes; ``users``: option -> the contexts that take it.
    """
    for dest, where in users.items():
        if dest not in uses and given(a, dest):
            raise InputError(
                f"{flag(a, dest)} has no effect with {context}",
                hint=f"{flag(a, dest)} applies to {', '.join(where)}; drop it" if where else f"drop {flag(a, dest)}",
            )


_API_ARG = None


def api_to_cli(text: str) -> str:
    """The Python API's argument spellings in a message replaced by the CLI's options.

    ``fix_principal_point=True`` -> ``--fix-principal-point``, ``init="zhang"`` -> ``--init zhang``,
    ``max_iterations=500`` -> ``--max-iterations 500``, ``force=True`` -> ``--force``, for every
    argument of :data:`FLAG_NAMES` (solvers name their arguments; the command line names its options).
    """
    import re

    global _API_ARG
    names = FLAG_NAMES | {"force": "--force", "min_views": "--min-views", "every": "--every"}
    if _API_ARG is None:
        alt = "|".join(sorted(map(re.escape, names), key=len, reverse=True))
        _API_ARG = re.compile(rf"(?<![\w.\-])({alt})=(True\b|False\b|\"([^\"]*)\"|'([^']*)'|)")

    def sub(m):
        flag = names[m.group(1)]
        value = m.group(2)
        if value == "True":
            return flag
        if value == "False":
            return names.get(f"no_{m.group(1)}", f"{flag} false")
        if value.startswith(("\"", "'")):
            return f"{flag} {m.group(3) if m.group(3) is not None else m.group(4)}"
        after = m.string[m.end():m.end() + 1]  # ``fix= names k1``: the flag alone; ``max_iterations=500``: a space
        return flag if not after or after.isspace() or after in ",;:)" else f"{flag} "

    return _API_ARG.sub(sub, text)


#: The Python API's words in the advice of a result's warnings (saved in files as the API states them)
#: and in the solvers' refusals (``--strict``'s quotes the warnings), as the command line spells them:
#: one table for the summaries (calibrate, calibrate-rig, show) and the refusals, so they cannot drift.
CLI_WORDS = {
    "(fix_aspect)": "(--fix-aspect)",
    "drop fix_aspect for that camera": "drop --fix-aspect (it holds every camera's ratio on the command line)",
    "drop fix_aspect": "drop --fix-aspect",
    "(start fx and fy)": "(--start fx=...,fy=...)",
    "(distortion auto)": "(--distortion auto)",
    "(e.g. distortion ": "(e.g. --distortion ",
    "(refine='poses')": "(--refine poses)",
    "(refine='full')": "(--refine full)",
    "strict:": "--strict:",
    "drop strict": "drop --strict",
    "drop model,": "drop --model,",
    "(refine_intrinsics=True; command line --refine-intrinsics)": "(--refine-intrinsics)",
    "(refine=True)": "(--refine)",
    "(fix_principal_point)": "(--fix-principal-point)",
    "start={'cx': ..., 'cy': ...} with fix='cx,cy'": "--start cx=...,cy=... with --fix cx,cy",
    "drop fix_principal_point for that camera": "drop --fix-principal-point (it holds every camera's centre on the "
                                                "command line)",
    "drop fix_principal_point": "drop --fix-principal-point",
    '(method="classic")': "(--method classic)",
    "(start cx and cy,": "(--start cx=...,cy=...,",
    "(skew=False)": "(--no-skew)",
    "its implied std is above max_centre_std =": "its implied std is above the limit of",
}
_CLI_WORDS_RE = None


def _cli_words(text: str) -> str:
    """``text`` with every :data:`CLI_WORDS` entry replaced, in one pass (longest first), and only where it
    does not continue a word or a flag (``--strict:`` stays as it is)."""
    import re

    global _CLI_WORDS_RE
    if _CLI_WORDS_RE is None:
        alt = "|".join(map(re.escape, sorted(CLI_WORDS, key=len, reverse=True)))
        _CLI_WORDS_RE = re.compile(rf"(?<![\w-])(?:{alt})")
    return _CLI_WORDS_RE.sub(lambda m: CLI_WORDS[m.group(0)], text)


def cli_text(text: str) -> str:
    """A summary to print on the command line: its warnings' advice in the command line's words."""
    return api_to_cli(_cli_words(text))


def cli_error(exc: PlanecalError, words: dict[str, str] | None = None) -> PlanecalError:
    """A solver's refusal in the command line's words: :data:`CLI_WORDS` (also in the warnings a
    ``--strict`` refusal quotes), then the command's own ``words`` (:func:`translate`)."""
    exc.message = _cli_words(exc.message)
    exc.hint = _cli_words(exc.hint) if exc.hint else exc.hint
    return translate(exc, words or {})


def print_summary(text: str, quiet: bool, *, warnings: tuple[str, ...] = ("WARNING: ",)) -> None:
    """A result's summary ``text`` on stdout; with ``quiet`` (``-q``) only its warning lines (those that
    start with one of ``warnings``), on stderr, for ``-q`` prints nothing but warnings and errors: a
    scripted ``-q`` run is still told what is wrong with the result it gets."""
    if not quiet:
        print(text)
        return
    for line in text.splitlines():
        if line.startswith(warnings):
            eprint(line)


def translate(exc: PlanecalError, words: dict[str, str]) -> PlanecalError:
    """``exc`` with the Python API's argument spellings in its message and hint replaced by the CLI's."""
    for api, cli in words.items():
        exc.message = exc.message.replace(api, cli)
        if exc.hint:
            exc.hint = exc.hint.replace(api, cli)
    exc.args = (exc.message,)
    return exc


def parse_start(text: str) -> dict[str, float]:
    """``"xi=1,alpha=0.6"`` -> ``{"xi": 1.0, "alpha": 0.6}`` (``--start``)."""
    out = {}
    for item in (s.strip() for s in text.split(",")):
        if not item:
            continue
        name, eq, value = item.partition("=")
        try:
            if not eq:
                raise ValueError
            out[name.strip()] = float(value)
        except ValueError:
            raise InputError(f"--start needs NAME=VALUE pairs, got {item!r}",
                             hint="e.g. --start xi=1,alpha=0.6") from None
    return out


def add_input_options(p: argparse.ArgumentParser, *, min_views: int | None = None) -> None:
    """Options of the image inputs (images, folders, videos): ``--every``, ``-j`` [, ``--min-views``].

    Their defaults are None (not given; see :func:`check_input_options`): ``--every`` 1,
    ``-j`` one worker per core, ``--min-views`` ``min_views``.
    """
    g = p.add_argument_group("image inputs (image files, folders of images, videos)")
    g.add_argument("--every", type=positive_int, default=None, metavar="N",
                   help="videos: use every N-th frame (frames 0, N, 2N, ...; default 1, every frame)")
    g.add_argument("-j", "--jobs", type=positive_int, default=None, metavar="N",
                   help="detect in N worker processes (default: one per core)")
    if min_views is not None:
        g.add_argument("--min-views", type=positive_int, default=None, metavar="N",
                       help=f"fewest images in which the target must be found (default {min_views})")


def check_input_options(a: argparse.Namespace, inputs: list[str | os.PathLike], observations: bool) -> None:
    """The input options that cannot take effect are errors, before any work.

    ``--every``, ``-j`` and ``--min-views`` with an observations file (``observations``), and an
    ``--every`` other than 1 when no input is a video.
    """
    given = [(f, getattr(a, d, None)) for f, d in (("--every", "every"), ("-j/--jobs", "jobs"),
                                                    ("--min-views", "min_views"))]
    given = [(f, v) for f, v in given if v is not None]
    if observations and given:
        raise InputError(f"{given[0][0]} has no effect with an observations file (the points are detected already)",
                         hint=f"{given[0][0]} applies to images and videos; drop it")
    if not observations and getattr(a, "every", None) not in (None, 1):
        from ..sources import VIDEO_SUFFIXES, expand_inputs

        if not any(Path(f).suffix.lower() in VIDEO_SUFFIXES for f in expand_inputs(list(inputs))):
            raise InputError(f"--every {a.every} has no effect: none of the inputs is a video",
                             hint="--every N keeps every N-th frame of a video; drop it for image files")


def cli_hint(hint: str | None) -> str | None:
    """An API hint with the API argument names replaced by the CLI's option names."""
    return None if hint is None else hint.replace("min_views=", "--min-views ")


def preload(*modules: str) -> threading.Thread:
    """Import ``modules`` in a background thread and return it (join it before using them).

    The calibrating commands start this once the detection workers run, so that the solver
    modules load while the workers detect (the main process would only wait) instead of after.
    The thread then also finds the BLAS libraries the solvers limit to one thread
    (:func:`planecal._perf.find_blas`: threadpoolctl's look at the ~100 libraries loaded with
    OpenCV, ~5 ms that the first solve would wait for).
    """

    def run():
        import importlib

        for m in modules:
            try:
                importlib.import_module(m)
            except BaseException:  # noqa: BLE001  (the main thread's own import reports it)
                return
        from .._perf import find_blas

        find_blas()

    t = threading.Thread(target=run, name="planecal-preload", daemon=True)
    t.start()
    return t


def scan_inputs(inputs: list[str], target, *, quiet: bool, label: str = "detecting", every: int = 1,
                jobs: int | None = None, on_start: Callable[[], object] | None = None):
    """Detect ``target`` in images, folders and videos (progress bar, warnings, skipped list).

    Detection always runs in worker processes (``jobs`` of them, default one per core), so that
    Ctrl-C ends the run at once even while OpenCV works. ``on_start()`` is called once, when the
    first image is done (the workers have started then).
    """
    from ..sources import resolve_jobs
    from ..targets import scan_images

    bar = ProgressBar(label, quiet)

    def progress(i: int, n: int, name: str, found: bool) -> None:
        nonlocal on_start
        if on_start is not None:
            on_start, start = None, on_start
            start()
        bar(i, n, name, found)

    scan = scan_images(inputs, target, progress=progress, warn=lambda m: eprint(f"warning: {m}"), every=every,
                       jobs=resolve_jobs(jobs))
    missing = scan.not_found  # unreadable files were warned about one by one
    if missing:  # (a warning: also with quiet, which silences only the progress)
        prefix = "" if label == "detecting" else label.removesuffix("detecting").rstrip(": ") + ": "
        names = ", ".join(missing[:10]) + (f", ... ({len(missing)} in all)" if len(missing) > 10 else "")
        eprint(f"warning: {prefix}target not found in {len(missing)} image(s), skipped: {names}")
    return scan


def is_observations_file(inputs: list[str]) -> bool:
    """True if ``inputs`` is one observations file (``*.json``) rather than images."""
    return len(inputs) == 1 and str(inputs[0]).lower().endswith(".json")


def _is_observations(path) -> bool:
    """Whether ``path`` is a planecal observations file (single camera or rig), by its ``format``."""
    from ..observations import FORMAT, RIG_OBSERVATIONS_FORMAT

    try:
        from .._util import read_json

        return read_json(path).get("format") in (FORMAT, RIG_OBSERVATIONS_FORMAT)
    except PlanecalError:
        return False


def _same_board(a, b) -> bool:
    """Whether two target descriptions are one board (the same points, in millimetres when both
    have a unit: ``chessboard:9x6:2.5cm`` is ``chessboard:9x6:25mm``)."""
    import numpy as np

    from ..observations import BOARD_UNIT_MM as mm

    pa, pb = a.object_points(), b.object_points()
    if pa.shape != pb.shape or type(a) is not type(b):
        return False
    ua, ub = getattr(a, "unit", None), getattr(b, "unit", None)
    fa, fb = (mm[ua], mm[ub]) if ua in mm and ub in mm else (1.0, 1.0)
    return bool(np.allclose(pa * fa, pb * fb, rtol=1e-9, atol=0.0))


def check_target_of_file(target: str, recorded: list[str | None], path: str, quiet: bool) -> None:
    """``--target`` given with an observations file ``path`` whose views were detected with the
    targets ``recorded`` (one per camera; None: not recorded): an error if it names another board,
    else a note that it is not used (the file's points are)."""
    from ..targets import parse_target

    given = parse_target(target)
    for spec in recorded:
        if not spec:
            continue
        try:
            board = parse_target(spec)
        except PlanecalError:  # (a synthetic or foreign target text: compared as text)
            board = None
        if given.spec != spec if board is None else not _same_board(given, board):
            raise InputError(f"--target {target} contradicts the observations file {path}, whose target is {spec}",
                             hint="drop --target (the file's points are used as they are)")
    if not quiet:
        eprint(f"note: --target is not used for the observations file {path} (its points are)")


def read_inputs(inputs: list[str], target: str | None, quiet: bool, min_views: int | None = 3, *,
                every: int | None = 1, jobs: int | None = None, on_start: Callable[[], object] | None = None,
                least: int = 1):
    """Observations from one observations file, or from images, folders and videos detected with --target
    (see :func:`scan_inputs` for ``on_start``; None for ``min_views`` / ``every`` is 3 / 1; ``least``: the
    fewest views the command can use, the lowest ``--min-views`` a hint may suggest)."""
    from .._errors import DetectionError
    from ..observations import Observations
    from ..targets.observed import read_observations

    if is_observations_file(inputs):
        obs = read_observations(inputs[0], Observations)
        if target:
            check_target_of_file(target, [obs.target], inputs[0], quiet)
        return obs
    jsons = [f for f in inputs if str(f).lower().endswith(".json") and _is_observations(f)]
    if jsons:  # (another .json, e.g. a camera result a glob caught, is skipped as not an image)
        raise InputError(f"{jsons[0]} is an observations file among {len(inputs)} inputs: give either one "
                         "observations file or images, folders and videos",
                         hint="calibrate the observations file alone, or detect the images into one file first "
                         "(planecal detect)")
    if not target:
        raise InputError(
            "images need a target description",
            hint="pass --target, e.g. --target chessboard:9x6:30mm (inner corners), or give an observations.json",
        )
    from ..targets import parse_target

    scan = scan_inputs(inputs, parse_target(target), quiet=quiet, every=every or 1, jobs=jobs, on_start=on_start)
    try:
        obs = scan.observations(min_views=3 if min_views is None else min_views, least=least)
    except DetectionError as exc:
        raise DetectionError(exc.message, cli_hint(exc.hint)) from None
    left_out = {n: r.removeprefix("left out: ") for n, r in obs.skipped_reasons.items() if r.startswith("left out")}
    if left_out:  # (a warning: also with quiet)
        eprint(f"warning: target unusable in {len(left_out)} image(s), left out: "
               + ", ".join(f"{n} ({r})" for n, r in left_out.items()))
    return obs


#: What a target argument takes (--target of detect, calibrate, calibrate-rig; planecal target's
#: TARGET): every kind :func:`planecal.targets.parse_target` reads (docs/targets.md).
TARGET_HELP = ("KIND:COLSxROWS:SIZE[UNIT] with KIND chessboard (COLSxROWS inner corners), circles or acircles "
               "(e.g. chessboard:9x6:30mm, acircles:4x11:20mm); charuco:SXxSY:SQUARE:MARKER:DICT (e.g. "
               "charuco:5x7:30mm:22mm:DICT_5X5_100); aprilgrid:COLSxROWS:TAGSIZE:SPACING (e.g. "
               "aprilgrid:6x6:88mm:0.3); or a target file: a Kalibr target YAML or a planecal target JSON "
               "(docs/targets.md)")


# ----------------------------------------------------------------------------- detect
def _setup_detect(p):
    p.add_argument("images", nargs="+", help="image files, folders of images or video files")
    p.add_argument("--target", required=True, help=f"the board: {TARGET_HELP}")
    add_output(p, what="observations file to write")
    add_input_options(p)
    add_quiet(p)


@command("detect", _setup_detect)
def cmd_detect(a) -> int:
    """Detect the target in images, folders and videos and write an observations file (the input of calibrate)."""
    check_outputs(a.force, {"-o": a.output}, inputs=[*a.images, *target_file(a.target)],
                  examples={"-o": "observations.json"})
    check_input_options(a, a.images, observations=is_observations_file(a.images))
    obs = read_inputs(a.images, a.target, a.quiet, min_views=1, every=a.every, jobs=a.jobs)
    obs.save(a.output, force=a.force)
    if not a.quiet:
        print(f"{len(obs)} view(s), {obs.n_points} points -> {a.output}")
    return 0


# ----------------------------------------------------------------------------- calibrate
# the options each --method uses (the others are refused, not ignored)
_MODEL_OPTIONS = {"distortion", "model", "skew", "fix_aspect", "fix_principal_point", "fix", "init", "refine_board",
                  "board_sigma_z", "image_sigma", "loss", "loss_scale", "max_iterations", "start", "strict",
                  "reject_outliers"}
METHOD_OPTIONS = {
    "bundle": _MODEL_OPTIONS,
    "tsai": {"sx", "full", "max_iterations"},
    "mmatrix": set(),
    "classic": {"distortion", "model", "skew", "fix", "max_iterations"},
}


def _users(table: dict[str, set[str]], prefix: str) -> dict[str, list[str]]:
    """Option -> the contexts of ``table`` that use it (``prefix`` + context name)."""
    every = sorted(set().union(*table.values()))
    return {o: [f"{prefix}{m}" for m, uses in table.items() if o in uses] for o in every}


def _setup_calibrate(p):
    p.add_argument("inputs", nargs="+",
                   help="images, folders of images or videos (with --target), or one observations.json")
    p.add_argument("--target", default=None, help=f"the board in the images (not with an observations file): "
                   f"{TARGET_HELP}")
    add_input_options(p, min_views=3)
    p.add_argument(
        "--method",
        default="bundle",
        choices=list(METHOD_OPTIONS),
        help="bundle: the planar method (Zhang Y-J 2003, default); tsai, mmatrix, classic: the baselines of "
        "Wei & Ma 1994, which need planes at known positions (world_from_board in the observations file)",
    )
    p.add_argument("--sx", type=positive_float, default=None,
                   help="--method tsai with coplanar points: the known scale factor s_x = fx/fy")
    p.add_argument("--full", action="store_true", help="--method tsai: end with a full nonlinear optimisation")
    p.add_argument("--start", default=None, metavar="NAME=VALUE,...",
                   help="start values of model parameters, e.g. xi=1 (with --fix xi they are kept); intrinsics "
                   "(fx=860,cx=640) make a start of their own beside the closed forms, the lowest cost wins")
    add_weak_data_options(p)
    add_output(p, what="result file to write (planecal-camera)")
    add_model_options(p)
    add_quiet(p)


def add_weak_data_options(p: argparse.ArgumentParser) -> None:
    """``--strict`` and ``--reject-outliers K`` (calibrate and calibrate-rig; docs/weak_data.md)."""
    p.add_argument("--strict", action="store_true",
                   help="refuse (exit 3, nothing written) a result in which the views do not determine a parameter "
                   "(the warnings name it otherwise)")
    p.add_argument("--reject-outliers", type=_number_type(float, lambda v: math.isfinite(v) and v > 0,
                                                          "a positive number (K, in units of sigma0)"),
                   default=None, metavar="K",
                   help="remove the points with a residual above K sigma0 and re-solve until none is left (off by "
                   "default; the result lists the removed points)")


def weak_data_kwargs(a: argparse.Namespace) -> dict:
    """The API arguments of :func:`add_weak_data_options` that were given."""
    kw = {}
    if getattr(a, "strict", False):
        kw["strict"] = True
    if getattr(a, "reject_outliers", None) is not None:
        kw["reject_outliers"] = a.reject_outliers
    return kw


def _check_calibrate_options(a) -> None:
    """Every option of ``calibrate`` checked against the method and each other, before any work."""
    refuse_unused(a, f"--method {a.method}", METHOD_OPTIONS[a.method], _users(METHOD_OPTIONS, "--method "))
    if a.method == "bundle":
        check_model_options(calibrate_kwargs(a))
    elif a.method == "classic":
        from ..models import get_model
        from ..solvers.classic import classic_model
        from ..solvers.options import check_fix

        name, terms = classic_model(a.distortion, a.model, names=FLAG_NAMES)
        check_fix(get_model(name).param_names, terms, fix_list(a.fix), skew=bool(a.skew), fix_aspect=False,
                  fix_principal_point=False, names=FLAG_NAMES)


def calibrate_kwargs(a: argparse.Namespace) -> dict:
    """The keyword arguments of :func:`planecal.solvers.single.calibrate` for the options of ``calibrate``
    (model, ``--start``, ``--strict``, ``--reject-outliers``); ``planecal batch`` builds its entries'
    arguments here too, so that an entry means what the command means."""
    return model_kwargs(a) | ({"start": parse_start(a.start)} if a.start else {}) | weak_data_kwargs(a)


def calibrate_from_args(a: argparse.Namespace, obs):
    """The result of ``planecal calibrate`` with the options ``a`` on the observations ``obs`` (also the
    one of a ``planecal batch`` ``[[camera]]`` entry); the solver's messages in the flags' words."""
    from ..solvers.single import calibrate

    kw = calibrate_kwargs(a)
    least = getattr(a, "min_views", None)
    if least is not None and least < 3:  # (the images' --min-views 2 passed detection, and the calibration
        kw["min_views"] = max(least, 2)  # refused its 2 views: it needs 3 unless told, as min_views=2 in Python)
    try:
        return calibrate(obs, **kw) if a.method == "bundle" else _baseline(a, obs)
    except PlanecalError as exc:
        raise cli_error(exc) from None


def _baseline(a, obs):
    """The Wei & Ma 1994 baselines, on observations of planes at known relative positions."""
    if not obs.has_known_planes:
        missing = [v.name for v in obs.views if v.world_from_board is None]
        raise InputError(
            f"--method {a.method} needs planes at known relative positions, but views "
            f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''} have no world_from_board",
            hint="give the plane poses in the observations file (see docs/file_formats.md), or use --method bundle",
        )
    iterations = 100 if a.max_iterations is None else a.max_iterations
    if a.method == "tsai":
        from ..solvers.tsai import tsai

        return tsai(obs, sx=a.sx, full=a.full, max_iterations=iterations)
    if a.method == "mmatrix":
        from ..solvers.mmatrix import mmatrix

        return mmatrix(obs)
    from ..solvers.classic import classic

    return classic(obs, distortion=a.distortion, model=a.model,
                   skew=bool(a.skew), fix=fix_list(a.fix), max_iterations=iterations)


@command("calibrate", _setup_calibrate)
def cmd_calibrate(a) -> int:
    """Calibrate one camera from images of a planar target (files, folders, videos) or from an observations file."""
    _check_calibrate_options(a)
    check_outputs(a.force, {"-o": a.output}, inputs=[*a.inputs, *target_file(a.target)],
                  examples={"-o": "camera.json"})
    check_input_options(a, a.inputs, observations=is_observations_file(a.inputs))
    loader = []
    obs = read_inputs(a.inputs, a.target, a.quiet, min_views=a.min_views, every=a.every, jobs=a.jobs,
                      on_start=lambda: loader.append(preload("planecal.solvers.single", "planecal.report.summary")),
                      least=3)
    for t in loader:
        t.join()
    from ..report.summary import format_calibration

    res = calibrate_from_args(a, obs)
    res.save(a.output, force=a.force)
    print_summary(cli_text(format_calibration(res)), a.quiet)
    if not a.quiet:
        print(f"-> {a.output}")
    return 0


# ----------------------------------------------------------------------------- convert
def _setup_convert(p):
    p.add_argument("source_format", choices=["zhang1998"],
                   help="format of the input: zhang1998 (Zhang's Model.txt + data1.txt ... of MSR-TR-98-71)")
    p.add_argument("path", help="input folder (zhang1998: Model.txt + data*.txt)")
    p.add_argument("--image-size", default="640x480", metavar="WxH",
                   help="WIDTHxHEIGHT of the images in pixels (default %(default)s)")
    add_output(p, what="observations file to write")


@command("convert", _setup_convert)
def cmd_convert(a) -> int:
    """Convert calibration data of another tool into a planecal observations file."""
    from ..io.zhang1998 import read_zhang1998

    try:
        w, h = (int(x) for x in a.image_size.lower().split("x"))
    except ValueError:
        raise InputError(f"--image-size must look like 640x480, got {a.image_size!r}") from None
    if w < 1 or h < 1:
        raise InputError(f"--image-size must be positive, got {a.image_size!r}")
    folder = Path(a.path)
    check_outputs(a.force, {"-o": a.output}, inputs=sorted(folder.iterdir()) if folder.is_dir() else [a.path])
    obs = read_zhang1998(a.path, image_size=(w, h))
    obs.save(a.output, force=a.force)
    print(f"{len(obs)} view(s), {obs.n_points} points -> {a.output}")
    return 0


# ----------------------------------------------------------------------------- export
def _export_formats() -> dict:
    from ..io.export_formats import FORMATS

    return FORMATS


def _setup_export(p):
    p.add_argument("result", metavar="INPUT",
                   help="a calibration: camera.json (planecal-camera), an intrinsics file, rig.json (planecal-rig), "
                   "rig.json:NAME for one camera of a rig, or another tool's camera file (OpenCV YAML/XML, Kalibr "
                   "camchain[:camN], mrcal .cameramodel, COLMAP cameras.txt[:ID], ROS camera_info)")
    p.add_argument("--format", required=True, choices=list(_export_formats()),
                   help="; ".join(f"{k}: {v.description}" for k, v in _export_formats().items()))
    add_output(p, what="output file (for --format mrcal or ros of a rig: a folder, created if missing)")
    add_quiet(p)
    p.add_argument("--cameras", default=None, metavar="A,B",
                   help="opencv-stereo and ros of a rig: the two camera names, e.g. left,right (default: the "
                   "reference camera and the other one of a two-camera rig)")
    p.add_argument("--units", default=None, choices=["mm", "cm", "m", "in"],
                   help="kalibr, opencv-stereo, ros stereo: the unit of the rig's translations (the board unit: "
                   "mm, cm, m or in) when the rig does not record it")
    p.add_argument("--max-refit-rms", type=_number_type(float, lambda v: math.isfinite(v) and v >= 0,
                                                         "a non-negative number of pixels"),
                   default=None, metavar="PX",
                   help="a camera the format cannot hold exactly (a skew, a correction model) is re-fitted over the "
                   "image; accept a re-fit up to PX pixels RMS (default 0.01; a worse one is refused)")


def refuse_folder(path: str | os.PathLike, command: str, takes: str) -> None:
    """An :class:`InputError` if ``path`` is a folder: ``command`` takes a file (``takes`` says which).

    The hint names up to three ``.json`` files in the folder (``camera.json`` and ``rig.json``
    first, which ``calibrate`` and ``calibrate-rig`` are usually told to write), if it has any.
    """
    if not os.path.isdir(path):
        return
    try:
        names = sorted((p.name for p in Path(path).iterdir() if p.suffix.lower() == ".json" and p.is_file()),
                       key=lambda n: (n not in ("camera.json", "rig.json"), n))
    except OSError:
        names = []
    hint = (f"give a file in it, e.g. {', '.join(str(Path(path) / n) for n in names[:3])}" if names else
            "name the file that planecal calibrate or calibrate-rig wrote (its -o)")
    raise InputError(f"{path} is a folder: {command} takes {takes}", hint=hint)


def observations_refusals(path: str) -> dict[str, tuple[str, str]]:
    """What a file of detected points is and what to do with it, by class name (for the commands
    that need a calibration: ``export``, ``report``, ``diff``)."""
    import shlex

    arg = shlex.quote(str(path))  # (a path with spaces: the command as printed runs)
    return {
        "Observations": ("an observations file (detected image points, no calibration)",
                         f"calibrate it first: planecal calibrate {arg} -o camera.json"),
        "RigObservations": ("a rig observations file (detected image points, no calibration)",
                            f"calibrate it first: planecal calibrate-rig {arg} -o rig.json"),
    }


def _not_exportable(path: str, obj) -> InputError:
    """The refusal for a planecal file that holds no camera calibration."""
    kind = type(obj).__name__
    what = {
        **observations_refusals(path),
        "TwoPlaneCamera": ("a two-plane camera model (planecal-twoplane): it has no intrinsic matrix or "
                           "distortion coefficients to export",
                           "the file itself is the exchange format (docs/file_formats.md); for an OpenCV camera "
                           "calibrate with planecal calibrate --method classic"),
        "RadialCorrection": ("a radial correction (planecal-radial-correction), not a camera calibration",
                             "calibrate the camera (e.g. planecal calibrate --method classic) and export that result"),
        "ImagePoints": ("an image points file (planecal-image-points: the pixels planecal measure reads)",
                        "export a camera result (planecal-camera) or a rig result (planecal-rig)"),
        "Points3D": ("a 3-D points file (planecal-points3d: what planecal measure writes)",
                     "export a camera result (planecal-camera) or a rig result (planecal-rig)"),
    }.get(kind, (f"a {kind}", "export a camera result (planecal-camera) or a rig result (planecal-rig)"))
    return InputError(f"{path} is {what[0]}: there is no camera to export", hint=what[1])


#: the Python API's words in export messages, as the command line spells them
EXPORT_WORDS = {
    "max_refit_rms=": "--max-refit-rms ",
    "skew=False (the skew fixed at 0)": "--no-skew",
    "distortion=": "--distortion ",
    "cameras='NAME1,NAME2'": "--cameras NAME1,NAME2",
    "cameras='left,right'": "--cameras left,right",
    "pass units='mm'": "pass --units mm",
    "pass units=": "pass --units",
    "cameras has no effect": "--cameras has no effect",
    "cameras is for": "--cameras is for",
    "cameras names the camera": "--cameras names the camera",
    "cameras needs two names": "--cameras needs two names",
    "units has no effect": "--units has no effect",
    "units=": "--units ",
    "drop units:": "drop --units:",
    "units must be": "--units must be",
    "units is for": "--units is for",
}


def _export_error(exc: PlanecalError) -> PlanecalError:
    """An export error in the command line's words (``format kalibr`` -> ``--format kalibr``, ...)."""
    import re

    exc = translate(exc, EXPORT_WORDS)
    names = "|".join(re.escape(f) for f in sorted(_export_formats(), key=len, reverse=True))
    flag = re.compile(rf"(?<![-\w])format (?=(?:{names})\b)")
    exc.message = flag.sub("--format ", exc.message)
    exc.hint = flag.sub("--format ", exc.hint) if exc.hint else exc.hint
    exc.args = (exc.message,)
    return exc


@command("export", _setup_export)
def cmd_export(a) -> int:
    """Export a camera or rig calibration to OpenCV, Kalibr, mrcal, COLMAP, ROS or planecal's intrinsics JSON.

    A camera a format cannot hold exactly (a skew: OpenCV's functions ignore K[0,1]; a correction
    model) is re-fitted over the image and the fit printed, or refused when the fit is worse than
    --max-refit-rms (0.01 px); nothing is written that the other tool would silently read wrong.
    """
    from ..io.forms import MAX_REFIT_RMS
    from ..io.readers import split_spec
    from ..io.results import load_entry
    from ..io.rigs import CameraRig
    from ..io.writers import FORMATS, export, output_paths
    from ..models.camera import Camera
    from ..solvers.results import CalibrationResult
    from ..solvers.rig import RigResult

    if a.cameras is not None and a.format not in ("opencv-stereo", "ros"):
        raise InputError(f"--cameras has no effect with --format {a.format}",
                         hint="--cameras is for --format opencv-stereo and ros of a rig")
    if a.units is not None and a.format not in ("kalibr", "ros", "opencv-stereo"):
        raise InputError(f"--units has no effect with --format {a.format}",
                         hint="--units is for --format kalibr, opencv-stereo and ros (stereo)")
    path, name = split_spec(a.result)
    refuse_folder(path, "export", "a calibration file (camera.json, rig.json, an intrinsics file or another tool's "
                  "camera file)")
    # a rig as mrcal or ros is a folder of files: -o names a folder (created if missing), checked once
    # the file says what it holds; any other output is checked before the file is read
    maybe_folder = FORMATS[a.format].rig_output == "folder" and (
        os.path.isdir(a.output) or str(a.output).endswith(("/", os.sep)) or not Path(a.output).suffix)
    if not maybe_folder:
        check_outputs(a.force, {"-o": a.output}, inputs=[path])
    obj = load_entry(path, name)
    if not isinstance(obj, CalibrationResult | Camera | RigResult | CameraRig):
        raise _not_exportable(str(path), obj)
    limit = MAX_REFIT_RMS if a.max_refit_rms is None else a.max_refit_rms
    notes: list[str] = []
    try:
        outs = output_paths(obj, a.format, a.output, camera=name, cameras=a.cameras, where=str(path))
        if outs != [Path(a.output)]:
            if os.path.lexists(a.output) and not os.path.isdir(a.output):
                raise OutputError(f"-o {a.output} is a file, but --format {a.format} of a rig writes a folder "
                                  f"({', '.join(p.name for p in outs)})",
                                  hint="name a folder (it is created if missing)")
            if os.path.isdir(a.output):
                check_outputs(a.force, {str(p): str(p) for p in outs}, inputs=[path])
            elif not Path(a.output).parent.is_dir():
                raise OutputError(f"the folder of -o {a.output} does not exist: {Path(a.output).parent}",
                                  hint="create it first, or name another folder")
        elif maybe_folder:  # one camera: a file after all
            check_outputs(a.force, {"-o": a.output}, inputs=[path])
        export(obj, a.format, a.output, camera=name, cameras=a.cameras, units=a.units, force=a.force, notes=notes,
               max_refit_rms=limit, where=str(path))
    except PlanecalError as exc:
        raise _export_error(exc) from None
    for n in notes:
        eprint(f"note: {n}")
    if not a.quiet:
        for p in outs:
            print(f"-> {p}")
    return 0


# ----------------------------------------------------------------------------- main
#: The module that defines each sub-command not defined here, in the order of ``planecal --help``
#: (after this module's own). Importing a module registers its commands (:func:`command`); a run
#: imports only the module of its command (:func:`build_parser`), ``planecal --help`` all of them.
COMMAND_MODULES = {
    "calibrate-rig": "planecal.cli.rig",
    "calibrate-twoplane": "planecal.cli.twoplane",
    "correct-radial": "planecal.cli.twoplane",
    "measure": "planecal.cli.twoplane",
    "target": "planecal.cli.target",
    "simulate": "planecal.cli.simulate",
    "batch": "planecal.cli.batch",
    "undistort": "planecal.cli.images",
    "rectify": "planecal.cli.images",
    "report": "planecal.cli.report",
    "show": "planecal.cli.report",
    "diff": "planecal.cli.report",
}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``planecal``; ``parser.subcommands`` maps each command name to its parser.

    Parameters
    ----------
    command
        A sub-command name: only its parser is made and only its module imported (all that a
        run of it needs; its ``--help`` and errors are the same as with every command). None,
        or a name that is no command: every command's parser (``planecal --help``, the list of
        choices of an unknown command).
    """
    from .._version import __version__

    p = argparse.ArgumentParser(
        prog="planecal", description="Geometric camera calibration from planar targets.",
        epilog="planecal COMMAND --help describes a command.",
    )
    p.add_argument("--version", action="version", version=f"planecal {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    if command in COMMAND_MODULES and command not in _COMMANDS:
        _load_extensions([COMMAND_MODULES[command]])
    if command in _COMMANDS:
        names = [command]
    else:  # every command (also when a command's module is missing: argparse then names the choices)
        _load_extensions(list(dict.fromkeys(COMMAND_MODULES.values())))
        # in the order of planecal --help, whatever order their modules were imported in
        names = [n for n in _COMMANDS if n not in COMMAND_MODULES] + [n for n in COMMAND_MODULES if n in _COMMANDS]
        names += [n for n in _COMMANDS if n not in names]
    p.subcommands = {}
    for name in names:
        setup, fn = _COMMANDS[name]
        summary = command_summary(fn)
        sp = sub.add_parser(name, help=summary.rstrip(".") or None, description=summary or None)
        setup(sp)
        sp.set_defaults(func=fn)
        p.subcommands[name] = sp
    return p


def command_summary(fn: Callable) -> str:
    """The summary of a command: the first paragraph of its function's docstring as one line (its
    physical first line cut ``diff``'s summary in ``planecal --help`` mid-sentence)."""
    return " ".join((fn.__doc__ or "").strip().split("\n\n")[0].split())


def _load_extensions(modules: list[str]) -> None:
    """Import the command modules ``modules`` (rig, two-plane, target, ...), which register their sub-commands."""
    import importlib

    for mod in modules:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def command_of(args: list[str]) -> str | None:
    """The sub-command that the command line ``args`` runs, when that is clear without the parser.

    The first argument after the top-level ``--debug`` (also abbreviated), if it names a command;
    None for anything else (``--help``, ``--version``, no command, an unknown one), which the
    parser with every command answers.
    """
    for arg in args:
        if len(arg) > 2 and "--debug".startswith(arg):
            continue
        return arg if arg in _COMMANDS or arg in COMMAND_MODULES else None
    return None


def main(argv: list[str] | None = None) -> int:
    """Run ``planecal`` with the arguments ``argv`` (default: the program's); return the exit code.

    Run as the program (``argv`` None: the console script, ``python -m planecal``), the objects
    still alive at the end are frozen (:func:`gc.freeze`): the process ends right after, and the
    interpreter's final cyclic-garbage collections over them took ~40 ms of a ``calibrate`` run.
    Every output is written and closed by then; none waits for a collection to be finalised.
    """
    if argv is not None:
        return _run(list(argv))
    try:
        code = _run(sys.argv[1:])
        sys.stdout.flush()  # (the last buffered lines: a reader that went away fails here, not at exit)
        return code
    except BrokenPipeError:  # (--version and --help print outside the commands' handler)
        if not _stdout_closed():
            raise
        _stdout_to_devnull()
        return 141
    finally:
        gc.freeze()


def _stdout_closed() -> bool:
    """True if standard output is a pipe (or socket) whose reader has gone (a write to it fails with EPIPE)."""
    import errno
    import stat

    try:
        fd = sys.stdout.fileno()
        mode = os.fstat(fd).st_mode
        if not (stat.S_ISFIFO(mode) or stat.S_ISSOCK(mode)):
            return False
        import select

        poller = select.poll()
        poller.register(fd, select.POLLERR)
        return any(ev & (select.POLLERR | select.POLLHUP) for _, ev in poller.poll(0))
    except BrokenPipeError:
        return True
    except OSError as exc:
        return exc.errno == errno.EPIPE
    except (ValueError, AttributeError):
        return False


def _stdout_to_devnull() -> None:
    try:
        fd = os.open(os.devnull, os.O_WRONLY)
        os.dup2(fd, sys.stdout.fileno())
        os.close(fd)
    except (OSError, ValueError):
        pass


def _run(args: list[str]) -> int:
    if args == ["--version"]:  # answered before the parser (and numpy, which its commands import) is built
        from .._version import __version__

        print(f"planecal {__version__}")
        return 0
    parser = build_parser(command_of(args))
    a, extra = parser.parse_known_args(args)
    if extra:  # with the usage of the command they were given to
        parser.subcommands.get(getattr(a, "command", None), parser).error(
            f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(a, "command", None):
        parser.print_help()
        return 2
    try:
        return int(a.func(a) or 0)
    except PlanecalError as exc:
        eprint(f"error: {api_to_cli(exc.message)}")
        if exc.hint:
            eprint(f"hint: {api_to_cli(exc.hint)}")
        return exc.exit_code
    except KeyboardInterrupt:
        eprint("interrupted")
        return 130
    except BrokenPipeError as exc:  # the reader of the output went away (planecal show x | head): end quietly
        if not _stdout_closed():  # (another pipe, e.g. to a worker process: a fault, reported as one)
            eprint(f"internal error: BrokenPipeError: {exc}")
            return 1
        _stdout_to_devnull()  # (else the interpreter's final flush fails again)
        return 141  # 128 + SIGPIPE, what a command killed by the signal returns
    except Exception as exc:  # a bug: say so plainly, show the traceback only on request
        eprint(f"internal error: {type(exc).__name__}: {exc}")
        if a.debug:
            traceback.print_exc()
        else:
            eprint("(run with --debug for the traceback, and please report it)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
