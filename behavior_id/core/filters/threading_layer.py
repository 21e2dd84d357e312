"""numba's threading layer for the banks' threaded kernels: TBB where it loads, else workqueue.

numba picks its layer at the first threaded launch (``numba.get_num_threads()`` is one), so
this module sets it on import, and the kernels' modules import it. ``NUMBA_THREADING_LAYER``,
if set, wins. The choice is made in ``numba.config``, not in the environment (which child
processes would inherit); numba rereads its configuration from the environment when a
``NUMBA_*`` variable changes in the process before the first launch, and then takes its own
choice, which is TBB too where it loaded.

Why not numba's own choice (TBB if it loads, else OpenMP): GNU OpenMP kills a child forked
after its parent used it ("fork() called from a process already using GNU OpenMP"), and the
sweep's process pool forks its workers.

Why TBB over workqueue where both load: workqueue's workers and its waiting caller poll with
naps, so on two cores three threads take turns. The soa step of 10 000 tracks on two threads
ran 0.77-1.14 times its speed on one with workqueue, 1.44-2.07 times with TBB (the
benchmark's interleaved timing, twelve runs each, in alternating processes;
``docs/performance.md``). TBB is also safe from several Python threads at once, which
workqueue is not (two threads in threaded kernels abort the process), and numba joins its
TBB workers before a ``fork()``.

The ``tbb`` wheel from PyPI puts ``libtbb.so.12`` in ``<prefix>/lib``, on no loader path, so
numba's ``tbbpool`` extension fails to load it; :func:`load_tbb` loads it by its full path
first, after which the dynamic loader resolves ``tbbpool``'s dependency by its soname.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import os

import numba

#: The soname numba's ``tbbpool`` extension links against (oneTBB 2021 and later).
TBB_SONAME = "libtbb.so.12"


def load_tbb() -> bool:
    """Load the ``tbb`` wheel's TBB library and numba's TBB pool; False where either fails."""
    try:
        files = importlib.metadata.files("tbb") or []
    except importlib.metadata.PackageNotFoundError:
        return False
    library = next((f for f in files if f.name == TBB_SONAME), None)
    if library is None:
        return False
    try:
        ctypes.CDLL(str(library.locate()), mode=ctypes.RTLD_GLOBAL)
        from numba.np.ufunc import tbbpool  # noqa: F401 - it loads, with its dependency
    except (OSError, ImportError):
        return False
    return True


def choose() -> str:
    """Set ``numba.config.THREADING_LAYER`` (unless the environment set it); return it.

    TBB is loaded either way, so that ``NUMBA_THREADING_LAYER=tbb`` (or numba's own choice,
    ``default``, ``safe`` ...) finds it too.
    """
    tbb = load_tbb()
    if "NUMBA_THREADING_LAYER" not in os.environ:
        numba.config.THREADING_LAYER = "tbb" if tbb else "workqueue"
    return numba.config.THREADING_LAYER


CHOSEN = choose()
