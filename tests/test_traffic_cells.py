"""``behavior-id run SCENARIO --workers N``: the same bytes as one worker, Ctrl-C stops it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from behavior_id.cli import main

ENV = {**os.environ, "SDL_VIDEODRIVER": "dummy"}

# three seeds over two workers, two noise levels, two variants, a risk observer (the ego)
SCENARIO = """
scenario = "tiny_parallel"
env = "highway-v0"
seeds = 3
duration = 4.0
tracks_seeds = 2
[env_config]
vehicles_count = 15
[[lane_change]]
name = "fast"
tau_lateral = 0.6
tau_heading = 0.2
[[lane_change]]
name = "slow"
tau_lateral = 1.2
tau_heading = 0.4
[[noise]]
name = "white_5cm"
white_std = 0.05
[[noise]]
name = "white_20cm"
white_std = 0.2
[bank]
length = 25.0
stiffness = 1.7
damping = 2.3
variants = ["floor", "lane_target"]
"""


def behavior_id(*args: object) -> list[str]:
    return [sys.executable, "-m", "behavior_id.cli", *map(str, args)]


def test_two_workers_write_the_same_tables_as_one(tmp_path):
    path = tmp_path / "tiny_parallel.toml"
    path.write_text(SCENARIO)
    assert main(["run", str(path), "--out", str(tmp_path / "one"), "--no-progress"]) == 0
    done = subprocess.run(behavior_id("run", path, "--out", tmp_path / "two", "--workers", "2",
                                      "--no-progress"), env=ENV, capture_output=True, text=True,
                          check=False)
    assert done.returncode == 0, done.stderr
    tables = sorted(p.name for p in (tmp_path / "one").iterdir()
                    if p.suffix in (".csv", ".md"))
    assert {"events.csv", "summary.csv", "tracks.csv", "risk_events.csv",
            "risk_map.csv"} <= set(tables)
    assert tables == sorted(p.name for p in (tmp_path / "two").iterdir()
                            if p.suffix in (".csv", ".md"))
    for name in tables:
        assert (tmp_path / "one" / name).read_bytes() == (tmp_path / "two" / name).read_bytes()


def test_workers_are_refused_for_an_experiment_file(capsys):
    stage1 = Path(__file__).resolve().parents[1] / "experiments" / "paper_stage1.toml"
    assert main(["run", str(stage1), "--workers", "2", "--out", "/tmp/unused"]) == 2
    err = capsys.readouterr().err
    assert "--workers applies to scenario files" in err and err.count("\n") == 1


def test_ctrl_c_on_a_parallel_traffic_run_stops_its_workers(tmp_path):
    path = tmp_path / "tiny_parallel.toml"
    path.write_text(SCENARIO.replace("seeds = 3", "seeds = 40").replace("duration = 4.0",
                                                                        "duration = 20.0"))
    out = tmp_path / "stopped"
    proc = subprocess.Popen(behavior_id("run", path, "--out", out, "--workers", "2"), env=ENV,
                            start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        # the progress bar of the parallel cells appears once the workers have started
        seen = ""
        while "episode/s]" not in seen:  # the whole first line of the bar
            char = proc.stderr.read(1)
            assert char, "the run ended before the test could stop it"
            seen += char
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
        err = seen + err
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130
    assert err.splitlines()[-1] == ("behavior-id: interrupted: run keeps no partial results "
                                    "(its files are written at the end, each one whole); run "
                                    "the same command again to start over")
    assert "Traceback" not in err
    assert not list(out.glob("*.csv"))


@pytest.fixture(autouse=True)
def _offscreen(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
