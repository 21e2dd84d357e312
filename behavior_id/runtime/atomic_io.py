"""Atomic writing of result files: write to a temporary name in the same folder, then rename.

An interrupted run therefore never leaves a partial file, and never truncates a finished one.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd

#: Float format of every CSV, so the same numbers always give the same bytes.
CSV_FLOAT_FORMAT = "%.10g"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextmanager
def _replacing(path: Path) -> Iterator[Path]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes files private; results are not
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_with(path: str | Path, writer: Callable[[Path], None]) -> Path:
    """Write a file atomically with ``writer(tmp_path)``.

    Args:
        path: Final destination.
        writer: Writes the whole content to the temporary path it is given.

    Returns:
        The destination path.
    """
    path = Path(path)
    with _replacing(path) as tmp:
        writer(tmp)
    return path


#: Tables of at least this many rows are written by
#: :func:`behavior_id.runtime.csv_formatting.csv_bytes` (the same text as pandas' ``to_csv``,
#: compiled: a replay's million-row ``tracks.csv`` took 16 s through pandas).
COMPILED_ROWS = 20_000


def write_csv(frame: pd.DataFrame, path: str | Path) -> Path:
    """Write a table as CSV atomically, with a fixed float format and no index.

    Args:
        frame: The table.
        path: Destination.

    Returns:
        The destination path.

    A column of numbers held as Python objects (a table built from rows of mixed types) is
    written as numbers too: pandas' float format skips object columns, which then came out
    at full precision.
    """
    frame = frame.infer_objects()
    if len(frame) >= COMPILED_ROWS and all(
            pd.api.types.is_numeric_dtype(t) or pd.api.types.is_bool_dtype(t)
            or pd.api.types.is_object_dtype(t) or pd.api.types.is_string_dtype(t)
            for t in frame.dtypes):
        from behavior_id.runtime.csv_formatting import csv_bytes

        text = csv_bytes(frame)
        return write_with(path, lambda tmp: tmp.write_bytes(text))
    return write_with(path, lambda tmp: frame.to_csv(tmp, index=False,
                                                     float_format=CSV_FLOAT_FORMAT))


def write_text(text: str, path: str | Path) -> Path:
    """Write a text file atomically.

    Args:
        text: The content.
        path: Destination.

    Returns:
        The destination path.
    """
    return write_with(path, lambda tmp: tmp.write_text(text))
