"""``planecal batch``: cameras and rigs of a manifest, each its own task, on 2 Dask workers or in-process."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from planecal import load
from planecal.models.camera import Camera
from planecal.sim.rig_scene import synthesize as rig_synthesize
from planecal.sim.rig_scene import ueshiba_scene
from planecal.sim.scene import planar_grid, random_views, synthesize

from conftest import confirm_equal, no_traceback
from conftest import run_cli as run


def _cameras(folder, n=10, corrupt=3):
    """``n`` synthetic cameras (observations files, 0.2 px noise); camera ``corrupt`` gets a truncated file."""
    rng = np.random.default_rng(1313)
    board = planar_grid(9, 6, 30.0)
    truth = {}
    for k in range(n):
        name = f"cam{k:02d}"
        f = rng.uniform(600.0, 900.0)
        cam = Camera("opencv5", [f, f * 1.01, 320 + rng.uniform(-10, 10), 240 + rng.uniform(-10, 10), 0.0,
                                 -0.1, 0.02, 0.0, 0.0, 0.0], (640, 480))
        poses = random_views(rng, 8, cam, board, distance=(700.0, 1000.0), tilt_deg=(15.0, 40.0), min_visible=1.0)
        obs = synthesize(cam, poses, board, 0.2, rng)
        path = folder / f"{name}.json"
        obs.save(path)
        if k == corrupt:
            path.write_text(path.read_text()[:300])
        truth[name] = cam
    return truth


def _manifest(folder, names, extra=""):
    lines = ['[defaults]', 'distortion = "k1,k2"', ""]
    for n in names:
        lines += ["[[camera]]", f'name = "{n}"', f'inputs = ["{n}.json"]', ""]
    p = folder / "fleet.toml"
    p.write_text("\n".join(lines) + extra)
    return p


def _summary(out):
    with open(out / "summary.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_ten_cameras_on_two_workers_one_corrupt_then_resume(tmp_path):
    truth = _cameras(tmp_path)
    manifest = _manifest(tmp_path, sorted(truth))
    out = tmp_path / "results"
    code, stdout, err = run("batch", manifest, "-o", out, "--workers", "2")
    no_traceback(err)
    assert code == 4, err  # some entries failed: the others are written
    assert "9 done, 1 failed, 0 skipped" in stdout and "dashboard" in err
    assert sum("entries" in line for line in err.splitlines()) == 1 and "batch: 10 entries done in " in err, err
    rows = _summary(out)
    assert [r["name"] for r in rows] == sorted(truth)
    status = {r["name"]: r["status"] for r in rows}
    assert status.pop("cam03") == "failed" and set(status.values()) == {"done"}
    bad = next(r for r in rows if r["name"] == "cam03")
    assert "cam03.json" in bad["message"] and bad["output"] == "" and not (out / "cam03.json").exists()
    for r in rows:
        if r["status"] != "done":
            continue
        res = load(out / r["output"])
        cam = truth[r["name"]]
        confirm_equal(float(r["fx"]), res.camera.params[0], rtol=1e-5, what="summary fx is the result's")
        confirm_equal(res.camera.params[:4], cam.params[:4], atol=8 * max(res.std["fx"], res.std["cx"]),
                      what=f"{r['name']} intrinsics within their sigma")
        assert float(r["sigma_fx"]) == pytest.approx(res.std["fx"], rel=1e-5) and float(r["rms_px"]) < 0.4
        assert float(r["time_s"]) > 0 and r["views"] == "8"
    first = {p.name: p.read_bytes() for p in out.glob("cam*.json")}
    # a re-run skips what exists (the corrupt one is tried again); --force redoes it, in-process, same bytes
    code, stdout, _ = run("batch", manifest, "-o", out)
    assert code == 4 and "0 done, 1 failed, 9 skipped" in stdout
    assert [r["status"] for r in _summary(out)].count("skipped") == 9
    assert {p.name: p.read_bytes() for p in out.glob("cam*.json")} == first
    code, stdout, _ = run("batch", manifest, "-o", out, "--force", "-q")
    assert code == 4 and stdout == ""
    assert {p.name: p.read_bytes() for p in out.glob("cam*.json")} == first, "in-process = on Dask"


def test_a_rig_and_a_camera_in_process(tmp_path):
    truth = _cameras(tmp_path, n=1, corrupt=-1)
    scene = ueshiba_scene()
    rig_synthesize(scene, 0.1, np.random.default_rng(3)).save(tmp_path / "rig.json")
    extra = '\n[[rig]]\nname = "trinocular"\nobservations = "rig.json"\ndistortion = "none"\n'
    manifest = _manifest(tmp_path, sorted(truth), extra)
    out = tmp_path / "r"
    code, stdout, err = run("batch", manifest, "-o", out)
    assert code == 0, err
    rows = _summary(out)
    assert [(r["name"], r["kind"], r["status"]) for r in rows] == [
        ("cam00", "camera", "done"), ("trinocular", "rig", "done"), ("trinocular:cam1", "rig camera", "done"),
        ("trinocular:cam2", "rig camera", "done"), ("trinocular:cam3", "rig camera", "done")]
    rig = load(out / "trinocular.json")
    confirm_equal(rig.cameras["cam1"].camera.params[1], 900.0, atol=10.0, what="the rig's focal length k")
    assert float(rows[1]["rms_px"]) == pytest.approx(rig.rms, rel=1e-5)
    assert float(rows[1]["sigma0_px"]) == pytest.approx(rig.sigma0, rel=1e-5)
    for r in rows[2:]:  # each camera's row: its own RMS (not the rig's); sigma0 is the rig's, on the rig row only
        cam = r["name"].split(":")[1]
        assert float(r["rms_px"]) == pytest.approx(rig.cameras[cam].rms, rel=1e-5) and r["sigma0_px"] == ""
        assert r["views"] == str(len(rig.cameras[cam].view_names))
    assert len({r["rms_px"] for r in rows[1:]}) == 4
    code, stdout, _ = run("batch", manifest, "-o", out)
    again = _summary(out)
    assert code == 0 and "0 done, 0 failed, 2 skipped" in stdout
    assert [r["status"] for r in again] == ["skipped"] * 5 and again[2]["fx"] == rows[2]["fx"]
    assert [r["rms_px"] for r in again] == [r["rms_px"] for r in rows] and again[2]["views"] == rows[2]["views"]


def test_a_scheduler_nobody_listens_at_writes_nothing(tmp_path):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    manifest = _manifest(tmp_path, ["a"])
    code, _, err = run("batch", manifest, "-o", tmp_path / "out", "--scheduler", f"tcp://127.0.0.1:{port}")
    no_traceback(err)
    assert code == 2 and err.startswith("error: no Dask scheduler answers at") and not (tmp_path / "out").exists()


@pytest.mark.parametrize("body,message", [
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\ndistorsion = "k1"\n', "[[camera]] 'a': unknown key 'distorsion'"),
    ('[[camera]]\nname = "a"\n', "[[camera]] 'a': no inputs"),
    ('[[camera]]\nname = "a"\ninputs = []\n', "[[camera]] 'a': no inputs"),
    ('[[rig]]\nname = "r"\ntarget = "chessboard:9x6:30mm"\n', "[[rig]] 'r': no inputs"),
    ('[[cameras]]\nname = "a"\ninputs = ["a.json"]\n', "unknown key 'cameras'"),
    ('[[camera]]\nname = "a b"\ninputs = ["a.json"]\n', "needs a name"),
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\n[[camera]]\nname = "a"\ninputs = ["b.json"]\n', "used twice"),
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\nloss = "l2"\n', "invalid choice: 'l2'"),
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\nskew = "yes"\n', "skew must be true or false"),
    ('[defaults]\nmodle = "opencv5"\n[[camera]]\nname = "a"\ninputs = ["a.json"]\n', "unknown key 'modle'"),
    ('[[camera]]\nname = "summary"\ninputs = ["a.json"]\n', "the name 'summary' is taken by the batch's summary.csv"),
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\ndistortion = "k9"\n', "unknown distortion term(s) k9"),
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\nskew = true\nfix = "skew"\n',
     'fix = "skew" conflicts with skew = true'),
    ('[[camera]]\nname = "a"\ninputs = ["a.json"]\nevery = 5\n', "every has no effect with an observations file"),
    ('[defaults]\ntarget = "chessboard:1x1:30mm"\n[[camera]]\nname = "a"\ninputs = ["x.jpg"]\n',
     "needs at least 3 inner corners"),
    ('[[camera]\nname = "a"\n', "not valid TOML"),
    ('', "no [[camera]] or [[rig]] entry"),
])
def test_bad_manifests_exit_2_and_write_nothing(tmp_path, body, message):
    manifest = tmp_path / "m.toml"
    manifest.write_text(body)
    out = tmp_path / "out"
    code, stdout, err = run("batch", manifest, "-o", out)
    no_traceback(err)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert lines[0].startswith("error: manifest ") and message in lines[0], lines[0]
    assert lines[0].count("manifest ") == 1, lines[0]  # the entry is named once
    assert all(s.startswith(("error: ", "hint: ")) for s in lines)
    assert not out.exists() and stdout == ""


def test_missing_manifest_and_output_is_a_file(tmp_path):
    code, _, err = run("batch", tmp_path / "none.toml", "-o", tmp_path / "o")
    assert code == 2 and "no such file" in err and not (tmp_path / "o").exists()
    (tmp_path / "f").write_text("x")
    m = _manifest(tmp_path, ["a"])
    code, _, err = run("batch", m, "-o", tmp_path / "f")
    assert code == 2 and "not a folder" in err


def test_input_options_of_the_defaults_do_not_stop_an_observations_entry(tmp_path):
    from planecal.io.zhang1998 import read_zhang1998

    from conftest import DATA

    obs = tmp_path / "z.json"
    read_zhang1998(DATA / "zhang1998").save(obs)
    manifest = tmp_path / "m.toml"
    manifest.write_text(f'[defaults]\njobs = 1\nmin_views = 4\ntarget = "chessboard:9x6:20mm"\n'
                        f'[[camera]]\nname = "z"\ninputs = ["{obs}"]\n')
    code, _, err = run("batch", manifest, "-o", tmp_path / "out", "-q")
    assert code == 0, err
    assert (tmp_path / "out" / "z.json").is_file()


def _opencv5_views(path, *, outlier: bool):
    """12 random views of an opencv5 camera, 0.3 px noise (the views do not determine k1..k3 to --strict's
    standard); with ``outlier`` view 3, point 10 is 15 px off in u."""
    rng = np.random.default_rng(3)
    cam = Camera("opencv5", [800.0, 810.0, 330.0, 235.0, 0.0, -0.2, 0.05, 0.001, -0.0015, 0.01], (640, 480))
    board = planar_grid(9, 6, 30.0)
    obs = synthesize(cam, random_views(rng, 12, cam, board, distance=(500.0, 800.0)), board, 0.3, rng)
    if outlier:
        obs.views[3].image_points[10, 0] += 15.0
    obs.save(path)
    return path


def test_camera_entries_mean_what_the_command_means(tmp_path):
    """strict, reject_outliers and start of a [[camera]] entry act as planecal calibrate's flags (they were
    accepted and ignored): the strict entry fails with the command's refusal, reject_outliers removes the
    point the command removes, start + fix keeps fx; every result equals the command's."""
    _opencv5_views(tmp_path / "obs.json", outlier=False)
    _opencv5_views(tmp_path / "obs_out.json", outlier=True)
    entries = {"strict": ("obs.json", "strict = true", ["--strict"]),
               "rej": ("obs_out.json", "reject_outliers = 4", ["--reject-outliers", "4"]),
               "st": ("obs.json", 'start = "fx=500"\nfix = "fx"', ["--start", "fx=500", "--fix", "fx"])}
    text = "".join(f'[[camera]]\nname = "{n}"\ninputs = ["{f}"]\n{o}\n\n' for n, (f, o, _) in entries.items())
    (tmp_path / "m.toml").write_text(text)
    code, stdout, err = run("batch", tmp_path / "m.toml", "-o", tmp_path / "out")
    no_traceback(err)
    assert code == 4, err  # the strict entry failed
    rows = {r["name"]: r for r in _summary(tmp_path / "out")}
    for name, (file, _, flags) in entries.items():
        c_code, _, c_err = run("calibrate", tmp_path / file, *flags, "-o", tmp_path / f"{name}_cli.json", "-q")
        if name == "strict":
            assert c_code == 3 and "--strict: the views do not determine" in c_err, c_err
            assert rows[name]["status"] == "failed" and not (tmp_path / "out" / "strict.json").exists()
            assert rows[name]["message"].startswith("strict = true: the views do not determine"), rows[name]
            continue
        assert c_code == 0, c_err
        mine, cli = load(tmp_path / "out" / f"{name}.json"), load(tmp_path / f"{name}_cli.json")
        confirm_equal(mine.camera.params, cli.camera.params, atol=1e-9, rtol=1e-9, what=f"{name} vs the command")
        assert mine.removed_points == cli.removed_points
    rej = load(tmp_path / "out" / "rej.json")
    assert [(v, i) for v, i, *_ in rej.removed_points] == [(rej.view_names[3], 10)]
    assert "1 point(s) removed as outliers" in rows["rej"]["warnings"]
    assert load(tmp_path / "out" / "st.json").camera.params[0] == 500.0


