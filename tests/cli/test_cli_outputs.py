"""Output files of every command (issue 7, item 3): checked before any work, regular files only,
symlinks written through, the right message for each kind of bad path."""

from __future__ import annotations

import json
import os
import stat

import pytest

from conftest import DATA, no_traceback
from conftest import run_cli as run

STEREO = DATA / "opencv_stereo_chessboard"
TARGET = "chessboard:9x6:30mm"


def _bad(code, out, err, *words):
    assert code == 2, (code, out, err)
    assert "internal error" not in err
    no_traceback(err)
    for w in words:
        assert w in err, err


# Every command with the arguments it needs up to its output check; the input files need not
# exist (the --camera globs of calibrate-rig must match), because every output is checked before
# any input is read.
COMMANDS = {
    "detect": ["detect", "x.png", "--target", TARGET, "-o"],
    "calibrate": ["calibrate", "obs.json", "-o"],
    "convert": ["convert", "zhang1998", "somewhere", "-o"],
    "export": ["export", "camera.json", "--format", "opencv", "-o"],
    "calibrate-rig": ["calibrate-rig", "rigobs.json", "-o"],
    "calibrate-rig --save-observations": ["calibrate-rig", "--camera", f"a={STEREO}/left0[1-3].jpg", "--camera",
                                          f"b={STEREO}/right0[1-3].jpg",
                                          "--target", TARGET, "-o", "rig.json", "--save-observations"],
    "calibrate-twoplane": ["calibrate-twoplane", "planes.json", "-o"],
    "correct-radial": ["correct-radial", "planes.json", "-o"],
    "measure": ["measure", "--camera", "a.json", "--camera", "b.json", "pts.json", "-o"],
    "simulate --csv": ["simulate", "zhang2003-fig1", "--trials", "1", "--csv"],
}


@pytest.mark.parametrize("name", list(COMMANDS))
def test_unwritable_output_is_refused_before_any_work(name, tmp_path):
    code, out, err = run(*COMMANDS[name], "/proc/planecal-out.json", cwd=tmp_path)
    _bad(code, out, err, "/proc", "cannot create")
    assert out == ""  # nothing computed, nothing printed


@pytest.mark.parametrize("name", ["calibrate", "calibrate-rig --save-observations", "measure", "simulate --csv"])
def test_a_folder_as_output_is_named_a_folder(name, tmp_path):
    (tmp_path / "somefolder").mkdir()
    for force in ([], ["--force"]):
        code, out, err = run(*COMMANDS[name], "somefolder", *force, cwd=tmp_path)
        _bad(code, out, err, "somefolder is a folder")
        assert "pass --force" not in err


@pytest.mark.parametrize("name", ["detect", "export", "correct-radial"])
def test_empty_output_path(name, tmp_path):
    code, out, err = run(*COMMANDS[name], "", cwd=tmp_path)
    _bad(code, out, err, "empty")
    assert "exists" not in err


def test_missing_output_folder(tmp_path):
    code, out, err = run(*COMMANDS["calibrate"], "nope/camera.json", cwd=tmp_path)
    _bad(code, out, err, "nope", "does not exist")


@pytest.mark.parametrize("name", ["calibrate", "simulate --csv"])
def test_devices_are_never_replaced(name, tmp_path):
    code, out, err = run(*COMMANDS[name], "/dev/full", "--force", cwd=tmp_path)
    _bad(code, out, err, "/dev/full", "device")
    assert stat.S_ISCHR(os.lstat("/dev/full").st_mode)


def test_fifo_is_refused_without_blocking(tmp_path):
    os.mkfifo(tmp_path / "pipe.json")
    code, out, err = run(*COMMANDS["calibrate"], "pipe.json", "--force", cwd=tmp_path)
    _bad(code, out, err, "FIFO")
    assert stat.S_ISFIFO(os.lstat(tmp_path / "pipe.json").st_mode)


def test_symlink_output_is_written_through(tmp_path, zhang_obs):
    (tmp_path / "results").mkdir()
    target = tmp_path / "results" / "camera.json"
    target.write_text("{}")
    link = tmp_path / "camera.json"
    link.symlink_to(target)
    code, _, err = run("calibrate", zhang_obs, "-o", link, "--distortion", "k1,k2")
    _bad(code, "", err, "exists", "--force")
    code, _, err = run("calibrate", zhang_obs, "-o", link, "--distortion", "k1,k2", "--force")
    assert code == 0, err
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert json.loads(target.read_text())["format"] == "planecal-camera"
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["camera.json"]


def test_two_outputs_on_the_same_path_write_nothing(tmp_path):
    same = tmp_path / "same.json"
    code, out, err = run("calibrate-rig", "--camera", f"left={STEREO}/left0[1-3].jpg", "--camera",
                         f"right={STEREO}/right0[1-3].jpg", "--target", TARGET, "--save-observations", same,
                         "-o", same)
    _bad(code, out, err, "--save-observations", "-o", "same file")
    assert "detecting" not in err  # refused before the detection
    assert not same.exists()
    # the same through a symlink
    link = tmp_path / "link.json"
    link.symlink_to(same)
    code, out, err = run(*COMMANDS["calibrate-rig --save-observations"][:-3], "--save-observations", link, "-o",
                         same, cwd=tmp_path)
    _bad(code, out, err, "same file")
    assert not same.exists()


