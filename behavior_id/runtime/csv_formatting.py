"""Large tables as CSV text, compiled: the same text as pandas with ``float_format="%.10g"``.

pandas formats every float of ``to_csv`` through a Python call, about 1.3 us each: a replay's
``tracks.csv`` of a million rows and eight float columns took 16 s to write, more than the
replay itself. :func:`csv_bytes` writes the same text in one compiled pass.

Floats follow C's ``%.10g``: ten significant digits, trailing zeros and a trailing point
dropped, fixed notation for decimal exponents from -4 to 9 and ``d.ddde+XX`` otherwise; NaN
is an empty field (pandas writes "" in a one-column table), infinities ``inf`` and ``-inf``.
The ten digits are the scaled value
``|v| 10^(9 - X)`` rounded in binary floating point, which can miss C's correctly rounded last
digit where that value lies within rounding error of a tie (``1.4470466085e-07`` came out as
``...608e-07``). :func:`settled_ties` therefore first replaces each value whose scaled
fraction lies within :data:`TIE_MARGIN` of one half by the double nearest to its correctly
rounded ``%.10g`` text (Python's, exact), which the compiled pass then writes unchanged;
there are few such values, so the Python calls cost nothing measurable. Integer columns are
written as integers and text columns (few distinct values, as a table's labels are) as they are.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from numba import njit

#: 10^k for k = 0 .. 308, the scale factors of the ten digits.
_POWERS = np.array([10.0 ** k for k in range(309)])
#: How close to a rounding tie [in units of the tenth digit] a scaled value must come for its
#: digits to be taken from Python's correctly rounded ``%.10g``: the scaling's rounding error
#: is below 1e-5 of a unit for every double (10^10 times a few ulps).
TIE_MARGIN = 1e-4


def settled_ties(values: np.ndarray) -> np.ndarray:
    """``values`` with every near-tie replaced by the double of its correct ``%.10g`` text.

    A value ``v`` whose ten-digit scaled form ``|v| 10^(9 - X)`` has a fractional part within
    :data:`TIE_MARGIN` of 0.5 becomes ``float("%.10g" % v)``: the same ten digits as C prints,
    now far from a tie, so the compiled rounding writes exactly those. Other values, NaN and
    infinities are returned as they are (the array is copied only if one changes).
    """
    finite = np.isfinite(values) & (values != 0.0)
    if not finite.any():
        return values
    magnitude = np.abs(values[finite])
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        exponent = np.floor(np.log10(magnitude))
        # subnormals scale to inf here (and give NaN below): they are never near a tie
        scaled = magnitude * np.power(10.0, 9.0 - exponent)
        near = np.abs(scaled - np.floor(scaled) - 0.5) < TIE_MARGIN
    if not near.any():
        return values
    out = values.copy()
    where = np.flatnonzero(finite)[near]
    out[where] = [float(f"{v:.10g}") for v in values[where]]
    return out


@njit(cache=True)
def _digits(buf, pos, m, count):
    """Write the ``count`` decimal digits of the integer ``m`` (leading zeros kept)."""
    for i in range(count - 1, -1, -1):
        buf[pos + i] = 48 + m % 10
        m //= 10
    return pos + count


@njit(cache=True)
def _write_g(buf, pos, v):
    """Append ``v`` formatted as ``%.10g`` at ``pos``; return the new position."""
    if math.isnan(v):
        return pos
    if v < 0 or (v == 0.0 and math.copysign(1.0, v) < 0):
        buf[pos] = 45  # '-'
        pos += 1
        v = -v
    if math.isinf(v):
        buf[pos], buf[pos + 1], buf[pos + 2] = 105, 110, 102  # 'inf'
        return pos + 3
    if v == 0.0:
        buf[pos] = 48
        return pos + 1
    x = math.floor(math.log10(v))
    for _ in range(3):  # log10 may be one off near powers of ten
        k = 9 - x
        if k > 300:  # subnormal scale: in two steps, each within range
            scaled = v * _POWERS[300] * _POWERS[k - 300]
        elif k >= 0:
            scaled = v * _POWERS[k]
        else:
            scaled = v / _POWERS[-k]
        m = int(np.rint(scaled))
        if m >= 10_000_000_000:
            x += 1
        elif m < 1_000_000_000:
            x -= 1
        else:
            break
    if m >= 10_000_000_000:  # rounded up to the next power of ten
        m, x = 1_000_000_000, x + 1
    digits = 10
    while digits > 1 and m % 10 == 0:
        m //= 10
        digits -= 1
    if -4 <= x < 10:
        if x >= 0:
            whole = x + 1
            if digits <= whole:
                pos = _digits(buf, pos, m, digits)
                for _ in range(whole - digits):
                    buf[pos] = 48
                    pos += 1
                return pos
            head = m // 10 ** (digits - whole)
            pos = _digits(buf, pos, head, whole)
            buf[pos] = 46  # '.'
            return _digits(buf, pos + 1, m - head * 10 ** (digits - whole), digits - whole)
        buf[pos], buf[pos + 1] = 48, 46  # '0.'
        pos += 2
        for _ in range(-x - 1):
            buf[pos] = 48
            pos += 1
        return _digits(buf, pos, m, digits)
    head = m // 10 ** (digits - 1)
    buf[pos] = 48 + head
    pos += 1
    if digits > 1:
        buf[pos] = 46
        pos = _digits(buf, pos + 1, m - head * 10 ** (digits - 1), digits - 1)
    buf[pos] = 101  # 'e'
    buf[pos + 1] = 45 if x < 0 else 43
    pos += 2
    e = -x if x < 0 else x
    return _digits(buf, pos, e, 2 if e < 100 else 3)


@njit(cache=True)
def _write_int(buf, pos, v):
    if v < 0:
        buf[pos] = 45
        pos += 1
        v = -v
    count = 1
    while v >= 10 ** count and count < 19:
        count += 1
    return _digits(buf, pos, v, count)


@njit(cache=True)
def _rows(kinds, index, floats, ints, codes, text, text_at, buf):
    """Write every row into ``buf``; return the bytes written.

    Column ``j`` is ``kinds[j]`` (0 float, 1 int, 2 text) of column ``index[j]`` of its
    kind's array; text ``c`` is ``text[text_at[c]:text_at[c + 1]]``.
    """
    pos = 0
    n = floats.shape[0] if floats.shape[1] else (ints.shape[0] if ints.shape[1]
                                                  else codes.shape[0])
    for i in range(n):
        for j in range(len(kinds)):
            if j:
                buf[pos] = 44  # ','
                pos += 1
            if kinds[j] == 0:
                pos = _write_g(buf, pos, floats[i, index[j]])
            elif kinds[j] == 1:
                pos = _write_int(buf, pos, ints[i, index[j]])
            else:
                c = codes[i, index[j]]
                for b in range(text_at[c], text_at[c + 1]):
                    buf[pos] = text[b]
                    pos += 1
        buf[pos] = 10  # '\n'
        pos += 1
    return pos


def _quoted(value: object) -> str:
    text = str(value)
    if any(ch in text for ch in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def csv_bytes(frame: pd.DataFrame) -> bytes:
    """The table as CSV text (header, no index), as ``frame.to_csv(float_format="%.10g")``.

    Columns may be floats, integers, booleans, or text/objects with few distinct values.
    """
    n = len(frame)
    kinds, index, floats, ints, codes, labels = [], [], [], [], [], {}
    for name in frame.columns:
        column = frame[name]
        if pd.api.types.is_bool_dtype(column):
            kinds.append(2)
            index.append(len(codes))
            codes.append(np.where(column.to_numpy(), labels.setdefault("True", len(labels)),
                                  labels.setdefault("False", len(labels))))
        elif pd.api.types.is_float_dtype(column):
            kinds.append(0)
            index.append(len(floats))
            floats.append(settled_ties(column.to_numpy(dtype=np.float64)))
        elif pd.api.types.is_integer_dtype(column):
            kinds.append(1)
            index.append(len(ints))
            ints.append(column.to_numpy(dtype=np.int64))
        else:
            values, uniques = pd.factorize(column, use_na_sentinel=False)
            kinds.append(2)
            index.append(len(codes))
            codes.append(np.array([labels.setdefault(_quoted("" if pd.isna(u) else u),
                                                     len(labels)) for u in uniques],
                                  dtype=np.int64)[values] if len(uniques) else
                         np.zeros(n, np.int64))
    table = list(labels)
    encoded = [t.encode() for t in table] or [b""]
    text = np.frombuffer(b"".join(encoded), dtype=np.uint8)
    text_at = np.concatenate([[0], np.cumsum([len(t) for t in encoded])]).astype(np.int64)
    widest = max((len(t) for t in encoded), default=0)
    size = n * (len(kinds) * max(widest, 26) + 1) + 1
    buf = np.empty(size, dtype=np.uint8)

    def stack(parts, dtype):
        return (np.ascontiguousarray(np.column_stack(parts), dtype=dtype) if parts
                else np.empty((n, 0), dtype=dtype))

    used = _rows(np.array(kinds, np.int64), np.array(index, np.int64),
                 stack(floats, np.float64), stack(ints, np.int64), stack(codes, np.int64),
                 text, text_at, buf) if n else 0
    header = ",".join(_quoted(c) for c in frame.columns) + "\n"
    return header.encode() + buf[:used].tobytes()