def test_rig_entries_take_reject_outliers_and_strict(tmp_path):
    """A [[rig]] entry's reject_outliers and strict are calibrate-rig's --reject-outliers and --strict."""
    obs = rig_synthesize(ueshiba_scene(), 0.1, np.random.default_rng(3))
    name = list(obs.cameras)[1]
    cam = obs.cameras[name]
    cam.views[1].image_points[5, 1] += 20.0
    obs.save(tmp_path / "rig.json")
    (tmp_path / "m.toml").write_text('[[rig]]\nname = "r"\nobservations = "rig.json"\ndistortion = "none"\n'
                                     'reject_outliers = 4\nstrict = true\n')
    code, _, err = run("batch", tmp_path / "m.toml", "-o", tmp_path / "out")
    assert code == 0, err
    c_code, _, c_err = run("calibrate-rig", tmp_path / "rig.json", "--distortion", "none", "--reject-outliers", "4",
                           "--strict", "-o", tmp_path / "cli.json", "-q")
    assert c_code == 0, c_err
    mine, cli = load(tmp_path / "out" / "r.json"), load(tmp_path / "cli.json")
    assert mine.removed_points == cli.removed_points
    # the removed point is noted on the rig's row and on its camera's, not on the other cameras' rows
    rows = {r["name"]: r["warnings"] for r in _summary(tmp_path / "out")}
    assert "1 point(s) removed as outliers" in rows["r"] and "1 point(s) removed as outliers" in rows[f"r:{name}"]
    assert not any("removed as outliers" in w for n, w in rows.items() if n not in ("r", f"r:{name}"))
    for n, w in rows.items():  # a camera row carries only its own camera's warnings
        if n != "r":
            assert all(part.startswith(f"camera {n[2:]!r}: ") or "point(s)" in part for part in w.splitlines())
    assert [(c, v, i) for c, v, i, *_ in mine.removed_points] == [(name, cam.views[1].name, 5)]
    assert mine.options["strict"] is True and mine.options["reject_outliers"]["k"] == 4


