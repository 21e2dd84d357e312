"""``behavior-id sweep``: the grid, local and Dask runs giving the same bytes, resuming, errors.

The command runs as the user runs it: a separate process (``behavior-id sweep`` has no Dask
client of the test's), signals sent to real processes, a real ``dask scheduler`` and real
``dask worker`` processes on loopback.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from behavior_id.cli import main
from behavior_id.config.loading import ConfigError, load_toml
from behavior_id.runtime import cell_pool
from behavior_id.runtime.cell_pool import run_cells
from behavior_id.studies import planning, sweep

ROOT = Path(__file__).resolve().parents[1]
TABLES = ("cells.csv", "summary.csv")
ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
#: The cell keys hash the package's sources, which others may edit while a test runs: a test
#: that stops a sweep and resumes it freezes the hash in both processes.
FROZEN = "code version frozen for the test"
FROZEN_CLI = ("import sys; import behavior_id.runtime.cell_pool as pool; "
              f"pool.code_version = lambda: {FROZEN!r}; "
              "from behavior_id.cli import main; sys.exit(main(sys.argv[1:]))")

GRID = f"""
study = "sweep"
description = "two bank points, two policies, two seeds: 8 cells"
scenarios = ["{ROOT / 'scenarios' / 'cut_in_avoidable.toml'}"]
policies = ["mmae", "idle"]
seeds = 2
duration = 0.6
[bank]
variants = [["lane_target"], ["lane_target_imm"]]
"""


@pytest.fixture(autouse=True)
def _offscreen(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")


SIX = GRID.replace("seeds = 2", "seeds = 6")  # 24 cells


def grid_file(tmp_path: Path, text: str = GRID) -> Path:
    path = tmp_path / "grid.toml"
    path.write_text(text)
    return path


def behavior_id(*args: object, frozen: bool = False) -> list[str]:
    """The command line of ``behavior-id ARGS`` (``frozen``: with :data:`FROZEN` keys)."""
    head = ["-c", FROZEN_CLI] if frozen else ["-m", "behavior_id.cli"]
    return [sys.executable, *head, *map(str, args)]


def kept_cells(store: Path) -> list[Path]:
    return sorted(store.glob("*.json"))


def wait_for_cells(store: Path, n: int, proc: subprocess.Popen) -> None:
    """Until ``store`` holds ``n`` cells (the command must still be running)."""
    deadline = time.monotonic() + 300
    while len(kept_cells(store)) < n:
        assert proc.poll() is None, "the command ended before the test could stop it"
        assert time.monotonic() < deadline, "no cell kept in 300 s"
        time.sleep(0.05)


def alive_in_group(group: int) -> list[int]:
    """Processes of a process group that still run (zombies excluded)."""
    alive = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == group and fields[0] != "Z":
            alive.append(int(entry.name))
    return alive


@pytest.fixture(scope="module")
def six_fresh(tmp_path_factory) -> Path:
    """The tables of an uninterrupted run of the 24-cell grid."""
    folder = tmp_path_factory.mktemp("six")
    path = grid_file(folder, SIX)
    assert main(["sweep", str(path), "--out", str(folder / "fresh"), "--no-progress"]) == 0
    return folder / "fresh"


def count_runs(monkeypatch) -> list:
    """Count the cells that run in this process from now on."""
    calls = []
    original = sweep.run_cell
    monkeypatch.setattr(sweep, "run_cell", lambda cell: calls.append(cell) or original(cell))
    return calls


def study_of(path: Path) -> sweep.SweepStudy:
    return sweep.load(path, load_toml(path))


def test_the_grid_crosses_bank_points_policies_and_seeds_in_order(tmp_path):
    study = study_of(grid_file(tmp_path, GRID.replace("[bank]", "noise = ['white_5cm']\n[bank]")
                               + "weight_floor = [0.001, 0.01, 0.1]\n"))
    grid = sweep.cells(study, tmp_path, progress=False)
    assert len(grid) == 2 * 3 * 2 * 2
    first = dict(grid[0].tags)
    assert first == {"scenario": "cut_in_avoidable", "setting": "realistic",
                     "noise": "white_5cm", "bank.variants": '["lane_target"]',
                     "bank.weight_floor": 0.001}
    assert grid[0].episode.scenario.bank.weight_floor == 0.001
    assert grid[0].episode.scenario.bank.variants == ("lane_target",)
    assert grid[0].episode.scenario.duration == 0.6
    assert [(c.episode.policy, c.episode.seed) for c in grid[:4]] == [
        ("mmae", 0), ("mmae", 1), ("idle", 0), ("idle", 1)]
    assert dict(grid[4].tags)["bank.weight_floor"] == 0.01
    assert dict(grid[-1].tags)["bank.variants"] == '["lane_target_imm"]'


def test_one_and_two_local_workers_write_the_same_bytes_with_a_progress_bar(tmp_path, capsys):
    path = grid_file(tmp_path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "one"), "--workers", "1"]) == 0
    err = capsys.readouterr().err
    assert "8/8" in err
    assert re.search(r"\[\d\d:\d\d<\d\d:\d\d", err), err  # elapsed < ETA
    assert main(["sweep", str(path), "--out", str(tmp_path / "two"), "--workers", "2",
                 "--no-progress"]) == 0
    for name in TABLES:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()
    table = pd.read_csv(tmp_path / "one" / "cells.csv")
    assert len(table) == 8
    assert list(table.columns[:5]) == ["scenario", "setting", "noise", "bank.variants", "policy"]
    summary = pd.read_csv(tmp_path / "one" / "summary.csv")
    assert len(summary) == 4
    assert (summary["crash_rate_low"] <= summary["crash_rate"]).all()
    assert (summary["crash_rate"] <= summary["crash_rate_high"]).all()
    assert (tmp_path / "one" / "sweep.png").read_bytes()[:4] == b"\x89PNG"


def test_a_sweep_killed_mid_run_resumes_with_its_finished_cells(tmp_path, six_fresh,
                                                                monkeypatch):
    """SIGKILL a sweep after some cells, restart it: only the rest run, same bytes."""
    path = grid_file(tmp_path, SIX)
    out = tmp_path / "killed"
    proc = subprocess.Popen(behavior_id("sweep", path, "--out", out, "--no-progress",
                                        frozen=True), env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    store = out / ".sweep_cells"
    wait_for_cells(store, 3, proc)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = kept_cells(store)
    assert 3 <= len(kept) < 24, "the sweep should be killed mid-run"
    assert not list(out.glob("*.csv")), "no table before the sweep ends"
    assert not list(store.glob(".*.tmp")), "a killed write leaves no partial file"
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    monkeypatch.setattr(cell_pool, "code_version", lambda: FROZEN)
    calls = count_runs(monkeypatch)
    sweep.run(study_of(path), out, progress=False)
    assert len(calls) == 24 - len(kept)
    assert {p: p.stat().st_mtime_ns for p in kept} == stamps  # finished cells untouched
    for name in TABLES:
        assert (out / name).read_bytes() == (six_fresh / name).read_bytes()


@pytest.mark.parametrize("to", ["the process group", "the parent"])
def test_ctrl_c_stops_the_workers_keeps_every_finished_cell_and_says_how_to_resume(
        tmp_path, six_fresh, monkeypatch, to):
    """SIGINT to a sweep on 2 local workers, as a terminal's Ctrl-C sends it (to the group)
    or as ``kill -INT`` does (to the parent): exit 130 with one line, no worker left running,
    every finished cell kept, and the same command resumes to the same bytes."""
    path = grid_file(tmp_path, SIX)
    out = tmp_path / "stopped"
    proc = subprocess.Popen(behavior_id("sweep", path, "--out", out, "--workers", "2",
                                        "--no-progress", frozen=True),
                            env=ENV, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    store = out / ".sweep_cells"
    try:
        wait_for_cells(store, 2, proc)
        if to == "the parent":
            proc.send_signal(signal.SIGINT)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        left = alive_in_group(proc.pid)
    finally:
        if proc.poll() is None or alive_in_group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert not left, "the workers must stop with the parent"
    kept = kept_cells(store)
    assert 2 <= len(kept) < 24
    assert err.splitlines() == [f"behavior-id: interrupted: kept {len(kept)} of 24 cells in "
                                f"{store}/; run the same command again to resume"]
    assert not list(out.glob("*.csv")), "no table before the sweep ends"
    monkeypatch.setattr(cell_pool, "code_version", lambda: FROZEN)
    calls = count_runs(monkeypatch)
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1",
                 "--no-progress"]) == 0
    assert len(calls) == 24 - len(kept)  # every finished cell was kept
    for name in TABLES:
        assert (out / name).read_bytes() == (six_fresh / name).read_bytes()


BLOCKING = """
import sys, time
from behavior_id.runtime.cell_pool import run_cells

