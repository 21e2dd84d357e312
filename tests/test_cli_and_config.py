"""Bad experiment files and arguments: one-line errors naming the problem, exit code 2."""

import subprocess
import sys
from pathlib import Path

import pytest

from behavior_id.cli import main

ROOT = Path(__file__).resolve().parents[1]
STAGE1 = ROOT / "experiments" / "paper_stage1.toml"

MINIMAL = """
study = "paper_stage1"
seeds = 2
duration = 1.0
[[cases]]
name = "baseline"
Q = 1e-3
R = 2.5e-3
P0 = 1e-6
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "study.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (MINIMAL.replace("seeds = 2", "sedes = 2"), "unknown key 'sedes'"),
        (MINIMAL.replace("seeds = 2", "seeds = 'two'"), "seeds = 'two': expected int"),
        (MINIMAL.replace("seeds = 2", "seeds = 0"), "seeds must be >= 1; got 0"),
        (MINIMAL.replace("Q = 1e-3", "Q = -1.0"), "Q must be a number >= 0"),
        (MINIMAL.replace("Q = 1e-3", "Q = [1.0, 2.0]"), "Q must be a number >= 0 or a list of 4"),
        (MINIMAL.replace("R = 2.5e-3", "R = 0.0"), "R must be > 0"),
        (MINIMAL.replace("P0 = 1e-6", "P0 = 1e-6\ncolour = 'red'"),
         "study.toml: cases[0]: unknown key 'colour'"),
        (MINIMAL.replace('name = "baseline"\n', ""), "missing key 'name'"),
        (MINIMAL.replace('study = "paper_stage1"', 'study = "paper_stage9"'),
         "study = 'paper_stage9' is not a known study"),
        ("jacobian_form = 'guessed'\n" + MINIMAL, "jacobian_form must be one of"),
        ("maneuvers = ['left', 'u-turn']\n" + MINIMAL, "unknown maneuver 'u-turn'"),
        ("duration = 1.05\n" + MINIMAL, "invalid TOML"),
        (MINIMAL.replace("Q = 1e-3", "Q = true"), "cases[0].Q = True: expected"),
        ("study = ", "invalid TOML"),
    ],
)
def test_bad_file_gives_one_line_error_and_exit_2(tmp_path, capsys, text, expected):
    code = main(["run", str(write(tmp_path, text)), "--out", str(tmp_path / "out"),
                 "--no-progress"])
    err = capsys.readouterr().err
    assert code == 2
    assert expected in err
    assert err.startswith("behavior-id: error: ")
    assert err.count("\n") == 1  # one line
    assert not (tmp_path / "out").exists()


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "nope.toml: no such file" in capsys.readouterr().err


def test_duration_not_whole_steps(tmp_path, capsys):
    path = write(tmp_path, MINIMAL.replace("duration = 1.0", "duration = 1.05"))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "not a whole number of steps" in capsys.readouterr().err


def test_console_script_has_no_traceback(tmp_path):
    path = write(tmp_path, MINIMAL.replace("seeds = 2", "sedes = 2"))
    done = subprocess.run([sys.executable, "-m", "behavior_id.cli", "run", str(path)],
                          capture_output=True, text=True, check=False)
    assert done.returncode == 2
    assert "Traceback" not in done.stderr
    assert done.stderr.strip().splitlines() == [done.stderr.strip()]


def test_help_lists_commands():
    done = subprocess.run([sys.executable, "-m", "behavior_id.cli", "--help"],
                          capture_output=True, text=True, check=True)
    for command in ("run", "demo", "benchmark"):
        assert command in done.stdout


def test_bad_seeds_argument_exits_2(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["run", str(STAGE1), "--seeds", "-3"])
    assert stop.value.code == 2
    assert "expected a positive integer, got '-3'" in capsys.readouterr().err


def test_shipped_experiment_file_loads():
    from behavior_id.config_loading import load_toml
    from behavior_id.studies import paper_stage1

    study = paper_stage1.load(STAGE1, load_toml(STAGE1))
    assert study.cases[0].name == "baseline"
    assert study.seeds >= 100
    assert {"baseline", "q0.1_r0.0025"} <= {c.name for c in study.cases}


@pytest.mark.parametrize("argv", [
    ["run", "{missing}"], ["calibrate", "{missing}"], ["plan", "{missing}"],
    ["render", "{missing}", "--out", "{tmp}/x.gif"], ["sweep", "{missing}"],
    ["run", "{tmp}"], ["plan", "{binary}"],
])
def test_every_command_names_a_missing_or_unreadable_file_in_one_line(tmp_path, capsys, argv):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\x00\xff\x00 = = =")
    argv = [a.format(missing=tmp_path / "missing.toml", tmp=tmp_path, binary=binary)
            for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("behavior-id: error: ") and err.count("\n") == 1
    assert ("no such file" in err) or ("invalid TOML" in err), err
    assert str(Path(argv[1])) in err


@pytest.mark.parametrize(("argv", "expected"), [
    (["plan", str(STAGE1)], "plan takes a scenario file"),
    (["calibrate", str(STAGE1)], "calibrate takes a scenario file"),
    (["soak", "--sensor-range", "-5"], "--sensor-range must be > 0; got -5.0"),
])
def test_a_file_of_the_wrong_kind_or_a_bad_value_is_one_line(capsys, argv, expected):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert expected in err and err.count("\n") == 1


def test_a_wrong_type_in_a_scenario_file_is_one_line(tmp_path, capsys):
    text = (ROOT / "scenarios" / "merge.toml").read_text().replace("seeds = ", "seeds = 'x' #", 1)
    path = tmp_path / "merge.toml"
    path.write_text(text)
    assert main(["plan", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "seeds = 'x': expected int" in err and err.count("\n") == 1


def test_help_lists_the_scale_commands():
    done = subprocess.run([sys.executable, "-m", "behavior_id.cli", "--help"],
                          capture_output=True, text=True, check=True)
    for command in ("sweep", "soak", "plan", "render"):
        assert command in done.stdout
