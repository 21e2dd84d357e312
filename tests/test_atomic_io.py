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


def test_floats_held_as_objects_get_the_float_format_too(tmp_path):
    """risk_events.csv's metrics came from rows of mixed types: an object column."""
    frame = pd.DataFrame({"t": pd.Series([0.1 + 0.2, float("inf"), 1 / 3], dtype=object),
                          "label": ["a", "b", "c"]})
    path = write_csv(frame, tmp_path / "x.csv")
    assert path.read_text() == "t,label\n0.3,a\ninf,b\n0.3333333333,c\n"


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    mask = os.umask(0o022)
    try:
        path = write_csv(pd.DataFrame({"a": [1]}), tmp_path / "p.csv")
    finally:
        os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o644
