"""Targets as files: Kalibr target YAML and planecal's target JSON."""

from __future__ import annotations

import json

import pytest

from planecal._errors import InputError
from planecal.targets import parse_target


def _write(tmp_path, name, text):
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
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
        ("i.json", '{"format": "planecal-target", "version": 1, "target": 1' + "0" * 5000 + "}",
         "a number in it is too long"),
        # r8-badfiles: the target file's own reader said 'not valid JSON: Expecting value (line 1)' of an empty file,
        # showed the codec's error of a binary one and took a key twice silently (the last)
        ("j.json", "", "is empty"),
        ("k.json", '{"format": "planecal-target", "version": 1, "target": "chessboard:9x6:30mm", '
                   '"target": "chessboard:7x6:30mm"}', "the key 'target' appears twice"),
        ("l.yaml", b"\x00\xff\xfe", "not a text file"),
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


# ------------------------------------------------------------------------------ fifth round
APRIL = "target_type: aprilgrid\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n"


@pytest.mark.parametrize(
    "text, spec",
    [
        # read as YAML, as Kalibr reads it (yaml.safe_load): a flow mapping, a nested mapping beside the keys,
        # YAML's booleans, a number YAML 1.1 reads as text, OpenCV's header line
        ("{target_type: aprilgrid, tagCols: 6, tagRows: 6, tagSize: 0.088, tagSpacing: 0.3}\n",
         "aprilgrid:6x6:88mm:0.3"),
        (APRIL + "notes:\n  target_type: the old board\n  tagCols: 5\n", "aprilgrid:6x6:88mm:0.3"),
        ("target_type: circlegrid\ntargetCols: 4\ntargetRows: 11\nspacingMeters: 0.02\nasymmetricGrid: yes\n",
         "acircles:4x11:20mm"),
        (APRIL.replace("0.088", "88e-3"), "aprilgrid:6x6:88mm:0.3"),
        ("%YAML:1.0\n---\n" + APRIL, "aprilgrid:6x6:88mm:0.3"),
        (APRIL + "codeOffset: 0            #code offset for the first tag in the aprilboard\n",
         "aprilgrid:6x6:88mm:0.3"),
    ],
)
def test_kalibr_yaml_is_read_as_yaml(tmp_path, text, spec):
    """Fifth round: the target YAML was read line by line: a flow mapping was 'missing key target_type',
    a nested mapping's keys counted as the file's own ('key target_type given twice'), 'yes' was no boolean."""
    assert parse_target(str(_write(tmp_path, "t.yaml", text))).spec == spec


@pytest.mark.parametrize(
    "text, words, hint",
    [
        (APRIL.replace("0.088", "88"), "tagSize 88 makes a board 712.8 m across, but Kalibr target files give "
         "lengths in metres", "for 88 mm write tagSize: 0.088; a board"),  # (88 cm would be 7 m: not offered)
        ("target_type: checkerboard\ntargetCols: 9\ntargetRows: 6\nrowSpacingMeters: 30\ncolSpacingMeters: 30\n",
         "rowSpacingMeters 30 makes a board 300 m across", "chessboard:9x6:30000mm itself"),
        ("target_type: circlegrid\ntargetCols: 4\ntargetRows: 11\nspacingMeters: 2\nasymmetricGrid: true\n",
         "spacingMeters 2 makes a board 22 m across", "for 2 cm write spacingMeters: 0.02"),
        (APRIL + "codeOffset: 36\n", "codeOffset 36: an AprilGrid whose tag ids start at 36 is not supported",
         "from 0"),
        (APRIL + "codeOffset: true\n", "codeOffset True", "from 0"),
        ("target_type: [aprilgrid\n", "line 2: not a YAML file planecal can read", None),
        ("- aprilgrid\n- 6\n", "expected 'key: value' lines (a YAML mapping), got a list", None),
        (APRIL + "notes:\n  a: 1\n  a: 2\n", "line 8: key 'a' given twice", "give each key once"),
    ],
)
def test_kalibr_values_planecal_would_misread_are_refused(tmp_path, text, words, hint):
    """Fifth round: a length in mm where Kalibr wants metres gave a board 1000 times too large (every
    translation of the calibration 1000x, no word), codeOffset 36 was ignored (every tag then dropped as
    outside the grid, the board 'not found')."""
    p = _write(tmp_path, "t.yaml", text)
    with pytest.raises(InputError) as e:
        parse_target(str(p))
    assert words in e.value.message and str(p) in e.value.message and "\n" not in e.value.message
    assert hint is None or hint in e.value.hint


