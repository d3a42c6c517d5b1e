"""CLI: planecal target, detection of ChArUco / AprilGrid boards, target files, bad target input."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from conftest import DATA, no_traceback, run_cli


def test_target_command_writes_svg_and_pdf(tmp_path):
    for name in ("b.svg", "b.pdf"):
        code, out, err = run_cli("target", "charuco:5x7:25mm:18mm:DICT_5X5_100", "-o", tmp_path / name)
        assert code == 0, err
        assert (tmp_path / name).stat().st_size > 1000
    assert (tmp_path / "b.pdf").read_bytes().startswith(b"%PDF-1.4")
    code, out, err = run_cli("target", "aprilgrid:6x6:88mm:0.3", "-o", tmp_path / "big.pdf")
    assert code == 2 and "does not fit on A4" in err and not (tmp_path / "big.pdf").exists()
    code, out, err = run_cli("target", "aprilgrid:6x6:88mm:0.3", "-o", tmp_path / "big.pdf", "--paper", "800x800mm")
    assert code == 0, err


def test_detect_charuco_writes_ids_and_the_target_string(tmp_path):
    imgs = [DATA / "pycamset_charuco_20x20" / n for n in ("cal1.jpg", "cal21.jpg")]
    code, out, err = run_cli("detect", *imgs, "--target", "charuco:20x20:4mm:3.2mm:DICT_4X4_1000",
                             "-o", tmp_path / "obs.json")
    assert code == 0, err
    d = json.loads((tmp_path / "obs.json").read_text())
    assert d["target"] == "charuco:20x20:4mm:3.2mm:DICT_4X4_1000" and d["units"] == "mm"
    assert len(d["views"]) == 2 and all(len(v["ids"]) > 80 for v in d["views"])


def test_detect_aprilgrid_from_a_kalibr_yaml(tmp_path):
    y = tmp_path / "april.yaml"
    y.write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSize: 0.088\ntagSpacing: 0.3\n")
    imgs = sorted((DATA / "yac_aprilgrid_6x6" / "cam0").glob("*.jpg"))[:2]
    code, out, err = run_cli("detect", *imgs, "--target", y, "-o", tmp_path / "obs.json")
    assert code == 0, err
    assert json.loads((tmp_path / "obs.json").read_text())["target"] == "aprilgrid:6x6:88mm:0.3"


@pytest.mark.parametrize(
    "target, words",
    [
        ("charuco:5x7:30mm:22mm:DICT_7X7_5000", "unknown ArUco dictionary"),
        ("charuco:5x7:30mm:30mm:DICT_4X4_50", "must be smaller than the square"),
        ("@YAML", "missing key 'tagSize'"),
    ],
)
def test_bad_target_input_one_line_exit_2_nothing_written(tmp_path, target, words):
    if target == "@YAML":
        target = tmp_path / "april.yaml"
        target.write_text("target_type: 'aprilgrid'\ntagCols: 6\ntagRows: 6\ntagSpacing: 0.3\n")
    img = tmp_path / "img.png"
    cv2.imwrite(str(img), np.full((64, 64), 128, np.uint8))
    for args in (("detect", img, "--target", target, "-o", tmp_path / "o.json"),
                 ("calibrate", img, "--target", target, "-o", tmp_path / "c.json"),
                 ("target", target, "-o", tmp_path / "b.svg")):
        code, out, err = run_cli(*args)
        no_traceback(err)
        assert code == 2 and words in err, err
        assert len([ln for ln in err.splitlines() if ln.startswith("error:")]) == 1
        assert not any((tmp_path / n).exists() for n in ("o.json", "c.json", "b.svg"))
