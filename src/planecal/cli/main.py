"""planecal command line: a thin layer over the public API.

    planecal detect IMAGES... --target T -o observations.json
    planecal calibrate IMAGES... --target T -o camera.json
    planecal calibrate observations.json -o camera.json
    planecal convert zhang1998 DIR -o observations.json
    planecal export camera.json --format opencv|json -o camera.yml
    planecal simulate EXPERIMENT [--trials N] [--csv FILE]

Every command exits 0 on success, 2 on bad input (with ``error:`` and ``hint:`` lines on
stderr, no traceback), 3 when an optimisation does not converge, 130 when interrupted.
Outputs are written atomically and an existing file is not overwritten without ``--force``.
"""

from __future__ import annotations

import argparse
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from .._errors import InputError, OutputExistsError, PlanecalError

__all__ = ["main", "build_parser"]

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


def check_output(path: str | None, force: bool) -> None:
    """Fail before any work if the output exists (and --force is not given)."""
    if path and Path(path).exists() and not force:
        raise OutputExistsError(f"output file {path} exists", hint="pass --force to overwrite it")
    if path and not Path(path).resolve().parent.is_dir():
        raise InputError(f"output folder {Path(path).parent} does not exist")


class ProgressBar:
    """A one-line progress bar on stderr (redrawn in place on a terminal)."""

    def __init__(self, label: str, quiet: bool = False) -> None:
        self.label = label
        self.quiet = quiet
        self.tty = sys.stderr.isatty()
        self.found = 0

    def __call__(self, i: int, n: int, name: str, found: bool) -> None:
        self.found += bool(found)
        if self.quiet:
            return
        width = 30
        done = int(width * (i + 1) / max(n, 1))
        bar = "#" * done + "." * (width - done)
        msg = f"{self.label} [{bar}] {i + 1}/{n} {name}: {'found' if found else 'not found'}"
        if self.tty:
            eprint("\r" + msg[:110].ljust(110), end="" if i + 1 < n else "\n", flush=True)
        else:
            eprint(msg)


def add_output(p: argparse.ArgumentParser, required: bool = True) -> None:
    p.add_argument("-o", "--output", required=required, help="output file (written atomically)")
    p.add_argument("--force", action="store_true", help="overwrite the output file if it exists")


