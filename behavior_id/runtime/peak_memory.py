"""Peak resident memory of a piece of work, measured in a fresh process.

A process's peak resident set size only grows during its life, so each measurement runs in a
new process (``multiprocessing``'s ``spawn`` start method): the peak it reports is that work's,
plus the interpreter and the modules it imports, which :func:`baseline_mib` measures alone.
The peak is ``VmHWM`` of ``/proc/self/status``, the high-water mark of the process's own
memory map: ``getrusage``'s ``ru_maxrss`` also keeps the peak of the process that forked it
before the ``exec``, so a child of a large parent would report the parent's size.
"""

from __future__ import annotations

import multiprocessing
import resource
from collections.abc import Callable
from typing import Any


def resident_mib() -> tuple[float, float]:
    """Current and peak resident memory of this process [MiB]: ``VmRSS`` and ``VmHWM`` (Linux)."""
    fields = {}
    with open("/proc/self/status") as handle:
        for line in handle:
            name, _, value = line.partition(":")
            if name in ("VmRSS", "VmHWM"):
                fields[name] = int(value.split()[0]) / 1024  # kB
    return fields["VmRSS"], fields["VmHWM"]


def _measure(function: Callable[..., Any], args: tuple[Any, ...], pipe: Any) -> None:
    try:
        function(*args)
        children = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # KiB
        pipe.send((resident_mib()[1], children))
    except BaseException as error:
        pipe.send(error)
        raise


def peak_rss_mib(function: Callable[..., Any], *args: Any, children: bool = False
                 ) -> float | tuple[float, float]:
    """Peak resident memory [MiB] of a fresh process that runs ``function(*args)``.

    Args:
        function: A module-level (picklable) function.
        *args: Its (picklable) arguments.
        children: Also return the largest peak of the processes it started and waited for
            (NaN if none).

    Returns:
        The process's peak resident set size [MiB], and with ``children`` that of its largest
        child.

    Raises:
        Exception: Whatever ``function`` raised.
    """
    context = multiprocessing.get_context("spawn")
    receive, send = context.Pipe(duplex=False)
    # not a Pool: its daemonic workers may not start processes of their own
    process = context.Process(target=_measure, args=(function, args, send))
    process.start()
    result = receive.recv()
    process.join()
    if isinstance(result, BaseException):
        raise result
    own, child = result
    return (own, child if child > 0 else float("nan")) if children else own


def baseline_mib(module: str) -> float:
    """Peak resident memory [MiB] of a fresh process that only imports ``module``."""
    import importlib

    return peak_rss_mib(importlib.import_module, module)