def cell(i):
    if i >= 2:
        time.sleep(3600)  # only a stop ends these
    return {"i": i}

try:
    run_cells(cell, list(range(6)), [f"c{i}" for i in range(6)], sys.argv[1], workers=2,
              progress=False)
except KeyboardInterrupt as stop:  # a CellsInterrupted
    print(getattr(stop, "kept", "?"), getattr(stop, "total", "?"))
    sys.exit(130)
"""


def test_ctrl_c_terminates_running_cells_instead_of_running_the_queue_out(tmp_path):
    """Two quick cells, then four that would each run for an hour: SIGINT to the group must
    end the run (before the fix, the workers ran every queued cell to its end)."""
    store = tmp_path / "cells"
    proc = subprocess.Popen([sys.executable, "-c", BLOCKING, str(store)], env=ENV,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        wait_for_cells(store, 2, proc)
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=60)
        left = alive_in_group(proc.pid)
    finally:
        if proc.poll() is None or alive_in_group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    assert out.split() == ["2", "6"] and not left
    assert [p.name for p in kept_cells(store)] == ["c0.json", "c1.json"]


def test_ctrl_c_in_a_single_process_is_one_line_with_code_130(tmp_path):
    path = grid_file(tmp_path, SIX)
    out = tmp_path / "one"
    proc = subprocess.Popen(behavior_id("sweep", path, "--out", out, "--workers", "1",
                                        "--no-progress", frozen=True), env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    wait_for_cells(out / ".sweep_cells", 2, proc)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    kept = kept_cells(out / ".sweep_cells")
    assert proc.returncode == 130
    assert "Traceback" not in err
    assert err.splitlines() == [f"behavior-id: interrupted: kept {len(kept)} of 24 cells in "
                                f"{out / '.sweep_cells'}/; run the same command again to "
                                "resume"]


def test_run_cells_keeps_rows_before_a_failure_and_rejects_bad_keys(tmp_path):
    def fails_at_two(cell: int) -> dict:
        if cell == 2:
            raise RuntimeError("boom")
        return {"cell": cell, "square": cell * cell}

    with pytest.raises(RuntimeError, match="boom"):
        run_cells(fails_at_two, [0, 1, 2, 3], ["a", "b", "c", "d"], tmp_path, progress=False)
    assert sorted(p.name for p in tmp_path.glob("*.json")) == ["a.json", "b.json"]
    rows = run_cells(lambda cell: {"cell": cell, "square": cell * cell}, [0, 1, 2, 3],
                     ["a", "b", "c", "d"], tmp_path, progress=False)
    assert rows == [{"cell": c, "square": c * c} for c in range(4)]
    with pytest.raises(ValueError, match="keys must be unique, one per cell; got 1 unique"):
        run_cells(fails_at_two, [0, 1], ["a", "a"], tmp_path, progress=False)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def dask_cluster(tmp_path):
    """A real ``dask scheduler`` and two ``dask worker`` processes on loopback.

    The workers run without a nanny, so that a test can SIGKILL a worker process itself.
    """
    distributed = pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = (tmp_path / "dask.log").open("w")
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=ENV, stdout=log,
                              stderr=log)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                 "--no-nanny", "--no-dashboard", "--memory-limit", "0",
                 "--local-directory", str(tmp_path / "dask-worker")],
                env=ENV, stdout=log, stderr=log, cwd=tmp_path))
        client = distributed.Client(address, timeout=60)
        client.wait_for_workers(2, timeout=120)
        yield address, client
        client.close()
    finally:
        for proc in reversed(procs):
            proc.terminate()
        for proc in reversed(procs):
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
        log.close()


def test_a_sweep_on_a_dask_cluster_writes_the_same_bytes_as_the_local_pool(tmp_path,
                                                                          dask_cluster):
    """``behavior-id sweep --scheduler`` in its own process, which has no default client
    (before the fix: ``ValueError: No clients found``)."""
    address, client = dask_cluster
    path = grid_file(tmp_path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "local"), "--no-progress"]) == 0
    done = subprocess.run(behavior_id("sweep", path, "--out", tmp_path / "dask", "--scheduler",
                                      address, "--no-progress"), env=ENV, capture_output=True,
                          text=True, check=False)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"wrote {tmp_path / 'dask'}/"
    for name in TABLES:
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "dask" / name).read_bytes()
    assert len(kept_cells(tmp_path / "dask" / ".sweep_cells")) == 8
    assert len(client.scheduler_info()["workers"]) == 2


def test_a_dask_worker_killed_mid_sweep_has_its_cells_rescheduled(tmp_path, dask_cluster,
                                                                 six_fresh):
    address, client = dask_cluster
    pids = client.run(os.getpid)  # worker address -> its process
    path = grid_file(tmp_path, SIX)
    out = tmp_path / "dask"
    proc = subprocess.Popen(behavior_id("sweep", path, "--out", out, "--scheduler", address,
                                        "--no-progress"), env=ENV, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    wait_for_cells(out / ".sweep_cells", 3, proc)
    busy = [worker for worker, tasks in client.processing().items() if tasks]
    assert busy, "some worker must hold cells when it is killed"
    os.kill(pids[busy[0]], signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert busy[0] not in client.scheduler_info()["workers"]
    assert len(kept_cells(out / ".sweep_cells")) == 24
    for name in TABLES:
        assert (out / name).read_bytes() == (six_fresh / name).read_bytes()


def test_an_unreachable_scheduler_is_a_one_line_error(tmp_path, capsys):
    path = grid_file(tmp_path)
    address = f"tcp://127.0.0.1:{_free_port()}"
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler", address,
                 "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at '{address}'" in err
    assert err.count("\n") == 1


@pytest.mark.parametrize(("edit", "match"), [
    (("seeds = 2", "sedes = 2"), "unknown key 'sedes'"),
    (("seeds = 2", "seeds = 'two'"), "seeds = 'two': expected int"),
    (("seeds = 2", "seeds = 0"), "seeds and workers must be >= 1; got 0"),
    (("policies = [\"mmae\", \"idle\"]", "policies = [\"mmae\", \"sleepy\"]"),
     "policies must be some of"),
    (("variants = [", "weight_floor = 0.01\nvariants = ["),
     "bank.weight_floor must be a non-empty list of values to sweep; got 0.01"),
    (("variants = [", "wieght_floor = [0.01]\nvariants = ["), "bank: unknown key 'wieght_floor'"),
    (("variants = [", "weight_floor = [0.5]\nvariants = ["), "weight_floor must be in [0, 1/3)"),
    (("variants = [", "weight_floor = ['high']\nvariants = ["),
     "bank.weight_floor = 'high': expected float"),
    (("duration = 0.6", "duration = 0.6\nnoise = ['loud']"), "no noise level 'loud'"),
    (("cut_in_avoidable.toml", "no_such_scenario.toml"), "no_such_scenario.toml: no such file"),
    (("study = \"sweep\"", "study = \"sweeep\""), "study = 'sweeep' is not a known study"),
])
def test_bad_sweep_files_are_one_line_errors_with_exit_code_2(tmp_path, capsys, edit, match):
    path = grid_file(tmp_path, GRID.replace(*edit))
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert match in err, err
    assert err.count("\n") == 1
    assert not (tmp_path / "o" / "cells.csv").exists()


@pytest.mark.parametrize(("argv", "match"), [
    (["sweep", "missing.toml"], "missing.toml: no such file"),
    (["sweep", "{scenario}"], "sweep takes a file with study = \"sweep\""),
])
def test_bad_sweep_files_on_the_command_line_exit_with_code_2(tmp_path, capsys, argv, match):
    argv = [a.format(scenario=ROOT / "scenarios" / "merge.toml") for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert match in err, err
    assert err.count("\n") == 1


@pytest.mark.parametrize(("extra", "match"), [
    (["--scheduler", "127.0.0.1:8786"], "expected tcp://HOST:PORT, got '127.0.0.1:8786'"),
    (["--workers", "0"], "expected a positive integer, got '0'"),
    (["--seeds", "-1"], "expected a positive integer, got '-1'"),
])
def test_bad_sweep_options_exit_with_code_2_naming_the_value(tmp_path, capsys, extra, match):
    with pytest.raises(SystemExit) as exit_info:
        main(["sweep", str(grid_file(tmp_path)), *extra])
    assert exit_info.value.code == 2
    assert match in capsys.readouterr().err


def test_the_shipped_sweep_files_load():
    for path in sorted((ROOT / "experiments").glob("*.toml")):
        data = load_toml(path)
        if data.get("study") == "sweep":
            study = sweep.load(path, data)
            assert all(Path(s).is_file() for s in study.scenarios)
            assert set(study.policies) <= set(planning.POLICIES)


def test_config_error_is_raised_for_a_setting_not_in_the_scenario(tmp_path):
    study = study_of(grid_file(tmp_path, GRID.replace("duration = 0.6",
                                                      "settings = ['glacial']")))
    with pytest.raises(ConfigError, match="no setting 'glacial' \\(known: \\['realistic'\\]\\)"):
        sweep.cells(study, tmp_path, progress=False)


def test_the_cell_keys_hash_every_source_file_of_the_package():
    """A change anywhere in the package (a model, the planner) starts its cells afresh.

    The keys once hashed only ``runtime/``, the folder ``cell_pool`` sits in, so an edited
    model reused the cells of the model before it.
    """
    package = ROOT / "behavior_id"
    hashed = {path.relative_to(package).as_posix() for path in cell_pool.source_files()}
    assert hashed == {path.relative_to(package).as_posix() for path in package.rglob("*.py")}
    assert {"core/filters/kalman.py", "core/risk/risk_aware_planner.py",
            "studies/planning.py", "adapters/highway/planner_env.py"} <= hashed
