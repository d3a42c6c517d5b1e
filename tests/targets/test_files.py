"""Targets as files: Kalibr target YAML and planecal's target JSON."""

from __future__ import annotations

import json

import pytest

from planecal._errors import InputError
from planecal.targets import parse_target


def _write(tmp_path, name, text):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_kalibr_aprilgrid_yaml(tmp_path):
    p = _write(tmp_path, "april_6x6.yaml", "target_type: 'aprilgrid' #gridtype\ntagCols: 6\ntagRows: 6\n"
               "tagSize: 0.088   #size of apriltag, edge to edge [m]\ntagSpacing: 0.3\n")
    t = parse_target(str(p))
    assert t.spec == "aprilgrid:6x6:88mm:0.3"


def test_kalibr_checkerboard_and_circlegrid_yaml(tmp_path):
    p = _write(tmp_path, "cb.yaml", "target_type: 'checkerboard'\ntargetCols: 7\ntargetRows: 6\n"
               "rowSpacingMeters: 0.06\ncolSpacingMeters: 0.06\n")
    assert parse_target(str(p)).spec == "chessboard:7x6:60mm"
    p = _write(tmp_path, "cg.yaml", "target_type: 'circlegrid'\ntargetCols: 4\ntargetRows: 11\n"
               "spacingMeters: 0.02\nasymmetricGrid: True\n")
    assert parse_target(str(p)).spec == "acircles:4x11:20mm"


def test_planecal_target_json(tmp_path):
    p = _write(tmp_path, "board.json", json.dumps({"format": "planecal-target", "version": 1,
                                                   "target": "charuco:5x7:30mm:22mm:DICT_5X5_100", "note": "lab"}))
    assert parse_target(p).spec == "charuco:5x7:30mm:22mm:DICT_5X5_100"


@pytest.mark.parametrize(
    "name, text, words",
    [
        ("a.yaml", "target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSpacing: 0.3\n", "missing key 'tagSize'"),
        ("b.yaml", "tagCols: 6\n", "missing key 'target_type'"),
        ("c.yaml", "target_type: 'ringgrid'\n", "unknown target_type"),
        ("d.yaml", "target_type: checkerboard\ntargetCols: 7\ntargetRows: 6\nrowSpacingMeters: 0.06\n"
                   "colSpacingMeters: 0.05\n", "differs"),
        ("e.yaml", "target_type: aprilgrid\ntagCols: six\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n",
         "must be an integer"),
        ("f.json", '{"format": "planecal-target", "version": 1}', "missing key 'target'"),
        ("f2.json", '{"format": "planecal-target", "version": 1, "target": 5}', "'target' must be a text"),
        ("f3.json", '{"format": "planecal-target", "version": 1, "target": " "}', "'target' is empty"),
        ("g.json", "{not json", "not valid JSON"),
        ("h.yaml", "target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\ntagCols: 7\n",
         "key 'tagCols' given twice"),
        ("i.json", '{"format": "planecal-target", "version": 1, "target": 1' + "0" * 5000 + "}", "not a target file"),
    ],
)
def test_bad_files_one_line_errors(tmp_path, name, text, words):
    p = _write(tmp_path, name, text)
    with pytest.raises(InputError) as e:
        parse_target(str(p))
    assert words in e.value.message and str(p) in e.value.message and "\n" not in e.value.message


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        parse_target(str(tmp_path / "nope.yaml"))