def test_a_rig_cameras_row_gets_every_warning_that_names_it():
    """The reviewer's case: the frame-pairing and wrong-minimum warnings name the camera inside the text
    ('the views of camera 'cam4' ...'), not as a 'camera 'cam4': ' prefix, and were left off its row."""
    from types import SimpleNamespace

    from planecal.cli.batch import _result_notes

    res = SimpleNamespace(warnings=["camera 'cam4': the lens distortion is not determined",
                                    "the views of camera 'cam4' (RMS 0.9 px in the rig, 0.27 px alone) fit alone far "
                                    "better than in the rig",
                                    "camera 'cam1': the standard deviations are unreliable here",
                                    "frame 'f3' alone links the cameras [cam0] and [cam1, cam4]"],
                          removed_points=[("cam4", "f1", 3, 9.0, 1)], outliers=[])
    notes = _result_notes(res, "cam4")
    assert notes[:2] == res.warnings[:2] and len(notes) == 3 and "1 point(s) removed" in notes[2]
    assert _result_notes(res, "cam1") == [res.warnings[2]]
    assert _result_notes(res) == res.warnings + ["1 point(s) removed as outliers (listed in the result)"]


def test_a_file_in_dir_that_is_not_the_entry_s_result_is_replaced_only_with_force(tmp_path):
    """An observations file, any other JSON, a rig's result under a camera entry's name were replaced
    without --force and without a word (lost data); calibrate -o refuses, and so does the batch now."""
    _cameras(tmp_path, n=2, corrupt=-1)
    manifest = tmp_path / "m.toml"
    manifest.write_text('[defaults]\ndistortion = "k1,k2"\n[[camera]]\nname = "cam01"\ninputs = ["cam00.json"]\n')
    original = (tmp_path / "cam01.json").read_bytes()  # observations, in the output folder under the entry's name
    code, stdout, err = run("batch", manifest, "-o", tmp_path)
    no_traceback(err)
    assert code == 2 and stdout == "" and (tmp_path / "cam01.json").read_bytes() == original
    assert err.startswith(f"error: output {tmp_path / 'cam01.json'} exists and is not a result of [[camera]] "
                          "'cam01' (it holds observations)\nhint: pass --force to replace it"), err
    assert not (tmp_path / "summary.csv").exists()
    (tmp_path / "cam01.json").write_text('{"my": "notes"}')
    code, _, err = run("batch", manifest, "-o", tmp_path)
    assert code == 2 and "(it cannot be read: unknown format None)" in err
    assert (tmp_path / "cam01.json").read_text() == '{"my": "notes"}'
    (tmp_path / "cam01.json").write_text(original.decode())
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.csv").write_text("my,own,table\n1,2,3\n")  # a summary.csv that is not a batch's
    code, _, err = run("batch", manifest, "-o", out)
    assert code == 2 and "summary.csv exists and is not a batch's summary" in err
    assert (out / "summary.csv").read_text() == "my,own,table\n1,2,3\n" and not (out / "cam01.json").exists()
    code, _, err = run("batch", manifest, "-o", out, "--force", "-q")
    assert code == 0 and _summary(out)[0]["status"] == "done"
    rig = tmp_path / "rig.toml"  # a camera's result where a rig entry of that name writes its own
    rig.write_text('[[rig]]\nname = "cam01"\nobservations = "rig.json"\n')
    code, _, err = run("batch", rig, "-o", out)
    assert code == 2 and "is not a result of [[rig]] 'cam01' (it holds a single camera's calibration result)" in err
    code, stdout, _ = run("batch", manifest, "-o", out)  # the batch's own result and summary: skipped, replaced
    assert code == 0 and "0 done, 0 failed, 1 skipped" in stdout


