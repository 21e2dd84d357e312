"""The README and docs/: generated blocks match results/ and the code, code blocks run, and
every command they show parses."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from behavior_id.cli import parser
from behavior_id.reporting.docs_generation import (
    DocsError,
    attribute_docs,
    filtered_table,
    regenerate,
)

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def blocks(text: str, language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", text, re.S)


def test_generated_blocks_match_the_results_and_the_code():
    done = subprocess.run([sys.executable, "-m", "behavior_id.cli", "docs", "--check"],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def test_a_hand_edit_of_a_generated_block_is_caught(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "t.md").write_text("| a | b |\n|---|---|\n| 1 | x |\n| 2 | y |\n")
    block = "<!-- generated: include results/t.md; where b=y; drop b -->\n{}<!-- end generated -->"
    made = regenerate(block.format(""), tmp_path, parser)
    assert made == block.format("\n| a |\n| --- |\n| 2 |\n\n")
    assert regenerate(made, tmp_path, parser) == made  # stable
    assert regenerate(made.replace("| 2 |", "| 3 |"), tmp_path, parser) == made


@pytest.mark.parametrize(("directive", "message"), [
    ("include results/none.md", "results/none.md: no such file"),
    ("include results/t.md; where c=1", "no column 'c'"),
    ("include results/t.md; sort a", "unknown clause 'sort'"),
    ("tables", "unknown directive 'tables'"),
])
def test_bad_directives_name_the_problem(tmp_path, directive, message):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "t.md").write_text("| a | b |\n|---|---|\n| 1 | x |\n")
    with pytest.raises(DocsError, match=re.escape(message)):
        regenerate(f"<!-- generated: {directive} -->\n<!-- end generated -->", tmp_path,
                   parser, "doc.md")


def test_filtered_table_keeps_text_around_the_table():
    text = "before\n\n| a | b |\n|---|---|\n| 1 | x |\n| 2 | y |\n\nafter\n"
    assert filtered_table(text, {"a": {"1", "2"}}, [], "t") == text.replace("|---|---|",
                                                                         "| --- | --- |")


def test_attribute_docs_reads_continuation_lines():
    class Example:
        """An example.

        Attributes:
            speed: Its speed [m/s],
                over ground.
            name: A name.
        """

    assert attribute_docs(Example) == {"speed": "Its speed [m/s], over ground.",
                                       "name": "A name."}


def test_the_readme_is_short_and_names_two_setup_commands():
    text = (ROOT / "README.md").read_text()
    assert 150 <= len(text.splitlines()) <= 250
    setup = text[text.index("## Set-up"):]
    commands = blocks(setup, "bash")[0].strip().splitlines()
    assert [c.split("#")[0].strip() for c in commands] == [
        "pip install . && behavior-id demo", 'pip install -e ".[test]" && pytest']


def test_every_python_block_of_the_readme_runs():
    code = blocks((ROOT / "README.md").read_text(), "python")
    assert len(code) >= 2  # the bank and the gym snippets
    for i, block in enumerate(code):
        exec(compile(block, f"README block {i}", "exec"), {})


def commands_shown() -> list[tuple[str, str]]:
    out = []
    for path in DOCS:
        for block in blocks(path.read_text(), "bash"):
            text = block.replace("\\\n", " ")
            for line in text.splitlines():
                line = line.split(" #")[0].strip()
                for part in line.split("&&"):
                    part = part.strip()
                    if part.startswith("behavior-id "):
                        out.append((path.name, part))
    return out


@pytest.mark.parametrize(("doc", "command"), commands_shown())
def test_every_command_the_docs_show_parses(doc, command):
    # placeholders such as scenarios/<s>.toml or {a,b} stand for any one value
    words = [re.sub(r"<[^>]*>|\{[^}]*\}", "x", w) for w in shlex.split(command)[1:]]
    try:
        parser().parse_args(words)
    except SystemExit as stop:
        assert stop.code == 0, f"{doc}: {command}"