def add_model_options(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("model options (the same names as the Python API)")
    g.add_argument(
        "--distortion",
        default=None,
        help="distortion terms to estimate: OpenCV names k1,k2,p1,p2,k3,k4,k5,k6,s1,s2,s3,s4, "
        "the paper's K1,K2,P1,P2, Wei & Ma's k1p, or 'none' (default: k1,k2,p1,p2,k3; k1p for --method classic)",
    )
    g.add_argument("--model", default=None, help="force a lens model (default: chosen from --distortion)")
    g.add_argument("--skew", action="store_true", help="estimate the skew (default: fixed at 0)")
    g.add_argument("--fix-aspect", action="store_true", help="keep fy/fx at its initial value")
    g.add_argument("--fix-principal-point", action="store_true", help="keep (cx, cy) at the image centre")
    g.add_argument("--fix", default="", help="comma-separated parameter names to keep at their initial values")
    g.add_argument("--init", default="principal-lines", choices=["principal-lines", "zhang"],
                   help="initialisation: the paper's principal lines (default) or Zhang's IAC closed form")
    g.add_argument("--refine-board", type=float, default=None, metavar="SIGMA",
                   help="rigorous bundle: board points are weighted unknowns with this a-priori sigma (board units)")
    g.add_argument("--board-sigma-z", type=float, default=None, help="a-priori sigma of the board flatness")
    g.add_argument("--image-sigma", type=float, default=None, help="a-priori image sigma (px) for --refine-board")
    g.add_argument("--loss", default="linear", choices=["linear", "huber", "cauchy"], help="robust loss")
    g.add_argument("--loss-scale", type=float, default=1.0, help="robust loss scale in pixels")
    g.add_argument("--max-iterations", type=int, default=None,
                   help="bundle-adjustment iteration limit (default: the method's, 200 for the bundles)")


def model_kwargs(a: argparse.Namespace) -> dict:
    return dict(
        distortion=a.distortion,
        model=a.model,
        skew=a.skew,
        fix_aspect=a.fix_aspect,
        fix_principal_point=a.fix_principal_point,
        fix=[s.strip() for s in a.fix.split(",") if s.strip()],
        init=a.init,
        refine_board=a.refine_board,
        board_sigma_z=a.board_sigma_z,
        image_sigma=a.image_sigma,
        loss=a.loss,
        loss_scale=a.loss_scale,
    ) | ({} if a.max_iterations is None else {"max_iterations": a.max_iterations})


def read_inputs(inputs: list[str], target: str | None, quiet: bool, min_views: int = 3):
    """Observations from one observations file, or from images detected with --target."""
    from ..observations import Observations

    if len(inputs) == 1 and inputs[0].lower().endswith(".json"):
        if target:
            eprint(f"note: --target is ignored for the observations file {inputs[0]}")
        return Observations.load(inputs[0])
    if not target:
        raise InputError(
            "images need a target description",
            hint="pass --target, e.g. --target chessboard:9x6:30mm (inner corners), or give an observations.json",
        )
    from ..targets import detect_images, parse_target

    t = parse_target(target)
    bar = ProgressBar("detecting", quiet)
    obs = detect_images(inputs, t, progress=bar, min_views=min_views, warn=lambda m: eprint(f"warning: {m}"))
    if obs.skipped and not quiet:
        eprint(f"target not found or unusable in {len(obs.skipped)} image(s), skipped: "
               + ", ".join(f"{n} ({obs.skipped_reasons[n]})" if obs.skipped_reasons.get(n, "").startswith("left out")
                           else n for n in obs.skipped))
    return obs


# ----------------------------------------------------------------------------- detect
def _setup_detect(p):
    p.add_argument("images", nargs="+", help="image files")
    p.add_argument("--target", required=True, help="e.g. chessboard:9x6:30mm, circles:4x11:20mm, acircles:4x11:20mm")
    add_output(p)
    p.add_argument("-q", "--quiet", action="store_true")


@command("detect", _setup_detect)
def cmd_detect(a) -> int:
    check_output(a.output, a.force)
    obs = read_inputs(a.images, a.target, a.quiet, min_views=1)
    obs.save(a.output, force=a.force)
    if not a.quiet:
        print(f"{len(obs)} view(s), {obs.n_points} points -> {a.output}")
    return 0


# ----------------------------------------------------------------------------- calibrate
def _setup_calibrate(p):
    p.add_argument("inputs", nargs="+", help="images (with --target) or one observations.json")
    p.add_argument("--target", default=None, help="target of the images, e.g. chessboard:9x6:30mm")
    p.add_argument(
        "--method",
        default="bundle",
        choices=["bundle", "tsai", "mmatrix", "classic"],
        help="bundle: the planar method (Zhang Y-J 2003, default); tsai, mmatrix, classic: the baselines of "
        "Wei & Ma 1994, which need planes at known positions (world_from_board in the observations file)",
    )
    p.add_argument("--sx", type=float, default=None, help="tsai with coplanar points: the known scale factor s_x")
    p.add_argument("--full", action="store_true", help="tsai: end with a full nonlinear optimisation")
    add_output(p)
    add_model_options(p)
    p.add_argument("-q", "--quiet", action="store_true")


def _baseline(a, obs):
    """The Wei & Ma 1994 baselines, on observations of planes at known relative positions."""
    if not obs.has_known_planes:
        missing = [v.name for v in obs.views if v.world_from_board is None]
        raise InputError(
            f"--method {a.method} needs planes at known relative positions, but views "
            f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''} have no world_from_board",
            hint="give the plane poses in the observations file (see docs/file_formats.md), or use --method bundle",
        )
    if a.method == "tsai":
        from ..solvers.tsai import tsai

        return tsai(obs, sx=a.sx, full=a.full, max_iterations=a.max_iterations or 100)
    if a.method == "mmatrix":
        from ..solvers.mmatrix import mmatrix

        return mmatrix(obs)
    from ..solvers.classic import classic

    fix = [s.strip() for s in a.fix.split(",") if s.strip()]
    return classic(obs, distortion=a.distortion, model=a.model, skew=a.skew,
                   fix=fix, max_iterations=a.max_iterations or 100)


@command("calibrate", _setup_calibrate)
def cmd_calibrate(a) -> int:
    from ..report.summary import format_calibration
    from ..solvers.single import calibrate

    check_output(a.output, a.force)
    obs = read_inputs(a.inputs, a.target, a.quiet)
    res = calibrate(obs, **model_kwargs(a)) if a.method == "bundle" else _baseline(a, obs)
    res.save(a.output, force=a.force)
    if not a.quiet:
        print(format_calibration(res))
        print(f"-> {a.output}")
    return 0


# ----------------------------------------------------------------------------- convert
def _setup_convert(p):
    p.add_argument("source_format", choices=["zhang1998"], help="format of the input")
    p.add_argument("path", help="input folder (zhang1998: Model.txt + data*.txt)")
    p.add_argument("--image-size", default="640x480", help="WIDTHxHEIGHT of the images (default %(default)s)")
    add_output(p)


