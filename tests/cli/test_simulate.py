"""planecal.cli.simulate: a folder given as the CSV output."""

from __future__ import annotations

from .conftest import refused


def test_a_folder_as_csv_is_refused_with_a_csv_file_in_the_hint(tmp_path):
    err = refused("simulate", "zhang2003-table1", "--trials", "1", "--csv", tmp_path,
                  needles=(f"output --csv {tmp_path} is a folder", f"{tmp_path / 'zhang2003-table1.csv'}"))
    assert ".json" not in err and list(tmp_path.iterdir()) == []
