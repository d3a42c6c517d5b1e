"""planecal.cli.main: a run builds the parser of its own command only (issue 9, start-up cost)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from planecal.cli import main as m

from conftest import DATA

#: the command modules every run imports (the entry point and its progress bar)
BASE = {"planecal.cli", "planecal.cli.main", "planecal.cli.progress"}


def _loaded_commands(name: str | None) -> tuple[set[str], list[str]]:
    """In a fresh interpreter: the planecal.cli modules beside BASE that build_parser(name) imports, and
    the commands of the parser."""
    code = ("import sys, planecal.cli.main as m\n"
            f"p = m.build_parser({name!r})\n"
            "print(sorted(k for k in sys.modules if k.startswith('planecal.cli')))\n"
            "print(list(p.subcommands))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    return set(eval(out[0])) - BASE, eval(out[1])


@pytest.mark.parametrize("name, modules", [
    ("calibrate", set()),
    ("detect", set()),
    ("calibrate-rig", {"planecal.cli.rig"}),
    ("measure", {"planecal.cli.twoplane"}),
    ("report", {"planecal.cli.report"}),
])
def test_the_parser_of_one_command_imports_only_its_module(name, modules):
    assert _loaded_commands(name) == (modules, [name])


def test_the_parser_of_every_command_imports_every_command_module():
    modules, names = _loaded_commands(None)
    assert modules == set(m.COMMAND_MODULES.values())
    assert names == ["detect", "calibrate", "convert", "export", *m.COMMAND_MODULES]


def test_every_command_is_listed_in_its_order_whatever_was_imported_first():
    """planecal --help's order does not depend on which command modules a process imported before."""
    code = ("import planecal.cli.twoplane, planecal.cli.report, planecal.cli.main as m\n"
            "print(list(m.build_parser().subcommands))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert eval(out) == ["detect", "calibrate", "convert", "export", *m.COMMAND_MODULES]


def test_a_command_whose_module_is_missing_is_an_unknown_choice():
    """(An installation without a command module: argparse's one-line error, not a KeyError.)"""
    code = ("import sys\nsys.modules['planecal.cli.images'] = None\n"
            "from planecal.cli.main import main\nsys.exit(main(['rectify', '--help']))")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 2 and "invalid choice: 'rectify'" in p.stderr and "Traceback" not in p.stderr


def test_command_modules_names_the_module_of_every_command():
    full = m.build_parser()
    own = [n for n, (_, fn) in m._COMMANDS.items() if fn.__module__ == m.__name__]
    assert list(full.subcommands) == own + list(m.COMMAND_MODULES)
    for name, module in m.COMMAND_MODULES.items():
        assert m._COMMANDS[name][1].__module__ == module, name


def test_the_parser_of_one_command_is_that_of_the_full_parser():
    """Its --help (and so its options, usage and errors) are the same as with every command loaded."""
    full = m.build_parser()
    for name, sp in full.subcommands.items():
        one = m.build_parser(name)
        assert list(one.subcommands) == [name]
        assert one.subcommands[name].format_help() == sp.format_help(), name
        assert one.subcommands[name].prog == sp.prog == f"planecal {name}"
    assert m.build_parser("no-such-command").format_help() == full.format_help()


@pytest.mark.parametrize("args, name", [
    (["calibrate", "a.jpg", "--target", "chessboard:9x6:30mm"], "calibrate"),
    (["calibrate-rig", "--help"], "calibrate-rig"),
    (["--debug", "show", "camera.json"], "show"),
    (["--deb", "--debug", "diff"], "diff"),
    (["--help"], None),
    (["-h", "calibrate"], None),
    (["--version"], None),
    (["--", "calibrate"], None),
    (["calibrat"], None),
    (["camera.json"], None),
    ([], None),
])
def test_command_of_finds_the_command_or_leaves_it_to_the_full_parser(args, name):
    assert m.command_of(args) == name


def test_the_program_freezes_what_is_left_for_its_exit_and_a_caller_of_main_keeps_its_collector():
    """Run as the program (argv None), main ends with gc.freeze (the interpreter's final collections
    over the objects left cost ~40 ms of a calibrate run), also when argparse exits; main(argv), in
    a process that goes on, does not. Counted from the interpreter's own start (Python 3.12.1 starts
    with 375 objects frozen, 3.10, 3.11 and 3.13 with none)."""
    code = ("import gc, sys, planecal.cli.main as m\n"
            "n0 = gc.get_freeze_count()\n"
            "print(m.main(['--version']), gc.get_freeze_count() - n0)\n"
            "sys.argv = ['planecal', sys.argv[1]]\n"
            "try:\n"
            "    print(m.main(), gc.get_freeze_count() > n0)\n"
            "except SystemExit as exc:\n"
            "    print(exc.code, gc.get_freeze_count() > n0)\n")
    for arg, code_of_run in (("--version", 0), ("--help", 0), ("--no-such-option", 2)):
        p = subprocess.run([sys.executable, "-c", code, arg], capture_output=True, text=True, check=True)
        lines = p.stdout.splitlines()
        assert lines[1] == "0 0" and lines[-1] == f"{code_of_run} True", p.stdout[-300:]


def test_the_option_check_of_calibrate_imports_no_solver():
    """The options are checked before the detection with the light validators (planecal.solvers.options):
    the solver modules load while the workers detect (preload), not before."""
    code = ("import sys, planecal.cli.main as m\n"
            "p = m.build_parser('calibrate')\n"
            "for extra in ([], ['--loss-scale', '2']):\n"
            "    a = p.parse_args(['calibrate', 'x.jpg', '--target', 'chessboard:9x6:30mm', '-o', 'c.json', *extra])\n"
            "    try:\n"
            "        m._check_calibrate_options(a)\n"
            "        print('ok')\n"
            "    except m.InputError as exc:\n"
            "        print(exc.message)\n"
            "print(sorted(k for k in sys.modules if k.startswith('planecal.solvers')))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == "ok" and out[1].startswith("--loss-scale needs a robust --loss"), out
    assert eval(out[2]) == ["planecal.solvers", "planecal.solvers.options"]


def _modules_after(command: str, out, prefixes: tuple[str, ...], n_images: int) -> str:
    """Run ``planecal COMMAND`` on the first sample images in a fresh process; its exit code and the
    sorted names of the loaded modules that start with one of ``prefixes``, as its last line."""
    images = [str(p) for p in sorted((DATA / "opencv_stereo_chessboard").glob("left*.jpg"))[:n_images]]
    code = ("import sys, planecal.cli.main as m\n"
            "code = m.main(sys.argv[1:])\n"
            f"print(code, sorted(k for k in sys.modules if k.startswith({prefixes!r})))\n")
    p = subprocess.run([sys.executable, "-c", code, command, *images, "--target", "chessboard:9x6:30mm",
                        "-o", str(out), "-q"], capture_output=True, text=True, check=True)
    assert out.is_file(), p.stdout + p.stderr
    return p.stdout.splitlines()[-1]


def test_calibrate_from_images_imports_no_scipy(tmp_path):
    """The whole `planecal calibrate IMAGES` process: detection, solver, result file (scipy's import
    would cost ~0.15-0.4 s of every run; tests/targets/test_refine.py checks the detectors alone)."""
    assert _modules_after("calibrate", tmp_path / "camera.json", ("scipy",), 4) == "0 []"


def test_detect_imports_no_solver(tmp_path):
    """`planecal detect` needs no solver: the views' degeneracy test lives with the views
    (planecal.observations.view_problem); the detection imported planecal.solvers.single and its ~25
    modules at the end of every run (0.1-0.35 s of a 100-image detect on these machines)."""
    assert _modules_after("detect", tmp_path / "obs.json", ("planecal.solvers", "planecal.optim"), 3) == "0 []"


def test_preload_imports_the_modules_and_finds_the_blas_libraries():
    """The thread started while the workers detect leaves the first solve nothing to load (the BLAS
    controller of planecal._perf included)."""
    code = ("import sys, planecal._perf as perf, planecal.cli.main as m\n"
            "assert 'planecal.report.summary' not in sys.modules and perf._controller is None\n"
            "m.preload('planecal.report.summary').join()\n"
            "print('planecal.report.summary' in sys.modules, perf._controller is not None)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["True", "True"]


def test_export_to_ros_of_a_lens_without_a_pinhole_view_names_the_model_and_the_formats(tmp_path):
    from planecal import Camera
    from planecal.io.opencv import write_intrinsics_json

    from .conftest import refused

    cam = tmp_path / "ds.json"
    write_intrinsics_json(cam, Camera("ds", [300.0, 300.0, 640.0, 400.0, 0.0, -0.2, 0.6], (1280, 800)))
    err = refused("export", cam, "--format", "ros", "-o", tmp_path / "c.yaml",
                  needles=("error: ros cannot hold this ds camera: 17 % of its image sees 90 degrees or more",
                           "hint: export it with --format kalibr (ds-none)\n"))  # (the rule of every format)
    assert "kb4" not in err and "camera matrix" not in err and len(err.strip().splitlines()) == 2
    assert not (tmp_path / "c.yaml").exists()


def test_export_opencv_stereo_states_the_unit_of_t_or_refuses(tmp_path, measuring_rig):
    """The OpenCV stereo file gives T in the rig's unit and states it (docs/file_formats.md): a rig
    without a unit needs --units; --units contradicting the rig's unit, an unknown unit in the file, and
    a rig without poses are refused; nothing is written."""
    import json

    import cv2

    from .conftest import refused
    from .conftest import run as run_cli

    rig, names, _ = measuring_rig  # a synthetic rig, cameras with a skew; its board unit removed here
    d = json.loads(rig.read_text())
    d["options"].pop("units", None)
    for o in d["observations"]["cameras"].values():
        o.pop("units", None)
    rig = tmp_path / "no_unit.json"
    rig.write_text(json.dumps(d))
    out = tmp_path / "s.yml"
    args = ("export", rig, "--format", "opencv-stereo", "--max-refit-rms", "0.5")
    refused(*args, "-o", out, needles=("error: --format opencv-stereo states the unit of T, but", "does not record",
                                       "hint: pass --units mm"))
    assert not out.exists()
    code, _, err = run_cli(*args, "-o", out, "--units", "cm")
    assert code == 0, err
    fs = cv2.FileStorage(str(out), cv2.FILE_STORAGE_READ)
    assert fs.getNode("units").string() == "cm"
    fs.release()
    # the file records cm: another unit is a contradiction (T is not converted), for every rig format
    for fmt, name in (("opencv-stereo", "again.yml"), ("kalibr", "k.yaml")):
        refused("export", out, "--format", fmt, "--units", "mm", "-o", tmp_path / name,
                needles=(f"error: --units 'mm' contradicts {out}, whose translations are in cm",
                         "drop --units: the rig's own unit (cm)"))
    text = out.read_text().replace("units: cm", "units: furlong")
    (tmp_path / "furlong.yml").write_text(text)
    refused("export", tmp_path / "furlong.yml", "--format", "opencv-stereo", "-o", tmp_path / "f.yml",
            needles=("gives its translations in 'furlong', which is not one of mm, cm, m, in",))
    code, _, err = run_cli("export", out, "--format", "colmap", "-o", tmp_path / "cameras.txt")
    assert code == 0, err
    refused("export", tmp_path / "cameras.txt", "--format", "opencv-stereo", "--units", "mm", "-o", tmp_path / "c.yml",
            needles=("holds no camera poses",))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cameras.txt", "furlong.yml", "no_unit.json", "s.yml"]


# ----------------------------------------------------------------------------- -q: warnings and errors only
def test_q_prints_the_warnings_of_calibrate_and_of_detect_on_stderr(tmp_path, zhang_obs):
    """``-q`` promises "nothing but warnings and errors": the result's warnings (here: all points in a
    quarter of the declared image) and the images without the target still reach stderr; the rest
    of the summary does not (it hid the warnings too: a scripted run was told nothing)."""
    import json

    import cv2
    import numpy as np

    from conftest import run_cli as run

    d = json.loads(zhang_obs.read_text())
    d["image_size"] = [2 * d["image_size"][0], 2 * d["image_size"][1]]
    big = tmp_path / "big.json"
    big.write_text(json.dumps(d))
    code, loud, loud_err = run("calibrate", big, "-o", tmp_path / "a.json")
    assert code == 0 and "WARNING: the image points of all views lie in the top-left quarter" in loud, loud_err
    code, out, err = run("calibrate", big, "-o", tmp_path / "b.json", "-q")
    assert code == 0 and out == ""
    warned = [line for line in loud.splitlines() if line.startswith("WARNING: ")]
    assert warned and err.splitlines() == warned  # the same lines, on stderr
    images = sorted((DATA / "opencv_stereo_chessboard").glob("left0[1-3].jpg"))
    blank = tmp_path / "blank.jpg"
    cv2.imwrite(str(blank), np.full((480, 640, 3), 128, np.uint8))
    code, out, err = run("detect", *images, blank, "--target", "chessboard:9x6:30mm", "-o", tmp_path / "o.json",
                         "-q")
    assert code == 0 and out == "" and err == "warning: target not found in 1 image(s), skipped: blank.jpg\n", err


# ----------------------------------------------------------------------------- --target help
@pytest.mark.parametrize("name, dest", [("detect", "target"), ("calibrate", "target"), ("calibrate-rig", "target"),
                                        ("target", "target")])
def test_every_target_argument_names_every_kind_of_target(name, dest):
    """``detect --help`` listed chessboard, circles and acircles only, and calibrate's pointed to it;
    ChArUco, AprilGrid and target files work everywhere (parse_target)."""
    p = m.build_parser(name).subcommands[name]
    text = next(a.help for a in p._actions if a.dest == dest)
    for needle in ("chessboard", "circles", "acircles", "charuco:SXxSY:SQUARE:MARKER:DICT", "DICT_5X5_100",
                   "aprilgrid:COLSxROWS:TAGSIZE:SPACING", "Kalibr target YAML", "planecal target JSON"):
        assert needle in text, f"planecal {name} {dest}: {needle!r} missing"
    assert "see planecal detect --help" not in text


def test_detect_help_names_charuco_and_aprilgrid():
    from conftest import run_cli as run

    code, out, _ = run("detect", "--help")
    assert code == 0 and "charuco:" in out and "aprilgrid:" in out and "Kalibr" in out


# ----------------------------------------------------------------------------- the API's words
def test_one_table_of_the_command_line_s_words_for_summaries_and_refusals():
    """The advice of the warnings reached the --strict refusal in the API's words ("(e.g. distortion
    k1,k2)"): the summaries and the refusals translate with one table, each word once, flags untouched."""
    from planecal.solvers.observability import UndeterminedError

    for api, cli in m.CLI_WORDS.items():
        text = f"camera 'left': the distortion ... {api} and more"
        exc = m.cli_error(UndeterminedError(f"strict: {text}", hint=f"or {api}"))
        assert m.cli_text(text) == exc.message.removeprefix("--strict: ") and cli in exc.message, api
        assert exc.hint == f"or {cli}"
    assert m.cli_text("drop --strict, --strict: already flags") == "drop --strict, --strict: already flags"


def test_the_top_level_help_gives_each_command_s_whole_first_paragraph():
    """``planecal --help`` cut ``diff``'s summary mid-sentence ("... (best-fitting rotation removed) and"):
    it took the docstring's first physical line."""
    from conftest import run_cli as run

    code, out, _ = run("--help")
    assert code == 0
    flat = " ".join(out.split())
    m.build_parser()  # (every command registered)
    assert "diff" in m._COMMANDS and "calibrate-rig" in m._COMMANDS
    for name, (_, fn) in m._COMMANDS.items():
        first = " ".join((fn.__doc__ or "").strip().split("\n\n")[0].split()).rstrip(".")
        assert first and f"{name} {first}" in flat, f"{name}: {first!r} not whole in planecal --help"
    assert "the difference their uncertainties predict" in flat
