"""Reading the CSV tables of recorded data with one-line errors that name the file.

Every reader of a table format goes through :func:`read_table` (pandas' C parser, one call for
the whole file) and :func:`numeric_column`, so that a malformed file, a missing column or a
value that is not a number gives a ``ValueError`` whose single line starts with the file's
name and says what is wrong, and the columns come back as numpy arrays without a Python loop
per row.
"""

from __future__ import annotations

import gzip
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd


def one_line(error: BaseException) -> str:
    """An exception's message on one line (whitespace runs collapsed)."""
    return " ".join(str(error).split()) or type(error).__name__


def first_line(path: Path) -> str:
    """The first line of a text file, gzip-compressed where the name ends in ``.gz``.

    Raises:
        ValueError: If the file cannot be opened or decoded.
    """
    try:
        opener = gzip.open if path.name.endswith(".gz") else open
        with opener(path, "rt", encoding="utf-8", errors="strict", newline="") as stream:
            return stream.readline(1 << 16).strip("\r\n")
    except (OSError, UnicodeDecodeError, EOFError) as error:
        raise ValueError(f"{path.name}: cannot read it ({one_line(error)})") from error


def header_names(path: Path, sep: str = ",") -> list[str]:
    """The column names of a table's header row (spaces and quotes stripped)."""
    line = first_line(path)
    fields = line.split() if sep != "," else line.split(",")
    return [field.strip().strip('"') for field in fields]


def read_table(path: Path, *, sep: str = ",", names: Sequence[str] | None = None,
               usecols: Callable[[str], bool] | None = None) -> pd.DataFrame:
    """A whole CSV file as a data frame, header stripped of spaces.

    Args:
        path: The file (``.gz`` and other compressions by pandas' inference).
        sep: The field separator; a regular expression of whitespace for text files.
        names: Column names of a file without a header row (default: the first row is the
            header).
        usecols: Which columns to parse, by name (default: all); the others are skipped,
            which halves the parsing time of a wide file.

    Raises:
        ValueError: One line naming the file: it does not exist, cannot be decoded or parsed
            (rows with more fields than the header), or holds no header.
    """
    if not path.is_file():
        raise ValueError(f"{path.name}: no such file ({path})")
    try:
        frame = pd.read_csv(path, sep=sep, header=None if names is not None else "infer",
                            names=None if names is None else list(names),
                            usecols=usecols, skipinitialspace=True, engine="c")
    except pd.errors.EmptyDataError as error:
        raise ValueError(f"{path.name}: the file is empty (no header row)") from error
    except (OSError, UnicodeDecodeError, EOFError, pd.errors.ParserError, ValueError) as error:
        raise ValueError(f"{path.name}: malformed table ({one_line(error)})") from error
    frame.columns = [str(column).strip() for column in frame.columns]
    return frame


def require_columns(frame: pd.DataFrame, name: str, columns: Sequence[str], what: str) -> None:
    """Raise a one-line ``ValueError`` naming the missing ones of ``columns``."""
    missing = [column for column in columns if column not in frame.columns]
    if missing:
        raise ValueError(f"{name}: missing column(s) {', '.join(missing)} of {what} (has: "
                         f"{', '.join(map(str, frame.columns))})")


def numeric_column(frame: pd.DataFrame, column: str, name: str, *, integer: bool = False,
                   dtype: type = np.float64) -> np.ndarray:
    """A column as a numpy array: numbers everywhere (NaN, inf kept), integers if asked.

    Raises:
        ValueError: One line naming the file, the column and the first offending line of the
            file (the header being line 1): a value that is not a number, or (``integer``) one
            that is missing or not a whole number.
    """
    values = frame[column]
    if not pd.api.types.is_numeric_dtype(values.dtype) or pd.api.types.is_bool_dtype(
            values.dtype):
        coerced = pd.to_numeric(values, errors="coerce")
        bad = coerced.isna().to_numpy() & values.notna().to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"{name}: column {column} is not a number in line {i + 2}: "
                             f"{values.iloc[i]!r}")
        values = coerced
    array = values.to_numpy(dtype=np.float64, na_value=np.nan)
    if not integer:
        return array.astype(dtype, copy=False)
    bad = ~np.isfinite(array) | (array != np.round(array))
    if bad.any():
        i = int(np.argmax(bad))
        raise ValueError(f"{name}: column {column} must hold whole numbers; line {i + 2} has "
                         f"{values.iloc[i]!r}")
    return array.astype(np.int64)
