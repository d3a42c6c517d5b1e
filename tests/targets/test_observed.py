"""An observations file against its own target (planecal.targets.observed)."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from planecal import FileFormatError, InputError, load
from planecal.observations import Observations, RigObservations, View
from planecal.targets import parse_target
from planecal.targets.observed import check_target_agreement, read_observations

from conftest import no_traceback, run_cli

SPEC = "chessboard:9x6:30mm"
BOARD = parse_target(SPEC).object_points()


def _views(obj=BOARD, n=3, ids=True, keep=slice(None), first=0):
    rng = np.random.default_rng(3)
    out = []
    for i in range(n):
        k = np.arange(len(obj))[keep]
        img = 60.0 + 1.5 * obj[k, :2] + rng.uniform(0.0, 5.0, 2)
        out.append(View(f"v{first + i}", obj[k], img, k if ids else None))
    return out


def _obs(views=None, target=SPEC, units="mm"):
    return Observations((640, 480), _views() if views is None else views, target=target, units=units)


def test_points_of_the_target_pass_and_units_are_taken_from_it():
    for keep in (slice(None), slice(5, 40, 3)):  # whole boards and subsets (ChArUco, AprilGrid views)
        assert check_target_agreement(_obs(_views(keep=keep))).units == "mm"
    obs = _obs(units=None)
    assert check_target_agreement(obs) is obs and obs.units == "mm"  # absent: the target's unit
    shuffled = [View(v.name, v.object_points[::-1], v.image_points[::-1]) for v in _views()]
    check_target_agreement(_obs(shuffled))  # without ids: each point is one of the target's
    check_target_agreement(_obs(target="chessboard:9x6:30", units="cm"))  # a unit-less target: no contradiction
    for spec in ("charuco:5x7:30mm:22mm:DICT_5X5_100", "aprilgrid:4x4:40mm:0.3", "acircles:4x11:15mm",
                 "chessboard:9x6:0.1in", "circles:4x3:0.025m"):
        obs = Observations((2000, 2000), _views(parse_target(spec).object_points()), target=spec)
        assert check_target_agreement(obs).units == parse_target(spec).unit


def test_a_unit_that_contradicts_the_target_is_refused():
    """"units": "cm" under chessboard:9x6:30mm was used as is: a baseline of 99.995 cm for 100 mm."""
    with pytest.raises(InputError, match=r"^units 'cm' contradicts its target chessboard:9x6:30mm, "
                       r"whose lengths are in mm") as e:
        _obs(units="cm")  # (Observations refuse them when built: planecal.observations.target_unit)
    assert e.value.hint.startswith("drop 'units' or give \"units\": \"mm\"")
    obs = _obs(units=None)
    obs.units = "cm"  # (changed after construction)
    with pytest.raises(InputError, match=r"^obs.json: units 'cm' contradicts its target chessboard:9x6:30mm, "
                       r"whose lengths are in mm"):
        check_target_agreement(obs, "obs.json")


def test_points_that_are_not_the_target_s_are_refused_naming_view_and_difference():
    wrong = BOARD * (20 / 30)  # 20 mm spacing under a 30 mm target
    views = _views(wrong) + _views(keep=slice(0, 10), ids=False, n=1, first=3)  # (a view of the right board)
    with pytest.raises(InputError, match=r"^f.json: view 'v0': the object points are not those of its target "
                       r"chessboard:9x6:30mm: id 53 is at \[160.0, 100.0, 0.0\], the target's at \[240.0, 150.0, 0.0\] "
                       r"\(largest difference 94.3398 mm; 3 of 4 views disagree\)"):
        check_target_agreement(_obs(views), "f.json")
    one = BOARD.copy()
    one[7, 1] += 1e-6  # a micrometre: far above rounding (1e-9 of 240 mm), far below any real board's error
    with pytest.raises(InputError, match=r"view 'v0': .* id 7 .*largest difference 1e-06 mm; 1 of 1 views"):
        check_target_agreement(_obs(_views(one, n=1)))
    check_target_agreement(_obs(_views(BOARD * (1 + 1e-13))))  # rounding is no difference
    with pytest.raises(InputError, match=r"view 'v0': .* point 7 is at .* its nearest target point at"):
        check_target_agreement(_obs(_views(one, ids=False)))


def test_ids_beyond_the_target_and_another_board_are_refused():
    """Chessboard points under a ChArUco target were accepted."""
    charuco = "charuco:5x7:30mm:22mm:DICT_5X5_100"  # 24 inner corners, the first at (30, 30)
    with pytest.raises(InputError, match=r"view 'v0': id 24 is not a point of its target charuco:5x7:30mm:22mm:"
                       r"DICT_5X5_100, whose ids are 0 to 23"):
        check_target_agreement(_obs(target=charuco))
    with pytest.raises(InputError, match=r"view 'v0': the object points are not those of its target charuco.*"
                       r"id 8 is at \[240.0, 0.0, 0.0\], the target's at \[30.0, 90.0, 0.0\] "
                       r"\(largest difference 228.473 mm"):
        check_target_agreement(_obs(_views(keep=slice(0, 20)), target=charuco))
    bad = _views()
    bad[2] = View("v2", BOARD, bad[2].image_points, -1 - np.arange(54))
    with pytest.raises(InputError, match=r"view 'v2': id -1 is not a point of its target"):
        check_target_agreement(_obs(bad))


@pytest.mark.parametrize("target", ["synthetic:54pts", "hello", "board.yaml", None])
def test_a_target_planecal_cannot_parse_is_not_compared(target):
    """Simulated observations name synthetic targets; a target file named inside a file is not read."""
    obs = _obs(_views(BOARD / 2), target=target, units="cm")
    assert check_target_agreement(obs).units == "cm"


def _write(tmp_path, d, name="obs.json"):
    p = tmp_path / name
    p.write_text(json.dumps(d))
    return p


def test_files_are_read_through_the_check(tmp_path):
    good = _obs(units=None).to_dict()
    p = _write(tmp_path, good)
    for obs in (read_observations(p), read_observations(p, Observations), load(p)):
        assert isinstance(obs, Observations) and obs.units == "mm"
    bad = dict(good, units="cm")
    p = _write(tmp_path, bad)
    for read in (read_observations, load):
        with pytest.raises(FileFormatError, match=rf"^{re.escape(str(p))}: units 'cm' contradicts"):
            read(p)
    cams = {"left": _obs(units=None).to_dict(header=False), "right": dict(_obs(units=None).to_dict(header=False),
                                                                            units="cm")}
    p = _write(tmp_path, {"format": "planecal-rig-observations", "version": 1, "cameras": cams}, "rig.json")
    with pytest.raises(FileFormatError, match=rf"^{re.escape(str(p))}, camera 'right': units 'cm' contradicts"):
        load(p)
    cams["right"] = _obs(units=None).to_dict(header=False)
    p = _write(tmp_path, {"format": "planecal-rig-observations", "version": 1, "cameras": cams}, "rig.json")
    rig = read_observations(p, RigObservations)
    assert [o.units for o in rig.cameras.values()] == ["mm", "mm"]
    cams["right"] = dict(_obs(units=None).to_dict(header=False), target="chessboard:9x6:3cm")
    cams["right"]["views"] = [v.to_dict() for v in _views(BOARD / 10, ids=False)]  # (ids would differ first)
    p = _write(tmp_path, {"format": "planecal-rig-observations", "version": 1, "cameras": cams}, "rig.json")
    with pytest.raises(FileFormatError, match=rf"^{re.escape(str(p))}: the cameras' board coordinates are in "
                       r"different units \(left: mm, right: cm\)"):
        read_observations(p)


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(units="cm"), r"units 'cm' contradicts its target chessboard:9x6:30mm"),
    (lambda d: [v.update(object_points=(BOARD * 2 / 3).tolist()) for v in d["views"]], r"view 'v0': the object "
     r"points are not those of its target chessboard:9x6:30mm: id 53 .*3 of 3 views"),
    (lambda d: [v["ids"].__setitem__(slice(0, 2), [1, 0]) for v in d["views"][1:]],
     r"board point id 1 has object coordinates \[30.0, 0.0, 0.0\] in view 'v0' but \[0.0, 0.0, 0.0\] in view 'v1'"),
])
def test_commands_refuse_a_file_that_contradicts_itself(tmp_path, edit, message):
    d = _obs().to_dict()
    edit(d)
    obs = _write(tmp_path, d)
    rig = _write(tmp_path, {"format": "planecal-rig-observations", "version": 1,
                            "cameras": {c: {k: v for k, v in d.items() if k not in ("format", "version")}
                                        for c in "ab"}}, "rig.json")
    for args, where in ((["calibrate", obs], f"{obs}: "), (["calibrate-rig", rig], f"{rig}, camera 'a': "),
                        (["show", obs], f"{obs}: ")):
        out = tmp_path / "out.json"
        code, _, err = run_cli(*args, "-o", out) if args[0] != "show" else run_cli(*args)
        no_traceback(err)
        assert code == 2, err
        assert re.match(rf"error: {re.escape(where)}{message}", err), err
        assert len(err.strip().splitlines()) == 2 and err.splitlines()[1].startswith("hint: "), err
        assert not out.exists()


def test_views_without_ids_are_matched_exactly_when_the_quick_guess_fails(monkeypatch):
    """The 1-D key only proposes a target point; with keys that say nothing (all equal) every point
    still finds its target point, and a moved one is named with its true nearest target point."""
    import planecal.targets.observed as observed

    monkeypatch.setattr(observed, "_KEY", np.zeros(3))
    rng = np.random.default_rng(5)
    shuffled = [View(v.name, v.object_points[p], v.image_points[p])
                for v, p in ((v, rng.permutation(len(v))) for v in _views())]
    check_target_agreement(_obs(shuffled))
    moved = shuffled[1].object_points.copy()
    k = int(np.flatnonzero((moved == BOARD[31]).all(1))[0])
    moved[k] += [0.5, 0.0, 0.0]
    shuffled[1] = View("v1", moved, shuffled[1].image_points)
    with pytest.raises(InputError, match=rf"view 'v1': .* point {k} is at \[120.5, 90.0, 0.0\], its nearest target "
                       r"point at \[120.0, 90.0, 0.0\] \(largest difference 0.5 mm; 1 of 3"):
        check_target_agreement(_obs(shuffled))


def test_the_public_reader_checks_too(tmp_path):
    import planecal

    p = _write(tmp_path, dict(_obs().to_dict(), units="in"))
    with pytest.raises(FileFormatError, match=r"units 'in' contradicts its target"):
        planecal.load_observations(p)
    assert planecal.load_observations(_write(tmp_path, _obs(units=None).to_dict(), "ok.json")).units == "mm"