def test_an_entrys_own_result_that_does_not_load_is_redone_not_a_stop(tmp_path):
    """Review 5 #1: an entry's earlier NAME.json of another planecal version (or damaged after the format
    field) stopped the whole batch as 'not a result of [[camera]] ...', and only --force (every entry again)
    went on. It is that entry's to redo, as a missing result is; the other entries are skipped as usual."""
    import json

    _cameras(tmp_path, n=2, corrupt=-1)
    manifest = _manifest(tmp_path, ["cam00", "cam01"])
    out = tmp_path / "out"
    assert run("batch", manifest, "-o", out, "-q")[0] == 0
    d = json.loads((out / "cam01.json").read_text())
    d["version"] = 99
    (out / "cam01.json").write_text(json.dumps(d))
    code, stdout, err = run("batch", manifest, "-o", out)
    no_traceback(err)
    assert code == 0 and "1 done, 0 failed, 1 skipped" in stdout, (stdout, err)
    assert json.loads((out / "cam01.json").read_text())["version"] != 99


def test_an_entry_that_fails_keeps_no_result_a_later_run_would_skip(tmp_path):
    """A --force run whose entry failed left the old NAME.json: the next run skipped the entry (exit 0, the
    old numbers, the failure gone). The old result is renamed NAME.json.old; the next run tries it again."""
    _cameras(tmp_path, n=2, corrupt=-1)
    manifest = _manifest(tmp_path, ["cam00", "cam01"])
    out = tmp_path / "out"
    assert run("batch", manifest, "-o", out, "-q")[0] == 0
    old = (out / "cam01.json").read_bytes()
    good = (tmp_path / "cam01.json").read_text()
    (tmp_path / "cam01.json").write_text(good[:300])  # its input is now corrupt
    code, stdout, _ = run("batch", manifest, "-o", out, "--force")
    assert code == 4 and "1 done, 1 failed, 0 skipped" in stdout
    assert "(the earlier cam01.json was renamed cam01.json.old)" in stdout
    assert not (out / "cam01.json").exists() and (out / "cam01.json.old").read_bytes() == old
    rows = _summary(out)
    assert [(r["name"], r["status"], r["output"]) for r in rows] == [("cam00", "done", "cam00.json"),
                                                                      ("cam01", "failed", "")]
    code, stdout, _ = run("batch", manifest, "-o", out)  # tried again, fails again: not skipped
    assert code == 4 and "0 done, 1 failed, 1 skipped" in stdout
    (tmp_path / "cam01.json").write_text(good)
    code, stdout, _ = run("batch", manifest, "-o", out)
    assert code == 0 and "1 done, 0 failed, 1 skipped" in stdout and (out / "cam01.json").read_bytes() == old


