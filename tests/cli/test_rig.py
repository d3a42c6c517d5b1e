"""planecal.cli.rig: a board found in every image but usable in none, through the real command."""

from __future__ import annotations

import cv2
import numpy as np

from .conftest import refused

TARGET = "aprilgrid:3x3:30mm:0.3"


def _one_tag_images(folder, names):
    """Images of an AprilGrid with all but one tag blanked out: the board is found (4 corners), but a
    view needs 6 points, so every view is left out."""
    from planecal import Camera
    from planecal.sim.render import front_view, render, truth
    from planecal.targets import parse_target

    t = parse_target(TARGET)
    cam = Camera("pinhole", [600.0, 600.0, 320.0, 240.0, 0.0], (640, 480))
    pose = front_view(t, t.object_points().mean(0), 300.0, 0.0, 0.0)
    img = render(t, cam, pose)
    corners = truth(t, cam, pose)[[0, 1, 6, 7]]  # the four corners of tag 0
    (x0, y0), (x1, y1) = np.floor(corners.min(0) - 6).astype(int), np.ceil(corners.max(0) + 6).astype(int)
    one = np.full_like(img, 220)
    one[y0:y1, x0:x1] = img[y0:y1, x0:x1]
    for n in names:
        cv2.imwrite(str(folder / n), one)


def test_a_board_found_but_usable_in_no_view_is_one_error_naming_the_camera(tmp_path):
    _one_tag_images(tmp_path, ["left01.png", "left02.png", "right01.png", "right02.png"])
    out = tmp_path / "rig.json"
    err = refused("calibrate-rig", "--camera", f"left={tmp_path}/left*.png", "--camera",
                  f"right={tmp_path}/right*.png", "--target", TARGET, "-o", out, "-q",
                  "--save-observations", tmp_path / "obs.json")
    lines = err.strip().splitlines()
    assert lines[0] == (f"error: camera left: target {TARGET} found in 2 of 2 image(s) but usable in 0, at least 1 "
                        "needed; left out:"), lines
    assert lines[1:3] == ["  left01.png: 4 points, at least 6 needed", "  left02.png: 4 points, at least 6 needed"]
    assert lines[3] == ("hint: add images that show more of the board (at least 6 points, not all on one line, "
                        "in a view)")
    assert len(lines) == 4 and not out.exists() and not (tmp_path / "obs.json").exists()


def test_q_prints_the_rig_s_warnings_on_stderr(tmp_path):
    """``calibrate-rig -q`` printed nothing, also not the result's warnings (which ``-q`` promises)."""
    from planecal.sim.rig_scene import synthesize, ueshiba_scene

    from conftest import run_cli as run

    obs = synthesize(ueshiba_scene(n_cameras=2), 0.1, np.random.default_rng(3))
    cam = list(obs.cameras.values())[1]
    cam.image_size = (2 * cam.image_size[0], 2 * cam.image_size[1])  # the points in its top-left quarter
    obs.save(tmp_path / "rig_obs.json")
    code, out, err = run("calibrate-rig", tmp_path / "rig_obs.json", "--distortion", "none", "-o", tmp_path / "r.json",
                         "-q")
    assert code == 0 and out == "", err
    assert err.startswith("WARNING: camera 'cam2': the image points of all views lie in the top-left quarter"), err
    assert all(line.startswith("WARNING: ") for line in err.splitlines())


def test_per_camera_model_refusals_name_the_flags(tmp_path):
    """``--model left=kb4 --intrinsics left=...`` said "option 'model' is given for camera 'left'" / "drop
    'model' for 'left'" (the API's words), and ``--model left=kb4 --fix k4`` "camera 'right': fix k4: ..."
    (without --, after the detection); both are refused before any work, in the flags' words."""
    import json

    from planecal.sim.rig_scene import synthesize, ueshiba_scene

    sc = ueshiba_scene(n_cameras=2)
    obs = synthesize(sc, 0.1, np.random.default_rng(3))
    n1, n2 = list(obs.cameras)
    obs.save(tmp_path / "rig_obs.json")
    cam = sc.cameras[0]
    (tmp_path / "c1.json").write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, "model": cam.model,
                                                  "params": cam.params.tolist(),
                                                  "image_size": list(cam.image_size)}))
    out = tmp_path / "r.json"
    err = refused("calibrate-rig", tmp_path / "rig_obs.json", "--model", f"{n1}=kb4", "--intrinsics",
                  f"{n1}={tmp_path / 'c1.json'}", "-o", out,
                  needles=(f"error: --model {n1}=kb4: camera '{n1}' has its intrinsics from --intrinsics {n1}=",
                           f"hint: drop {n1}=kb4 from --model, or drop --intrinsics {n1}=..."))
    assert "option 'model'" not in err and "drop 'model'" not in err
    err = refused("calibrate-rig", tmp_path / "rig_obs.json", "--model", f"{n1}=kb4", "--fix", "k4", "-o", out,
                  needles=(f"error: camera {n2} (model opencv5, the default): --fix k4: the model has no parameter "
                           "'k4'", "hint: --fix holds the parameter in every camera"))
    assert not out.exists()


