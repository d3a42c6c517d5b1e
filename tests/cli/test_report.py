"""planecal.cli.report: a folder given where report, show or diff take a file."""

from __future__ import annotations

from .conftest import refused


def test_a_folder_is_named_a_folder_with_the_result_files_in_it(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    (results / "notes.txt").write_text("x")
    out = tmp_path / "report.html"
    err = refused("report", results, "-o", out, needles=(f"{results} is a folder: report takes a result file "
                                                         "(camera.json, rig.json",))
    assert "no such file" not in err and "planecal calibrate or calibrate-rig" in err and not out.exists()
    for name in ("b.json", "rig.json", "a.json", "camera.json"):
        (results / name).write_text("{}")
    # the hint names the json files inside, camera.json and rig.json first
    refused("report", results, "-o", out, needles=(f"hint: give a file in it, e.g. {results / 'camera.json'}, "
                                                   f"{results / 'rig.json'}, {results / 'a.json'}\n",))
    refused("show", results, needles=("is a folder: show takes a planecal file",))
    refused("diff", results / "camera.json", results, needles=(f"{results} is a folder: diff takes",))
    refused("export", results, "--format", "opencv", "-o", tmp_path / "c.yml", needles=("is a folder: export takes",))
    assert not out.exists() and not (tmp_path / "c.yml").exists()
