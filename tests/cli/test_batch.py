"""planecal.cli.batch: a manifest's errors in its own words, every entry checked before any runs."""

from __future__ import annotations

import pytest

from planecal.cli.batch import manifest_text, manifest_words

from conftest import no_traceback
from conftest import run_cli as run

CAMERA = '[[camera]]\nname = "a"\ninputs = ["a*.png"]\ntarget = "chessboard:9x6:30mm"\n'
RIG = '[[rig]]\nname = "r"\ntarget = "chessboard:9x6:30mm"\ncameras = { left = "l*.png", right = "r*.png" }\n'


def test_flags_become_manifest_keys():
    words = {
        "--loss-scale needs a robust --loss (huber or cauchy)": "loss_scale needs a robust loss (huber or cauchy)",
        "add --loss huber, or drop --loss-scale": 'add loss = "huber", or drop loss_scale',
        "add --refine-board SIGMA, or drop --board-sigma-z": "add refine_board = SIGMA, or drop board_sigma_z",
        "--init has no effect with --method tsai": 'init has no effect with method = "tsai"',
        "to keep the skew at 0 use --no-skew, to estimate it drop --fix skew":
            'to keep the skew at 0 use skew = false, to estimate it drop fix = "skew"',
        "pass --target, e.g. --target chessboard:9x6:30mm (inner":
            'pass target, e.g. target = "chessboard:9x6:30mm" (inner',
        "--every 2 has no effect": "every = 2 has no effect",
        "-j/--jobs has no effect": "jobs has no effect",
        "argument --max-iterations: must be": "max_iterations: must be",
        "lower --min-views to 3": "lower min_views to 3",
        "a---target or --targets stays": "a---target or --targets stays",
    }
    for flags, keys in words.items():
        assert manifest_words(flags, "camera") == keys
    assert manifest_words("add --intrinsics NAME=FILE or drop --refine-intrinsics", "rig") == \
        'add intrinsics = ["NAME=FILE"] or drop refine_intrinsics = true'
    # a value holding commas is one value (was distortion = "k1",k2, not TOML); auto and none are values
    assert manifest_words("--distortion k1,k2", "camera") == 'distortion = "k1,k2"'
    assert manifest_words("(e.g. --distortion k1,k2,p1,p2), or --distortion none", "rig") == \
        '(e.g. distortion = "k1,k2,p1,p2"), or distortion = "none"'
    assert manifest_words("name it, e.g. --model kb4, or use --model auto", "camera") == \
        'name it, e.g. model = "kb4", or use model = "auto"'
    # review 5 F3: a list or a name after --fix / --reference is the flag's value (was prose: 'fix cx,cy',
    # 'reference right'); a sentence's full stop is not part of a value; prose words stay prose
    assert manifest_words("pass --start cx=320,cy=240 with --fix cx,cy", "camera") == \
        'pass start = "cx=320,cy=240" with fix = "cx,cy"'
    assert manifest_words("--reference right", "rig") == 'reference = "right"'
    assert manifest_words("try --model auto or --distortion none.", "rig") == \
        'try model = "auto" or distortion = "none".'
    assert manifest_words("use --fix to hold them", "camera") == "use fix to hold them"
    assert manifest_text("drop fix_principal_point for that camera", "rig") == \
        "drop fix_principal_point = true (it holds every camera's centre of the entry)"
    # a rig's cameras are cameras = {...} in the manifest, --camera NAME=INPUT on the command line
    assert manifest_words("--camera right: no file matches 'R*.jpg'", "rig") == \
        "cameras.right: no file matches 'R*.jpg'"
    assert manifest_words("use a NAME of --camera NAME=GLOB", "rig") == 'use a NAME of cameras = { NAME = "GLOB" }'
    assert manifest_words("check the --camera input", "rig") == "check the cameras input"


