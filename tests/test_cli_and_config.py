"""Bad experiment files and arguments: one-line errors naming the problem, exit code 2."""

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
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
    from behavior_id.config.loading import load_toml
    from behavior_id.studies.synthetic import paper_stage1

    study = paper_stage1.load(STAGE1, load_toml(STAGE1))
    assert study.cases[0].name == "baseline"
    assert study.seeds >= 100
    assert {"baseline", "q0.1_r0.0025"} <= {c.name for c in study.cases}


@pytest.mark.parametrize("argv", [
    ["run", "{missing}"], ["calibrate", "{missing}"], ["plan", "{missing}"],
    ["render", "{missing}", "--out", "{tmp}/x.gif"], ["sweep", "{missing}"],
    ["plan", "{binary}"],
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


# --- output paths, checked before any work -------------------------------------------------

SCENARIO = ROOT / "scenarios" / "cut_in_avoidable.toml"


def behavior_id(*args: object, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "behavior_id.cli", *map(str, args)],
                          capture_output=True, text=True, check=False, cwd=cwd,
                          env={**os.environ, "SDL_VIDEODRIVER": "dummy"}, timeout=600)


def one_line_error(done: subprocess.CompletedProcess, expected: str) -> None:
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith("behavior-id") and done.stderr.count("\n") == 1, done.stderr
    assert expected in done.stderr, done.stderr


@pytest.mark.parametrize(("args", "expected"), [
    (["run", STAGE1, "--out", ROOT / "README.md"], "README.md: is a file, not a folder"),
    (["run", STAGE1, "--out", "/sys/x"], "--out /sys/x: cannot write in /sys"),
    (["run", STAGE1, "--out", ""], "--out must name a folder; got an empty path"),
    (["plan", SCENARIO, "--out", ROOT / "README.md"], "README.md: is a file, not a folder"),
    (["plan", SCENARIO, "--out", ""], "got an empty path"),
    (["calibrate", SCENARIO, "--out", "{tmp}/file.txt/below"], "file.txt is a file"),
    (["sweep", ROOT / "experiments" / "sweep_highway.toml", "--out", ROOT / "README.md"],
     "README.md: is a file, not a folder"),
    (["render", SCENARIO, "--out", "/sys/x.gif"], "--out /sys/x.gif: cannot write in /sys"),
    (["render", SCENARIO, "--out", ""], "--out must name a .gif file; got an empty path"),
    (["render", SCENARIO, "--out", "{tmp}"], "--out must name a .gif file"),
    (["render", SCENARIO, "--out", "{tmp}/dir.gif"], "dir.gif: is a folder, not a file"),
    (["benchmark", "--out", ROOT / "README.md"], "README.md: is a file, not a folder"),
    (["soak", "--out", "/sys/x"], "--out /sys/x: cannot write in /sys"),
])
def test_a_bad_output_path_is_one_line_exit_2_before_any_work(tmp_path, args, expected):
    """Before the fix each of these ran the whole computation, then raised a traceback
    (``--out ""`` wrote into the current folder)."""
    if any("/sys" in str(a) for a in args) and not Path("/sys").is_dir():
        pytest.skip("no /sys")
    (tmp_path / "file.txt").write_text("x")
    (tmp_path / "dir.gif").mkdir()
    args = [str(a).replace("{tmp}", str(tmp_path)) for a in args]
    before = sorted(p.name for p in tmp_path.iterdir())
    done = behavior_id(*args, cwd=tmp_path)
    one_line_error(done, expected)
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing made, not results/


def test_render_with_a_negative_seed_is_one_line_exit_2(tmp_path):
    done = behavior_id("render", SCENARIO, "--out", tmp_path / "x.gif", "--seed", "-1")
    one_line_error(done, "argument --seed: expected a seed, an integer >= 0, got '-1'")
    assert not (tmp_path / "x.gif").exists()


# --- files named in messages --------------------------------------------------------------

def test_a_typo_in_env_config_names_the_file(tmp_path):
    text = SCENARIO.read_text().replace("[env_config]\n", "[env_config]\nlanes_cont = 3\n")
    path = tmp_path / "typo.toml"
    path.write_text(text)
    done = behavior_id("run", path, "--out", tmp_path / "o", "--no-progress")
    one_line_error(done, f"{path}: env_config: unknown highway-env key 'lanes_cont'")
    assert not (tmp_path / "o").exists()


def test_a_wrong_value_type_in_env_config_names_the_file(tmp_path):
    """highway-env only fails on it when it builds the road (a 42-line TypeError before)."""
    text = SCENARIO.read_text().replace("lanes_count = 3\n", 'lanes_count = "three"\n')
    path = tmp_path / "wrong_type.toml"
    path.write_text(text)
    done = behavior_id("run", path, "--out", tmp_path / "o", "--no-progress")
    one_line_error(done, f"{path}: env_config {{'lanes_count': 'three'")
    assert "cannot build the road: TypeError" in done.stderr
    assert not (tmp_path / "o").exists()


def test_a_folder_given_as_a_file_and_an_empty_file_say_so(tmp_path, capsys):
    assert main(["run", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path}: is a folder, not a file" in err and err.count("\n") == 1
    empty = tmp_path / "empty.toml"
    empty.write_text("# nothing yet\n")
    assert main(["plan", str(empty)]) == 2
    err = capsys.readouterr().err
    assert f"{empty}: the file is empty" in err and "None" not in err


# --- the reference results are not overwritten by other settings ---------------------------

def test_other_seeds_do_not_overwrite_the_reference_results_unless_forced(tmp_path,
                                                                         monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, MINIMAL)  # study.toml, seeds = 2
    reference = tmp_path / "results" / "study"
    reference.mkdir(parents=True)
    (reference / "summary.csv").write_text("the committed reference\n")
    assert main(["run", "study.toml", "--seeds", "3", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert ("results/study/ holds the results of the reference settings, and --seeds 3 (the "
            "file: seeds = 2) differs") in err and err.count("\n") == 1
    assert (reference / "summary.csv").read_text() == "the committed reference\n"
    assert main(["run", "study.toml", "--seeds", "2", "--no-progress"]) == 0  # its own
    (reference / "summary.csv").write_text("the committed reference\n")
    assert main(["run", "study.toml", "--seeds", "3", "--out", "elsewhere",
                 "--no-progress"]) == 0
    assert (reference / "summary.csv").read_text() == "the committed reference\n"
    assert main(["run", "study.toml", "--seeds", "3", "--force", "--no-progress"]) == 0
    assert (reference / "summary.csv").read_text() != "the committed reference\n"


def test_demo_with_other_seeds_refuses_before_any_work(tmp_path):
    """``demo --seeds 2`` overwrote 69 committed files; now one line, and nothing written."""
    for folder in ("experiments", "scenarios"):
        (tmp_path / folder).symlink_to(ROOT / folder)
    reference = tmp_path / "results" / "paper_stage1"
    reference.mkdir(parents=True)
    (reference / "summary.csv").write_text("reference\n")
    done = behavior_id("demo", "--seeds", "2", cwd=tmp_path)
    one_line_error(done, "results/paper_stage1/ holds the results of the reference settings, "
                         "and --seeds 2")
    assert "--force" in done.stderr
    assert sorted(p.name for p in (tmp_path / "results").iterdir()) == ["paper_stage1"]
    assert (reference / "summary.csv").read_text() == "reference\n"


# --- --version and help ---------------------------------------------------------------------

def test_version():
    from importlib import metadata

    done = behavior_id("--version")
    assert done.returncode == 0
    assert done.stdout.strip() == f"behavior-id {metadata.version('behavior-id')}"


def test_every_option_has_a_help_text_and_every_default_is_shown():
    import argparse

    from behavior_id.cli import parser

    top = parser()
    commands = next(a for a in top._actions if isinstance(a, argparse._SubParsersAction))
    assert {"run", "demo", "plan", "sweep", "render", "benchmark", "soak"} <= set(
        commands.choices)
    for name, sub in commands.choices.items():
        formatter = sub._get_formatter()
        for action in sub._actions:
            if isinstance(action, argparse._HelpAction):
                continue
            where = f"behavior-id {name} {'/'.join(action.option_strings) or action.dest}"
            assert action.help, f"{where} has no help text"
            shown = formatter._expand_help(action)
            if action.option_strings and action.default not in (None, False):
                assert "default" in shown, f"{where} does not show its default"
    help_text = behavior_id("plan", "--help").stdout
    assert "(default: 100)" in " ".join(help_text.split())  # 100 episodes x 4 policies


def test_render_shows_a_progress_bar_unless_told_not_to(tmp_path):
    done = behavior_id("render", SCENARIO, "--out", tmp_path / "a.gif", "--seconds", "0.5")
    assert done.returncode == 0, done.stderr
    assert "cut_in_avoidable render: 100%" in done.stderr and "5/5" in done.stderr
    assert done.stdout.strip() == f"wrote {tmp_path / 'a.gif'}"
    quiet = behavior_id("render", SCENARIO, "--out", tmp_path / "b.gif", "--seconds", "0.5",
                        "--no-progress")
    assert quiet.returncode == 0 and "render" not in quiet.stderr
    assert (tmp_path / "a.gif").read_bytes() == (tmp_path / "b.gif").read_bytes()


def test_plan_runs_from_its_first_seed_as_a_process(tmp_path):
    done = behavior_id("plan", ROOT / "scenarios" / "cut_in_avoidable.toml", "--episodes", 2,
                       "--first-seed", 7, "--policies", "idle", "--out", tmp_path,
                       "--no-progress")
    assert done.returncode == 0, done.stderr
    episodes = pd.read_csv(tmp_path / "plan_episodes.csv")
    assert episodes["seed"].tolist() == [7, 8]
    assert (tmp_path / "plan_crashes.md").read_text() == "No planner crashed.\n"
    one_line_error(behavior_id("plan", ROOT / "scenarios" / "cut_in_avoidable.toml",
                               "--first-seed", -1, "--out", tmp_path), "--first-seed")