@command("convert", _setup_convert)
def cmd_convert(a) -> int:
    from ..io.zhang1998 import read_zhang1998

    check_output(a.output, a.force)
    try:
        w, h = (int(x) for x in a.image_size.lower().split("x"))
    except ValueError:
        raise InputError(f"--image-size must look like 640x480, got {a.image_size!r}") from None
    obs = read_zhang1998(a.path, image_size=(w, h))
    obs.save(a.output, force=a.force)
    print(f"{len(obs)} view(s), {obs.n_points} points -> {a.output}")
    return 0


# ----------------------------------------------------------------------------- export
def _setup_export(p):
    p.add_argument("result", help="a planecal result file (camera.json, rig.json)")
    p.add_argument("--format", required=True, choices=["opencv", "json", "opencv-stereo", "kalibr"])
    add_output(p)
    p.add_argument("--cameras", default=None, help="opencv-stereo: the two camera names, e.g. left,right")


@command("export", _setup_export)
def cmd_export(a) -> int:
    from ..io.results import load
    from ..solvers.results import CalibrationResult

    check_output(a.output, a.force)
    obj = load(a.result)
    notes: list[str] = []
    if isinstance(obj, CalibrationResult):
        if a.format == "opencv":
            from ..io.opencv import write_opencv_yaml

            write_opencv_yaml(a.output, obj.camera, extra={"avg_reprojection_error": obj.rms}, force=a.force,
                              notes=notes)
        elif a.format == "json":
            from ..io.opencv import write_intrinsics_json

            write_intrinsics_json(a.output, obj.camera, std=obj.std, rms=obj.rms, force=a.force)
        else:
            raise InputError(f"--format {a.format} needs a rig result, {a.result} is a single-camera result")
    else:
        from ..io import rig_export

        rig_export.export(obj, a.format, a.output, force=a.force, cameras=a.cameras, notes=notes)
    for n in notes:
        eprint(f"note: {n}")
    print(f"-> {a.output}")
    return 0


# ----------------------------------------------------------------------------- simulate
def _setup_simulate(p):
    p.add_argument("experiment", help="e.g. zhang2003-fig1, zhang2003-fig2, zhang2003-table1")
    p.add_argument("--trials", type=int, default=None,
                   help="Monte-Carlo trials per setting (default: the experiment's, 100 for zhang2003-*)")
    p.add_argument("--csv", default=None, help="also write the table as CSV")
    p.add_argument("--seed", type=int, default=0, help="master random seed (default %(default)s)")
    p.add_argument("--force", action="store_true", help="overwrite the CSV file if it exists")


@command("simulate", _setup_simulate)
def cmd_simulate(a) -> int:
    from ..sim.experiments import get_experiment

    check_output(a.csv, a.force)
    if a.trials is not None and a.trials < 1:
        raise InputError(f"--trials must be at least 1, got {a.trials}")
    exp = get_experiment(a.experiment)
    rows = exp.run(seed=a.seed) if a.trials is None else exp.run(trials=a.trials, seed=a.seed)
    print(exp.format_table(rows))
    if a.csv:
        exp.to_csv(rows, a.csv, force=a.force)
        print(f"-> {a.csv}")
    return 0


# ----------------------------------------------------------------------------- main
def build_parser() -> argparse.ArgumentParser:
    from .._version import __version__

    p = argparse.ArgumentParser(
        prog="planecal", description="Geometric camera calibration from planar targets.",
    )
    p.add_argument("--version", action="version", version=f"planecal {__version__}")
    p.add_argument("--debug", action="store_true", help="show tracebacks of internal errors")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    _load_extensions()
    for name, (setup, fn) in _COMMANDS.items():
        sp = sub.add_parser(name, help=(fn.__doc__ or "").strip().split("\n")[0] or None)
        setup(sp)
        sp.set_defaults(func=fn)
    return p


def _load_extensions() -> None:
    """Commands of the later issues live in their own modules and register themselves."""
    import importlib

    for mod in ("planecal.cli.rig", "planecal.cli.twoplane", "planecal.cli.target"):
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    a = parser.parse_args(argv)
    if not getattr(a, "command", None):
        parser.print_help()
        return 2
    try:
        return int(a.func(a) or 0)
    except PlanecalError as exc:
        eprint(f"error: {exc.message}")
        if exc.hint:
            eprint(f"hint: {exc.hint}")
        return exc.exit_code
    except KeyboardInterrupt:
        eprint("interrupted")
        return 130
    except Exception as exc:  # a bug: say so plainly, show the traceback only on request
        eprint(f"internal error: {type(exc).__name__}: {exc}")
        if a.debug:
            traceback.print_exc()
        else:
            eprint("(run with --debug for the traceback, and please report it)")
        return 1


if __name__ == "__main__":
    sys.exit(main())
