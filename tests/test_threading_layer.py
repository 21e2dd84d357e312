"""numba's threading layer: TBB where the wheel is installed, workqueue otherwise, the
environment's choice first (:mod:`behavior_id.core.filters.threading_layer`)."""

from __future__ import annotations

import importlib.metadata
import os
import subprocess
import sys
import threading

import numba
import numpy as np
import pytest
from test_bank_kernels import random_bank

from behavior_id.core.filters import mmae_bank, threading_layer

#: Steps a threaded bank in a fresh interpreter and prints the layer numba launched.
LAUNCH = """
import numba
import numpy as np
from behavior_id.core.filters import mmae_bank
from behavior_id.core.tracking.bank_recipes import maneuver_models
mmae_bank.SOA_PARALLEL_TRACKS = 1
bank = mmae_bank.MMAEBank(maneuver_models(3.7, 150.0), 0.1, 1e-3 * np.eye(4),
                          2.5e-3 * np.eye(2), np.zeros(4), np.eye(4), n_tracks=8)
bank.kernel = "soa"
bank.step(np.zeros((8, 2)))
print(numba.threading_layer())
"""


def _tbb_installed() -> bool:
    try:
        importlib.metadata.distribution("tbb")
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


def _launched_layer(**env: str) -> str:
    environ = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    environ |= {"NUMBA_NUM_THREADS": "2"} | env
    done = subprocess.run([sys.executable, "-c", LAUNCH], env=environ, capture_output=True,
                          text=True, timeout=300, check=True)
    return done.stdout.strip().splitlines()[-1]


def test_a_threaded_step_runs_on_tbb_where_the_wheel_is_installed():
    assert _launched_layer() == ("tbb" if _tbb_installed() else "workqueue")


def test_the_environment_chooses_first():
    assert _launched_layer(NUMBA_THREADING_LAYER="workqueue") == "workqueue"


@pytest.mark.skipif(not _tbb_installed(), reason="no tbb wheel")
@pytest.mark.parametrize("asked", ["tbb", "default"])
def test_tbb_asked_for_in_the_environment_loads(asked):
    assert _launched_layer(NUMBA_THREADING_LAYER=asked) == "tbb"


def test_without_the_tbb_wheel_the_layer_is_workqueue(monkeypatch):
    def missing(name: str):
        raise importlib.metadata.PackageNotFoundError(name)

    monkeypatch.setattr(importlib.metadata, "files", missing)
    monkeypatch.delenv("NUMBA_THREADING_LAYER", raising=False)
    assert not threading_layer.load_tbb()
    monkeypatch.setattr(threading_layer.numba.config, "THREADING_LAYER", "default")
    assert threading_layer.choose() == "workqueue"


@pytest.mark.skipif(threading_layer.CHOSEN != "tbb", reason="workqueue is not thread-safe")
@pytest.mark.skipif(numba.get_num_threads() < 2, reason="one numba thread: nothing threaded")
@pytest.mark.parametrize("kernel", ["fused", "soa"])
def test_two_python_threads_step_threaded_banks_at_once(kernel, monkeypatch):
    """TBB takes concurrent launches (workqueue aborts the process); each bank's numbers are
    those of the same bank stepped alone."""
    monkeypatch.setattr(mmae_bank, "PARALLEL_TRACKS", 1)
    monkeypatch.setattr(mmae_bank, "SOA_PARALLEL_TRACKS", 1)

    def run(seed: int, out: list) -> None:
        bank = random_bank(np.random.default_rng(seed), 300, 0.0, kernel=kernel)
        for k in range(40):
            bank.step(np.full((300, 2), 0.1 * k))
        out.append(np.array(bank.x))

    alone = [[], []]
    for seed in (0, 1):
        run(seed, alone[seed])
    together = [[], []]
    threads = [threading.Thread(target=run, args=(seed, together[seed])) for seed in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
        assert not t.is_alive()
    for seed in (0, 1):
        np.testing.assert_array_equal(together[seed][0], alone[seed][0])
