"""Argument checks shared by the pure core: shapes, finiteness and covariance validity.

Every check raises ``ValueError`` with a one-line message that names the argument and shows
its offending value, so a bad input is never silently turned into a wrong result.
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import numpy as np

#: Relative tolerance for the symmetry and positive semi-definiteness checks.
COVARIANCE_RTOL = 1e-9


def show(value: object) -> str:
    """Render a value on one line, shortened when it is large.

    Args:
        value: Any value, usually an array.

    Returns:
        A single-line representation.
    """
    if isinstance(value, np.ndarray):
        text = np.array2string(value, threshold=16, precision=6, max_line_width=10_000)
        return " ".join(text.split())
    return repr(value)


def float_array(name: str, value: object, shapes: Sequence[tuple[int, ...]]) -> np.ndarray:
    """Convert ``value`` to a float64 array and check that its shape is one of ``shapes``.

    A ``-1`` in an allowed shape matches any length.

    Args:
        name: Argument name, used in the error message.
        value: The value to convert.
        shapes: Allowed shapes.

    Returns:
        The value as a float64 array.

    Raises:
        ValueError: If the value is not numeric or its shape is not allowed.
    """
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be numeric; got {show(value)}") from error
    for shape in shapes:
        if len(shape) != array.ndim:
            continue
        if all(s in (-1, a) for s, a in zip(shape, array.shape, strict=True)):
            return array
    allowed = " or ".join(str(s).replace("-1", "n") for s in shapes)
    raise ValueError(f"{name} must have shape {allowed}; got shape {array.shape}: {show(array)}")


def finite(name: str, array: np.ndarray) -> np.ndarray:
    """Check that every entry of ``array`` is finite.

    Args:
        name: Argument name, used in the error message.
        array: The array to check.

    Returns:
        The array, unchanged.

    Raises:
        ValueError: If any entry is NaN or infinite.
    """
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be finite; got {show(array)}")
    return array


def real_number(name: str, value: object) -> float:
    """Check that ``value`` is a finite real number (Python or numpy scalar, not a bool).

    Args:
        name: Argument name, used in the error message.
        value: The value to check.

    Returns:
        The value as a float.

    Raises:
        ValueError: If the value is not a finite real number.
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real) \
            or not np.isfinite(float(value)):
        raise ValueError(f"{name} must be a finite number; got {value!r}")
    return float(value)


def positive_scalar(name: str, value: object) -> float:
    """Check that ``value`` is a finite real number greater than zero; see :func:`real_number`.

    Raises:
        ValueError: If the value is not a finite number > 0.
    """
    if isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_) \
            and np.isfinite(float(value)) and float(value) > 0.0:
        return float(value)
    raise ValueError(f"{name} must be a finite number > 0; got {value!r}")


def covariance(name: str, array: np.ndarray, *, definite: bool = False) -> np.ndarray:
    """Check that each matrix in ``array`` (shape ``(..., d, d)``) is a valid covariance.

    A valid covariance is finite, symmetric and positive semi-definite (positive definite when
    ``definite`` is set), each to a relative tolerance of :data:`COVARIANCE_RTOL`.

    Args:
        name: Argument name, used in the error message.
        array: The matrices to check.
        definite: Require strictly positive eigenvalues.

    Returns:
        The array, unchanged.

    Raises:
        ValueError: If a matrix is not finite, not symmetric or not positive (semi-)definite.
    """
    finite(name, array)
    scale = max(1.0, float(np.max(np.abs(array), initial=0.0)))
    asymmetry = float(np.max(np.abs(array - np.swapaxes(array, -1, -2)), initial=0.0))
    if asymmetry > COVARIANCE_RTOL * scale:
        raise ValueError(f"{name} must be symmetric (max |A - A^T| = {asymmetry:.3g}); "
                         f"got {show(array)}")
    smallest = float(np.min(np.linalg.eigvalsh(array), initial=np.inf))
    if definite and smallest <= 0.0:
        raise ValueError(f"{name} must be positive definite (smallest eigenvalue "
                         f"{smallest:.3g}); got {show(array)}")
    if smallest < -COVARIANCE_RTOL * scale:
        raise ValueError(f"{name} must be positive semi-definite (smallest eigenvalue "
                         f"{smallest:.3g}); got {show(array)}")
    return array
