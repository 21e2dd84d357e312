"""Broadcasting of leading batch axes, so that one flat compiled kernel serves any batch shape."""

from __future__ import annotations

import numpy as np

from behavior_id.core.argument_checks import show


def broadcast_flat(
    operands: dict[str, tuple[np.ndarray, tuple[int, ...]]],
) -> tuple[tuple[int, ...], dict[str, np.ndarray]]:
    """Broadcast the leading (batch) axes of several operands and flatten them to one axis.

    Args:
        operands: For each argument name, the array and its trailing core shape, e.g.
            ``{"x": (x, (4,)), "P": (P, (4, 4))}``.

    Returns:
        The broadcast batch shape and, per name, a C-contiguous float64 array of shape
        ``(prod(batch), *core)``.

    Raises:
        ValueError: If a trailing shape is wrong or the batch shapes do not broadcast.
    """
    batches = {}
    for name, (array, core) in operands.items():
        k = len(core)
        if array.ndim < k or array.shape[array.ndim - k:] != core:
            raise ValueError(f"{name} must have shape (..., {', '.join(map(str, core))}); "
                             f"got shape {array.shape}: {show(array)}")
        batches[name] = array.shape[: array.ndim - k]
    try:
        batch = np.broadcast_shapes(*batches.values())
    except ValueError as error:
        raise ValueError(f"batch shapes do not broadcast: {batches}") from error
    size = int(np.prod(batch, dtype=np.int64))
    flat = {
        name: np.ascontiguousarray(
            np.broadcast_to(array, batch + core).reshape((size, *core)), dtype=np.float64
        )
        for name, (array, core) in operands.items()
    }
    return batch, flat