@pytest.mark.parametrize("entry, message, hint", [
    (CAMERA + "loss_scale = 2\n", "[[camera]] 'a': loss_scale needs a robust loss (huber or cauchy)",
     'add loss = "huber", or drop loss_scale'),
    (CAMERA + 'method = "tsai"\ninit = "zhang"\n', "[[camera]] 'a': init has no effect with method = \"tsai\"",
     'init applies to method = "bundle"'),
    ('[[camera]]\nname = "a"\ninputs = ["a*.png"]\n', "[[camera]] 'a': images need a target",
     'target = "chessboard:9x6:30mm"'),
    (RIG + "refine_intrinsics = true\n", "[[rig]] 'r': refine_intrinsics = true refines the cameras given by "
     "intrinsics, but there are none", 'add intrinsics = ["NAME=FILE"]'),
    (RIG + 'reference = "nope"\n',
     "[[rig]] 'r': reference = \"nope\" is not a camera of the rig (cameras: left, right)",
     "name one of left, right"),
    (RIG + 'model = "fish=kb4"\n', "[[rig]] 'r': model = \"fish=...\": 'fish' is not a camera of the rig",
     "left, right"),
    (RIG + 'method = "smz"\nrefine_board = 1\n', "[[rig]] 'r': refine_board has no effect with method = \"smz\" "
     "refine = \"poses\"", 'refine_board applies to refine = "full"'),
    (RIG + 'distortion = "k9"\n', "[[rig]] 'r': unknown distortion term(s) k9", "terms by model"),
    (RIG + 'intrinsics = ["left=nope.yml"]\n', "[[rig]] 'r': intrinsics = [\"left=", "nope.yml: no such file"),
    ('[[rig]]\nname = "r"\nobservations = "r.json"\nevery = 2\n', "[[rig]] 'r': every has no effect with an "
     "observations file", "drop every"),
])
def test_a_bad_rig_or_camera_entry_stops_the_batch_before_any_entry_runs(tmp_path, entry, message, hint):
    """The [[camera]] entry before the rig would run (and fail on its images) if the rig's options were
    checked only when the rig runs; the messages name the manifest's keys, not the flags."""
    manifest = tmp_path / "m.toml"
    manifest.write_text((CAMERA if entry.startswith("[[rig]]") else "") + entry)
    out = tmp_path / "out"
    code, stdout, err = run("batch", manifest, "-o", out)
    no_traceback(err)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert lines[0] == f"error: manifest {message}" or lines[0].startswith(f"error: manifest {message}"), lines
    assert hint in err and "--" not in err, err
    assert not out.exists() and stdout == ""


def test_intrinsics_files_are_relative_to_the_manifest_and_given_once_per_camera(tmp_path):
    from planecal import Camera
    from planecal.io.opencv import write_intrinsics_json

    folder = tmp_path / "site"
    folder.mkdir()
    cam = Camera("pinhole", [500.0, 500.0, 320.0, 240.0, 0.0], (640, 480))
    for n in ("left", "right"):
        write_intrinsics_json(folder / f"{n}.json", cam)
    manifest = folder / "m.toml"
    manifest.write_text(RIG + 'method = "smz"\nintrinsics = ["left=left.json", "right=right.json"]\n'
                        'cameras_typo = 1\n')
    code, _, err = run("batch", manifest, "-o", tmp_path / "out", cwd=tmp_path)
    assert code == 2 and "unknown key 'cameras_typo'" in err  # (checked first: nothing read)
    manifest.write_text(RIG + 'method = "smz"\nintrinsics = ["left=left.json", "right=right.json"]\n'
                        'refine_intrinsics = true\n')
    # both files are read (from the manifest's folder, not the current one), then the option is refused
    code, _, err = run("batch", manifest, "-o", tmp_path / "out", cwd=tmp_path)
    assert code == 2 and "refine_intrinsics = true has no effect with method = \"smz\"" in err, err
    assert not (tmp_path / "out").exists()


def test_a_target_file_is_relative_to_the_manifest(tmp_path, monkeypatch):
    """target = "board.json" was read from the current folder: an error from anywhere but the manifest's
    folder, or silently another board of that name."""
    from planecal.cli.batch import read_manifest

    site = tmp_path / "site"
    (site / "sub").mkdir(parents=True)
    for folder, size in ((site, 30), (site / "sub", 20), (tmp_path, 25)):
        (folder / "board.json").write_text('{"format": "planecal-target", "version": 1, '
                                           f'"target": "chessboard:9x6:{size}mm"}}')
    manifest = site / "m.toml"
    manifest.write_text('[defaults]\ntarget = "board.json"\n[[camera]]\nname = "a"\ninputs = ["a*.png"]\n'
                        '[[camera]]\nname = "b"\ninputs = ["b*.png"]\ntarget = "sub/board.json"\n'
                        '[[camera]]\nname = "c"\ninputs = ["c*.png"]\ntarget = "chessboard:9x6:30mm"\n')
    monkeypatch.chdir(tmp_path)  # (its own board.json: 25 mm)
    a, b, c = read_manifest(manifest)
    assert (a.args.target, b.args.target) == (str(site / "board.json"), str(site / "sub" / "board.json"))
    assert c.args.target == "chessboard:9x6:30mm"
    manifest.write_text('[[camera]]\nname = "a"\ninputs = ["a*.png"]\ntarget = "nope.yaml"\n')
    code, _, err = run("batch", manifest, "-o", tmp_path / "out", cwd=tmp_path)
    assert code == 2 and f"target file {site / 'nope.yaml'} does not exist" in err, err


YAML = """\
defaults:
  target: chessboard:9x6:30mm
  distortion: [k1, k2]
camera:
  - name: a
    inputs: ["a*.png"]
    skew: false
    max_iterations: 50
rig:
  - name: r
    cameras: {left: "l*.png", right: "r*.png"}
    reference: left
"""
TOML = """\
[defaults]
target = "chessboard:9x6:30mm"
distortion = ["k1", "k2"]
[[camera]]
name = "a"
inputs = ["a*.png"]
skew = false
max_iterations = 50
[[rig]]
name = "r"
cameras = { left = "l*.png", right = "r*.png" }
reference = "left"
"""


