"""The compiled CSV writer gives the bytes of pandas' ``to_csv(float_format="%.10g")``,
rounding ties included."""

from __future__ import annotations

import numpy as np
import pandas as pd

from behavior_id.runtime.csv_formatting import csv_bytes


def pandas_bytes(frame: pd.DataFrame) -> bytes:
    return frame.to_csv(index=False, float_format="%.10g", lineterminator="\n").encode()


def test_random_floats_of_every_magnitude_match_pandas():
    rng = np.random.default_rng(0)
    values = rng.normal(size=100_000) * 10.0 ** rng.integers(-300, 300, 100_000)
    special = [0.0, -0.0, 1.0, 0.1 + 0.2, 1e10, 9999999999.5, 1e-5, 5e-324, 1e308,
               np.nan, np.inf, -np.inf]
    column = np.concatenate([special, values])
    # two columns: pandas quotes the empty field of a one-column row ("") and we do not
    frame = pd.DataFrame({"v": column, "w": column[::-1]})
    assert csv_bytes(frame) == pandas_bytes(frame)


def test_values_next_to_a_rounding_tie_round_as_c_does():
    """11-digit decimals ending in 5 lie within a rounding error of a tie once stored as
    doubles; the scaled-and-rounded digits missed C's last digit for some of them (the
    stage-2 detection times wrote 1.4470466085e-07 as ...608e-07 before)."""
    rng = np.random.default_rng(1)
    m = rng.integers(10**10, 10**11, 50_000) // 10 * 10 + 5
    values = m / 1e10 * 10.0 ** rng.integers(-20, 20, 50_000).astype(float)
    frame = pd.DataFrame({"v": np.concatenate([[1.4470466085e-07], values])})
    written = csv_bytes(frame).decode().splitlines()
    assert written[1] == f"{1.4470466085e-07:.10g}" == "1.447046609e-07"
    assert csv_bytes(frame) == pandas_bytes(frame)


def test_integers_text_and_booleans_are_written_as_pandas_does():
    frame = pd.DataFrame({"i": [1, -20, 3], "s": ["a", "b,c", 'q"uote'], "b": [True, False, True],
                          "f": [0.5, np.nan, -2.25]})
    assert csv_bytes(frame) == pandas_bytes(frame)