def test_a_real_large_board_fits_under_the_limit(tmp_path):
    """An outdoor 6x6 AprilGrid of 0.5 m tags (3.65 m across) is read, not taken for a unit slip."""
    p = _write(tmp_path, "t.yaml", APRIL.replace("0.088", "0.5"))
    assert parse_target(str(p)).spec == "aprilgrid:6x6:500mm:0.3"


def test_a_target_json_whose_target_is_a_file(tmp_path):
    """A planecal target JSON whose 'target' names a file (another target file, itself) holds no description:
    it was 'target ... does not follow the syntax' (and, for a moment of the fifth round, 'is a file, but a
    target file is a Kalibr target YAML ...' of a .yaml)."""
    kalibr = _write(tmp_path, "k.yaml", APRIL)
    for target in (str(kalibr), str(tmp_path / "self.json")):
        p = _write(tmp_path, "self.json", json.dumps({"format": "planecal-target", "version": 1, "target": target}))
        with pytest.raises(InputError) as e:
            parse_target(str(p))
        assert f"{p}: 'target' names the file {target!r}; it holds the target description itself" in e.value.message


def test_a_configuration_holding_a_target_section_is_named_so(tmp_path):
    """yac's calibration configuration (the yac_aprilgrid_6x6 data set's calib_mocap-intel_d435i.yaml) holds its
    board under 'calib_target:' with yac's own keys; read line by line it was 'missing key tagCols' (the
    nested keys flattened), as YAML 'missing key target_type' without saying that a section holds one."""
    p = _write(tmp_path, "calib.yaml", "settings:\n  fix_intrinsics: true\ncalib_target:\n  target_type: 'aprilgrid'\n"
               "  tag_rows: 6\n  tag_cols: 6\n  tag_size: 0.088\n  tag_spacing: 0.3\ncam0:\n  resolution: [640, 480]\n")
    with pytest.raises(InputError) as e:
        parse_target(str(p))
    assert "the section 'calib_target' holds one (keys target_type, tag_rows, tag_cols" in e.value.message
    assert "not a Kalibr target file" in e.value.message and "aprilgrid:6x6:88mm:0.3" in e.value.hint


def test_a_board_refused_after_reading_its_file_names_the_file(tmp_path):
    """The board a file describes is checked as its description is (900 tags for 36h11's 587, 2 inner corners):
    the message named only the description it was turned into, not the file the user gave; a tagSpacing
    given as the gap in mm was blamed on tagSize (a board 16.8 m across)."""
    for text, words in (
        (APRIL.replace("tagCols: 6", "tagCols: 30").replace("tagRows: 6", "tagRows: 30").replace("0.088", "0.01"),
         "target 'aprilgrid:30x30:10mm:0.3': AprilGrid: 900 tags, but the family 36h11 has 587"),
        ("target_type: checkerboard\ntargetCols: 2\ntargetRows: 6\nrowSpacingMeters: 0.03\ncolSpacingMeters: 0.03\n",
         "needs at least 3 inner corners"),
    ):
        p = _write(tmp_path, "t.yaml", text)
        with pytest.raises(InputError) as e:
            parse_target(str(p))
        assert e.value.message.startswith(f"{p}: ") and words in e.value.message
    p = _write(tmp_path, "t.yaml", APRIL.replace("tagSpacing: 0.3", "tagSpacing: 26.4"))
    with pytest.raises(InputError) as e:
        parse_target(str(p))
    assert "tagSpacing 26.4 must be the ratio of the gap between tags to the tag size, in (0, 1]" in e.value.message
    assert "a gap of 26.4 mm between tags of 88 mm is tagSpacing: 0.3" in e.value.hint


def test_a_fifo_or_folder_as_target_file_is_named(tmp_path):
    """r8-badfiles: --target of a FIFO said 'does not exist' (and a folder too); nothing is opened."""
    import os

    fifo = tmp_path / "t.yaml"
    os.mkfifo(fifo)
    with pytest.raises(InputError, match=r"target file .*t\.yaml is a FIFO \(named pipe\), not a regular file"):
        parse_target(str(fifo))
    (tmp_path / "d.json").mkdir()
    with pytest.raises(InputError, match=r"target file .*d\.json is a folder, not a file"):
        parse_target(str(tmp_path / "d.json"))