@pytest.mark.parametrize("suffix", [".yaml", ".yml"])
def test_a_yaml_manifest_is_read_as_its_toml_twin(tmp_path, suffix):
    """Issue 13: a manifest in TOML or YAML; one reader of the parsed keys for both, the same checks."""
    from planecal.cli.batch import read_manifest

    (tmp_path / "m.toml").write_text(TOML)
    (tmp_path / f"m{suffix}").write_text(YAML)
    toml, yaml = read_manifest(tmp_path / "m.toml"), read_manifest(tmp_path / f"m{suffix}")
    assert [(e.kind, e.name, e.inputs, vars(e.args)) for e in yaml] == \
           [(e.kind, e.name, e.inputs, vars(e.args)) for e in toml]
    assert yaml[0].args.skew is False and yaml[0].args.max_iterations == 50
    for body, message in [
        (YAML + "    cameras_typo: 2\n", "manifest [[rig]] 'r': unknown key 'cameras_typo'"),  # (the same checks)
        (YAML.replace("  - name: a", "  - name: a\n    loss_scale: 2"), "loss_scale needs a robust loss"),
        (YAML + "camera: []\n", "not valid YAML (the key 'camera' is given twice at line 13, column 1)"),
        (YAML.replace('["a*.png"]', "[*.png]"), "not valid YAML ("),
        ("- name: a\n", "expected a mapping of defaults, camera and rig, got list"),
        ("camera:\n  name: a\n", "camera must be a list of entries"),
    ]:
        (tmp_path / f"m{suffix}").write_text(body)
        code, stdout, err = run("batch", tmp_path / f"m{suffix}", "-o", tmp_path / "out")
        no_traceback(err)
        assert code == 2 and message in err.splitlines()[0] and stdout == "", (message, err)
        assert not (tmp_path / "out").exists()


def test_a_manifest_that_is_not_toml_says_what_a_manifest_is(tmp_path):
    (tmp_path / "m.json").write_text('{"camera": [{"name": "a", "inputs": ["a.json"]}]}')
    code, _, err = run("batch", tmp_path / "m.json", "-o", tmp_path / "out")
    assert code == 2 and "not valid TOML" in err
    assert "hint: a manifest is TOML, or YAML when its name ends in .yaml or .yml" in err, err


def test_api_words_of_errors_and_warnings_become_manifest_keys(tmp_path):
    """model='auto' of a rig was turned into --model auto after the manifest's translation; the summary's
    warnings kept the API's words ('(distortion auto)', '(refine_intrinsics=True; command line
    --refine-intrinsics)') and were joined by '; ', which the warnings hold themselves."""
    from types import SimpleNamespace

    from planecal.cli.batch import _summary_rows

    for key, words in (("model", 'model = "auto" is for a single camera'),
                       ("distortion", 'distortion = "auto" is for a single camera')):
        manifest = tmp_path / "m.toml"
        manifest.write_text(RIG + f'{key} = "auto"\n')
        code, _, err = run("batch", manifest, "-o", tmp_path / "out")
        assert code == 2 and words in err and "--" not in err, err
    warns = ["the lens distortion is not determined (standard deviation 21.7 px there; k1 = 0.1): add views, or "
             "estimate fewer terms (distortion auto)", "held fixed (refine_intrinsics=True; command line "
             "--refine-intrinsics)", "or fewer (e.g. distortion k1,k2,p1,p2)"]
    rig = SimpleNamespace(kind="rig", name="r")
    outcome = {"warnings": warns, "rows": [{"name": "r"}, {"name": "r:left", "own_warnings": warns[2:]}]}
    rows = _summary_rows(rig, outcome, "done", "r.json")
    cell = rows[0]["warnings"].splitlines()
    assert cell == ["the lens distortion is not determined (standard deviation 21.7 px there; k1 = 0.1): add views, "
                    'or estimate fewer terms (distortion = "auto")', "held fixed (refine_intrinsics = true)",
                    'or fewer (e.g. distortion = "k1,k2,p1,p2")']
    assert rows[1]["warnings"] == 'or fewer (e.g. distortion = "k1,k2,p1,p2")'


def test_a_rig_camera_that_matches_no_file_is_named_by_its_manifest_key(tmp_path):
    (tmp_path / "left01.png").write_bytes(b"")
    manifest = tmp_path / "m.toml"
    manifest.write_text('[[rig]]\nname = "r"\ntarget = "chessboard:9x6:30mm"\n'
                        'cameras = { right = "RIGHT*.png", left = "left*.png" }\n')
    code, stdout, _ = run("batch", manifest, "-o", tmp_path / "out")
    assert code == 4 and f"failed: r: cameras.right: no file matches '{tmp_path / 'RIGHT*.png'}'" in stdout, stdout
