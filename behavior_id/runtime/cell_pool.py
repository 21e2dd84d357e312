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

Ctrl-C (SIGINT to the parent, or to its whole process group as a terminal sends it) stops the
run at once: the local workers ignore SIGINT and are terminated by the parent, cells not
started are cancelled (on a Dask cluster too), every cell finished by then is kept, and
:class:`CellsInterrupted` says how many; running the same command again resumes.
"""

from __future__ import annotations

import functools
import hashlib
import json
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path
from typing import Any

from tqdm import tqdm

from behavior_id.config.loading import ConfigError
from behavior_id.runtime.atomic_io import write_text

#: Libraries whose versions are part of every cell key.
KEYED_LIBRARIES = ("highway-env", "gymnasium", "numpy", "scipy", "numba")
#: Seconds to wait for a Dask scheduler to answer.
CONNECT_TIMEOUT_S = 10.0
#: Seconds to wait for a terminated local worker to exit.
STOP_TIMEOUT_S = 10.0


class CellsInterrupted(KeyboardInterrupt):
    """Ctrl-C stopped :func:`run_cells`; every cell finished by then is kept in ``store``.

    Attributes:
        kept: Cells kept in ``store`` (from before this run and from it).
        total: Cells of the run.
        store: Folder of the kept cells.
    """

    def __init__(self, kept: int, total: int, store: Path) -> None:
        super().__init__(f"kept {kept} of {total} cells in {store}/")
        self.kept, self.total, self.store = kept, total, store


#: The package's folder (``behavior_id/``), every ``.py`` file under which is keyed.
PACKAGE = Path(__file__).resolve().parents[1]


def source_files() -> list[Path]:
    """Every ``.py`` file of the package in a fixed order: what :func:`code_version` hashes."""
    return sorted(PACKAGE.rglob("*.py"))


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """A hash of the package's sources (each with its path) and its libraries' versions."""
    digest = hashlib.sha256()
    for path in source_files():  # each part after its length: no two trees hash alike
        for part in (path.relative_to(PACKAGE).as_posix().encode(), path.read_bytes()):
            digest.update(len(part).to_bytes(8, "little") + part)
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
        CellsInterrupted: On Ctrl-C, once the workers have stopped and every finished cell
            is kept.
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
    bar = progress_bar(total=len(cells), initial=len(cells) - len(todo), desc=desc, unit=unit,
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
        elif todo:  # starts no process while nothing is submitted
            with local_pool(workers) as pool:
                futures = {pool.submit(function, cells[i]): i for i in todo}
                try:
                    for future in as_completed(futures):
                        finish(futures[future], future.result())
                except BaseException:  # then local_pool cancels the rest, stops the workers
                    _keep_finished(futures, rows, finish)
                    raise
    except KeyboardInterrupt:
        raise CellsInterrupted(sum(row is not None for row in rows), len(cells), store
                               ) from None
    finally:
        bar.close()
    return rows


def _keep_finished(futures: dict[Future, int], rows: list[Any],
                   finish: Callable[[int, dict[str, Any]], None]) -> None:
    """Keep the cells that finished but were not kept yet (after an interrupt or a failure)."""
    for future, i in futures.items():
        if (rows[i] is None and future.done() and not future.cancelled()
                and future.exception() is None):
            finish(i, future.result())


def _ignore_sigint() -> None:
    """A local worker's initializer: Ctrl-C is the parent's to handle (it stops the workers)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _started() -> None:
    """Nothing: submitted once so that every worker process is made at once."""


@contextmanager
def _sigint_held_back(then_raise: bool = True) -> Iterator[None]:
    """Hold Ctrl-C back during the block, then raise it (``then_raise``) or drop it.

    While the workers are forked: a KeyboardInterrupt raised while ``fork`` runs its handlers
    (logging's, for one) is swallowed as "Exception ignored", and the run would go on; here
    the signal only sets a flag, and KeyboardInterrupt is raised once the workers exist.
    While they are stopped: a second Ctrl-C must not leave them running.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda number, _frame: caught.append(number))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if caught and then_raise:
        raise KeyboardInterrupt


def progress_bar(**options: Any) -> tqdm:
    """A tqdm bar (``options`` as tqdm's) that a Ctrl-C cannot leave half made.

    tqdm draws the bar inside its constructor; a Ctrl-C that lands after the drawing and
    before the constructor returns would leave a bar that nobody closes, so the interrupt's
    one-line message would be printed on the bar's line. Here the interrupt is held back while
    the bar is made, and raised once it is closed (its line ended).
    """
    bar = None
    try:
        with _sigint_held_back():
            bar = tqdm(**options)
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise
    return bar


@contextmanager
def local_pool(workers: int) -> Iterator[ProcessPoolExecutor]:
    """A process pool whose workers ignore SIGINT and stop at once if the block raises.

    On leaving normally, the pool shuts down as usual (its work is done). On any exception,
    KeyboardInterrupt included, cells not started are cancelled and the workers are
    terminated, instead of running the queue to its end as ``ProcessPoolExecutor``'s own
    ``with`` block does.

    Args:
        workers: Worker processes.

    Yields:
        The pool.
    """
    pool = ProcessPoolExecutor(workers, initializer=_ignore_sigint)
    try:
        with _sigint_held_back():
            pool.submit(_started).result()  # forks every worker now
        yield pool
    except BaseException:
        with _sigint_held_back(then_raise=False):  # the first Ctrl-C is being handled
            _terminate(pool)
        raise
    pool.shutdown(wait=True)


def _terminate(pool: ProcessPoolExecutor) -> None:
    # ProcessPoolExecutor has no public way to stop running work before Python 3.14
    # (terminate_workers); its process table and manager thread are private
    stop = getattr(pool, "terminate_workers", None)
    if stop is not None:
        stop()
        return
    processes = list((getattr(pool, "_processes", None) or {}).values())
    manager = getattr(pool, "_executor_manager_thread", None)
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    for process in processes:
        process.join(STOP_TIMEOUT_S)
        if process.is_alive():
            process.kill()
            process.join()
    if manager is not None:
        manager.join(STOP_TIMEOUT_S)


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
        done = set()
        # the client is not the default one: as_completed needs its event loop
        try:
            for future in dask_completed(futures, loop=client.loop):
                finish(index[future.key], future.result())
                done.add(future.key)
        except BaseException:
            pending = [f for f in futures if f.key not in done and f.status != "finished"]
            client.cancel(pending)
            for future in futures:  # finished on the cluster but not kept yet
                if future.key not in done and future.status == "finished":
                    finish(index[future.key], future.result())
            raise
    finally:
        client.close()