def test_an_interrupted_batch_leaves_a_summary_of_what_is_in_dir_and_resumes(tmp_path, monkeypatch, capsys):
    """The summary was written only after the last entry: Ctrl-C left the previous run's (its 'done' rows
    with the old numbers beside the new files), or none. An interrupted --force run could not be resumed:
    the plain re-run skipped the old results the run had not redone yet."""
    import planecal.cli.batch as batch
    from planecal.cli.main import main

    _cameras(tmp_path, n=4, corrupt=-1)
    manifest = _manifest(tmp_path, ["cam00", "cam01", "cam02", "cam03"])
    out = tmp_path / "out"
    assert main(["batch", str(manifest), "-o", str(out), "-q"]) == 0
    first = {p.name: p.read_bytes() for p in out.glob("*.json")}
    manifest.write_text(manifest.read_text().replace('"k1,k2"', '"k1"'))
    run_entry, calls = batch.run_entry, []

    def ctrl_c_at_the_third(entry):
        calls.append(entry.name)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return run_entry(entry)

    monkeypatch.setattr(batch, "run_entry", ctrl_c_at_the_third)
    assert main(["batch", str(manifest), "-o", str(out), "--force", "-q"]) == 130
    assert capsys.readouterr().err.strip().endswith("interrupted")
    rows = _summary(out)
    assert [(r["name"], r["status"], r["output"]) for r in rows] == [
        ("cam00", "done", "cam00.json"), ("cam01", "done", "cam01.json"), ("cam02", "interrupted", ""),
        ("cam03", "interrupted", "")]
    assert rows[2]["message"] == ("the batch stopped before this entry finished (the earlier cam02.json was "
                                  "renamed cam02.json.old)")
    for r in rows[:2]:  # the summary's rows are the new files'
        res = load(out / r["output"])
        assert res.camera.param_names[5] == "k1" and res.camera.params[6] == 0.0  # (k2 not estimated: "k1")
        assert float(r["rms_px"]) == pytest.approx(res.rms, rel=1e-5)
    assert sorted(p.name for p in out.iterdir()) == ["cam00.json", "cam01.json", "cam02.json.old", "cam03.json.old",
                                                     "summary.csv"]
    assert (out / "cam03.json.old").read_bytes() == first["cam03.json"]
    monkeypatch.setattr(batch, "run_entry", run_entry)
    assert main(["batch", str(manifest), "-o", str(out)]) == 0  # resumed: the entries not redone are done now
    assert "2 done, 0 failed, 2 skipped" in capsys.readouterr().out
    assert [r["status"] for r in _summary(out)] == ["skipped", "skipped", "done", "done"]
    assert all(load(out / f"cam0{k}.json").camera.params[6] == 0.0 for k in range(4))
    # a first run interrupted: a summary of what it wrote (there was none)
    fresh = tmp_path / "fresh"
    calls.clear()
    monkeypatch.setattr(batch, "run_entry", ctrl_c_at_the_third)
    assert main(["batch", str(manifest), "-o", str(fresh), "-q"]) == 130
    assert [r["status"] for r in _summary(fresh)] == ["done", "done", "interrupted", "interrupted"]
