"""Result files are written atomically: a failed write leaves the old file whole."""

import pandas as pd
import pytest

from behavior_id.runtime.atomic_io import write_csv, write_with


def test_failed_write_keeps_previous_file(tmp_path):
    path = tmp_path / "table.csv"
    write_csv(pd.DataFrame({"a": [1.0, 2.0]}), path)
    before = path.read_bytes()

    def half_then_crash(tmp):
        tmp.write_text("a\n1")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_with(path, half_then_crash)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.csv"]


def test_csv_float_format_is_fixed(tmp_path):
    path = write_csv(pd.DataFrame({"t": [0.1 + 0.2, 1 / 3]}), tmp_path / "x.csv")
    assert path.read_text() == "t\n0.3\n0.3333333333\n"


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        path = write_csv(pd.DataFrame({"a": [1]}), tmp_path / "p.csv")
    finally:
        os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o644