def test_output_that_is_an_input_is_refused(tmp_path, zhang_obs):
    before = zhang_obs.read_text()
    code, out, err = run("calibrate", zhang_obs, "-o", zhang_obs, "--force")
    _bad(code, out, err, "also an input")
    link = tmp_path / "obs_link.json"
    link.symlink_to(zhang_obs)
    code, out, err = run("calibrate", zhang_obs, "-o", link, "--force")
    _bad(code, out, err, "also an input")
    code, out, err = run("export", zhang_obs, "--format", "json", "-o", zhang_obs, "--force")
    _bad(code, out, err, "also an input")
    assert zhang_obs.read_text() == before


def test_existing_output_without_force_is_refused_before_detection(tmp_path):
    (tmp_path / "obs.json").write_text("keep")
    code, out, err = run("detect", *sorted(STEREO.glob("left0*.jpg"))[:3], "--target", TARGET, "-o",
                         tmp_path / "obs.json")
    _bad(code, out, err, "exists", "--force")
    assert "detecting" not in err
    assert (tmp_path / "obs.json").read_text() == "keep"


def _copy_images(folder, names=("left01.jpg", "left02.jpg", "left03.jpg")):
    import shutil

    folder.mkdir()
    for n in names:
        shutil.copy(STEREO / n, folder / n)
    return {n: (folder / n).read_bytes() for n in names}


@pytest.mark.parametrize("command", ["detect", "calibrate"])
@pytest.mark.parametrize("form", ["folder", "glob"])
def test_an_image_inside_a_folder_or_glob_input_is_not_overwritten(command, form, tmp_path):
    """The output is compared with the files a folder or a glob expands to, not with the argument
    (``detect imgs -o imgs/left01.jpg --force`` replaced the image with JSON)."""
    before = _copy_images(tmp_path / "imgs")
    given = "imgs" if form == "folder" else "imgs/left0*.jpg"
    code, out, err = run(command, given, "--target", TARGET, "-o", "imgs/left02.jpg", "--force", cwd=tmp_path)
    _bad(code, out, err, "output -o imgs/left02.jpg is also an input file of this command")
    assert "detecting" not in err  # refused before any work
    assert {n: (tmp_path / "imgs" / n).read_bytes() for n in before} == before


def test_a_target_file_is_an_input(tmp_path):
    (tmp_path / "t.json").write_text(json.dumps({"format": "planecal-target", "version": 1,
                                                 "target": "chessboard:9x6:30mm"}))
    _copy_images(tmp_path / "imgs")
    code, out, err = run("detect", "imgs", "--target", "t.json", "-o", "t.json", "--force", cwd=tmp_path)
    _bad(code, out, err, "also an input file")
    assert "planecal-target" in (tmp_path / "t.json").read_text()
    code, out, err = run("calibrate-rig", "--camera", f"a={STEREO}/left0[1-3].jpg", "--camera",
                         f"b={STEREO}/right0[1-3].jpg", "--target", "t.json", "-o", "rig.json",
                         "--save-observations", "t.json", "--force", cwd=tmp_path)
    _bad(code, out, err, "--save-observations t.json is also an input file")


def test_calibrate_rig_save_observations_into_a_camera_folder(tmp_path):
    before = _copy_images(tmp_path / "L")
    code, out, err = run("calibrate-rig", "--camera", "a=L", "--camera", f"b={STEREO}/right0[1-3].jpg",
                         "--target", TARGET, "-o", "rig.json", "--save-observations", "L/left03.jpg", "--force",
                         cwd=tmp_path)
    _bad(code, out, err, "--save-observations L/left03.jpg is also an input file")
    assert (tmp_path / "L" / "left03.jpg").read_bytes() == before["left03.jpg"]


def test_batch_never_writes_a_result_over_an_input_of_an_entry(tmp_path, zhang_obs):
    """An entry named like its input file, with -o the manifest's folder: its NAME.json was the
    observations file, replaced by the result even without --force."""
    import shutil

    shutil.copy(zhang_obs, tmp_path / "obs.json")
    before = (tmp_path / "obs.json").read_bytes()
    (tmp_path / "m.toml").write_text('[[camera]]\nname = "obs"\ninputs = ["obs.json"]\n')
    for force in ([], ["--force"]):
        code, out, err = run("batch", "m.toml", "-o", ".", "-q", *force, cwd=tmp_path)
        _bad(code, out, err, "output of [[camera]] 'obs'", "is also an input file")
        assert (tmp_path / "obs.json").read_bytes() == before
        assert not (tmp_path / "summary.csv").exists()