def test_distortion_and_fix_per_camera(tmp_path):
    """F2 (fourth docs round): a rig's advice for one camera said ``(e.g. --distortion k1,k2,k3)``, which
    applies to every camera, and ``--distortion left=k1,k2,k3`` (the API's dict per camera, the form of
    ``--model NAME=MODEL``) was read as terms ("model 'kb4' has no term(s) left=k1"). ``--distortion``
    and ``--fix`` now take ``NAME=...`` per camera (an item without ``=`` continues the camera before it;
    a camera not named gets the default); a camera the rig does not have is one line, exit 2."""
    import json

    from planecal.sim.rig_scene import synthesize, ueshiba_scene

    from conftest import run_cli as run

    sc = ueshiba_scene(n_cameras=2)
    obs = synthesize(sc, 0.1, np.random.default_rng(3))
    n1, n2 = list(obs.cameras)
    obs.save(tmp_path / "rig_obs.json")
    out = tmp_path / "r.json"
    code, _, err = run("calibrate-rig", tmp_path / "rig_obs.json", "--distortion", f"{n1}=k1,k2", "--fix",
                       f"{n1}=k2", "-o", out, "-q")
    assert code == 0, err
    opts = json.loads(out.read_text())["options"]
    assert opts["distortion"] == {n1: ["k1", "k2"], n2: ["k1", "k2", "p1", "p2", "k3"]}  # (n2: the default)
    assert opts["fix"] == {n1: ["k2"], n2: []}
    code, _, err = run("calibrate-rig", tmp_path / "rig_obs.json", "--distortion", f"{n1}=k1,{n2}=none",
                       "--fix", f"{n2}=cx,cy", "-o", out, "-q", "--force")
    assert code == 0, err
    opts = json.loads(out.read_text())["options"]
    assert opts["distortion"] == {n1: ["k1"], n2: []} and opts["fix"] == {n1: [], n2: ["cx", "cy"]}
    out.unlink()
    for args, needles in (
            (["--distortion", "lft=k1,k2"], (f"error: --distortion lft=...: 'lft' is not a camera of the rig "
                                             f"(cameras: {n1}, {n2})", f"hint: name one of {n1}, {n2}")),
            (["--fix", "lft=k3"], ("error: --fix lft=...: 'lft' is not a camera of the rig",)),
            (["--distortion", f"{n1}=k1,{n1}=k2"], (f"camera '{n1}' given twice",)),
            (["--distortion", f"k1,{n1}=k2"], ("expected NAME=VALUE pairs or one value for all cameras",
                                                "hint: e.g. --distortion left=k1,k2,k3,right=k1,k2")),
            (["--fix", f"{n1}=k3", "--fix", "k2"], ("give --fix for all cameras or per camera (NAME=PARAMS), "
                                                    "not both",)),
            (["--distortion", f"{n1}=k1,k9"], (f"error: camera {n1}: unknown distortion term(s) k9",)),
            (["--distortion", f"{n1}=k1", "--fix", f"{n1}=k2"], (f"error: camera {n1} (model opencv5, the "
                                                                 "default): --fix k2: ",))):
        err = refused("calibrate-rig", tmp_path / "rig_obs.json", *args, "-o", out, needles=needles)
        assert len(err.strip().splitlines()) <= 2 and not out.exists(), err
    cam = sc.cameras[0]
    (tmp_path / "c1.json").write_text(json.dumps({"format": "planecal-intrinsics", "version": 1, "model": cam.model,
                                                  "params": cam.params.tolist(),
                                                  "image_size": list(cam.image_size)}))
    refused("calibrate-rig", tmp_path / "rig_obs.json", "--distortion", f"{n1}=k1", "--intrinsics",
            f"{n1}={tmp_path / 'c1.json'}", "-o", out,
            needles=(f"error: --distortion {n1}=k1: camera '{n1}' has its intrinsics from --intrinsics {n1}=",
                     f"hint: drop {n1}=k1 from --distortion, or drop --intrinsics {n1}=..., or refine them with "
                     "--refine-intrinsics"))
