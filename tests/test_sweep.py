"""``behavior-id sweep``: the grid, local and Dask runs giving the same bytes, resuming, errors."""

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

from behavior_id.cell_pool import run_cells
from behavior_id.cli import main
from behavior_id.config_loading import ConfigError, load_toml
from behavior_id.studies import planning, sweep

ROOT = Path(__file__).resolve().parents[1]
TABLES = ("cells.csv", "summary.csv")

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


def grid_file(tmp_path: Path, text: str = GRID) -> Path:
    path = tmp_path / "grid.toml"
    path.write_text(text)
    return path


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


def test_a_sweep_killed_mid_run_resumes_with_its_finished_cells(tmp_path):
    """SIGKILL a sweep after some cells, restart it: only the rest run, same bytes."""
    path = grid_file(tmp_path, GRID.replace("seeds = 2", "seeds = 6"))
    fresh = tmp_path / "fresh"
    assert main(["sweep", str(path), "--out", str(fresh), "--no-progress"]) == 0
    out = tmp_path / "killed"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    proc = subprocess.Popen([sys.executable, "-m", "behavior_id.cli", "sweep", str(path),
                             "--out", str(out), "--no-progress"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    store = out / ".sweep_cells"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and len(list(store.glob("*.json"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = sorted(store.glob("*.json"))
    assert 3 <= len(kept) < 24, "the sweep should be killed mid-run"
    assert not list(out.glob("*.csv")), "no table before the sweep ends"
    assert not list(store.glob(".*.tmp")), "a killed write leaves no partial file"
    stamps = {p: p.stat().st_mtime_ns for p in kept}
    calls = []
    study = study_of(path)
    original = sweep.run_cell
    try:
        sweep.run_cell = lambda cell: calls.append(cell) or original(cell)
        sweep.run(study, out, progress=False)
    finally:
        sweep.run_cell = original
    assert len(calls) == 24 - len(kept)
    assert {p: p.stat().st_mtime_ns for p in kept} == stamps  # finished cells untouched
    for name in TABLES:
        assert (out / name).read_bytes() == (fresh / name).read_bytes()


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
    """A real ``dask scheduler`` and two ``dask worker`` processes on loopback."""
    distributed = pytest.importorskip("distributed")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy"}
    log = (tmp_path / "dask.log").open("w")
    procs = [subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                               "--port", str(port), "--no-dashboard"], env=env, stdout=log,
                              stderr=log)]
    try:
        for _ in range(2):
            procs.append(subprocess.Popen(
                [sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--memory-limit", "0",
                 "--local-directory", str(tmp_path / "dask-worker")],
                env=env, stdout=log, stderr=log, cwd=tmp_path))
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
    address, client = dask_cluster
    path = grid_file(tmp_path)
    assert main(["sweep", str(path), "--out", str(tmp_path / "local"), "--no-progress"]) == 0
    assert main(["sweep", str(path), "--out", str(tmp_path / "dask"), "--scheduler", address,
                 "--no-progress"]) == 0
    for name in TABLES:
        assert (tmp_path / "local" / name).read_bytes() == (tmp_path / "dask" / name).read_bytes()
    assert len(list((tmp_path / "dask" / ".sweep_cells").glob("*.json"))) == 8
    assert len(client.scheduler_info()["workers"]) == 2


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
