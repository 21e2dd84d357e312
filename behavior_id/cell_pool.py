"""Run independent cells of a study in parallel, keep each finished one, and resume.

A *cell* is one unit of work (one episode, say) given as a picklable argument to a module-level
function that returns a JSON-serialisable row. :func:`run_cells` runs the cells that are not
kept yet:

* on a local :class:`~concurrent.futures.ProcessPoolExecutor` (the default, no server needed;
  one worker runs in this process), or
* on a Dask cluster through :mod:`dask.distributed` when a scheduler address is given.

Each finished cell is written at once, atomically, to ``<store>/<key>.json``, where the key
is a hash of everything that determines the cell (:func:`cell_key`, which includes the
package's source code and its libraries' versions). A run that is killed and restarted thus
skips its finished cells, and a code change starts afresh. Rows come back in the order of the
cells, whichever worker finished first, so the tables built from them do not depend on where
or in what order the cells ran.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from behavior_id.atomic_io import write_text
from behavior_id.config_loading import ConfigError

#: Libraries whose versions are part of every cell key.
KEYED_LIBRARIES = ("highway-env", "gymnasium", "numpy", "scipy", "numba")
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT_S = 10.0


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of the package's sources and of its libraries' versions."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        digest.update(path.read_bytes())
    for package in KEYED_LIBRARIES:
        digest.update(f"{package}={metadata.version(package)}".encode())
    return digest.hexdigest()


def cell_key(*parts: object) -> str:
    """A key for a cell: a hash of ``repr(parts)`` and of :func:`code_version`.

    Args:
        *parts: Everything that determines the cell (frozen dataclasses, numbers, strings).

    Returns:
        16 hex digits.
    """
    return hashlib.sha256(repr((code_version(), *parts)).encode()).hexdigest()[:16]


def _kept(path: Path) -> dict[str, Any] | None:
    return json.loads(path.read_text()) if path.is_file() else None


def run_cells(function: Callable[[Any], dict[str, Any]], cells: Sequence[Any],
              keys: Sequence[str], store: str | Path, *, workers: int = 1,
              scheduler: str | None = None, desc: str = "cells", unit: str = "cell",
              progress: bool = True) -> list[dict[str, Any]]:
    """Run every cell not yet kept in ``store``; return all rows in cell order.

    Args:
        function: A module-level function, ``row = function(cell)``.
        cells: The cells.
        keys: One unique key per cell (:func:`cell_key`); the file name it is kept under.
        store: Folder of the kept cells.
        workers: Local worker processes (ignored with ``scheduler``).
        scheduler: A Dask scheduler address (``tcp://HOST:PORT``), or ``None`` for the local
            pool.
        desc: Progress bar label.
        unit: Progress bar unit.
        progress: Show a progress bar (cells done, rate and ETA).

    Returns:
        One row per cell.

    Raises:
        ValueError: If ``keys`` do not match ``cells`` one to one, or ``workers`` < 1.
        ConfigError: If the Dask scheduler cannot be reached.
    """
    if len(keys) != len(cells) or len(set(keys)) != len(keys):
        raise ValueError(f"keys must be unique, one per cell; got {len(set(keys))} unique keys "
                         f"for {len(cells)} cells")
    if workers < 1:
        raise ValueError(f"workers must be >= 1; got {workers!r}")
    store = Path(store)
    paths = [store / f"{key}.json" for key in keys]
    rows = [_kept(path) for path in paths]
    todo = [i for i, row in enumerate(rows) if row is None]
    bar = tqdm(total=len(cells), initial=len(cells) - len(todo), desc=desc, unit=unit,
               disable=not progress, smoothing=0.1)

    def finish(i: int, row: dict[str, Any]) -> None:
        text = json.dumps(row, sort_keys=True)
        write_text(text, paths[i])  # at once: a killed run keeps its finished cells
        rows[i] = json.loads(text)  # a fresh row reads exactly as a kept one
        bar.update()

    try:
        if scheduler is not None:
            if todo:  # nothing to hand out: no need to reach the cluster
                _run_on_dask(function, cells, todo, scheduler, finish)
        elif workers == 1:
            for i in todo:
                finish(i, function(cells[i]))
        else:  # starts no process while nothing is submitted
            with ProcessPoolExecutor(workers) as pool:
                futures = {pool.submit(function, cells[i]): i for i in todo}
                for future in as_completed(futures):
                    finish(futures[future], future.result())
    finally:
        bar.close()
    return rows


def _run_on_dask(function: Callable[[Any], dict[str, Any]], cells: Sequence[Any],
                 todo: list[int], scheduler: str,
                 finish: Callable[[int, dict[str, Any]], None]) -> None:
    from distributed import Client
    from distributed import as_completed as dask_completed

    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as error:
        reason = str(error).splitlines()[0] if str(error) else type(error).__name__
        raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r}: {reason}"
                          ) from None
    try:
        futures = client.map(function, [cells[i] for i in todo], pure=False)
        index = {future.key: i for future, i in zip(futures, todo, strict=True)}
        for future in dask_completed(futures):
            finish(index[future.key], future.result())
    finally:
        client.close()
