"""The generated parts of the README and ``docs/``.

Result tables, the CLI and the configuration references. ``behavior-id docs`` rewrites
them; ``behavior-id docs --check`` (and a test) fails when a file differs from what its
results would give, so no table is copied by hand.

A generated block is delimited in the Markdown source by two HTML comments, which Markdown
renderers hide::

    <!-- generated: DIRECTIVE -->
    ... (replaced on every run) ...
    <!-- end generated -->

Directives:

* ``include PATH``: the Markdown file ``PATH`` (relative to the repository root), whole.
* ``include PATH; where COLUMN=VALUE|VALUE, COLUMN=VALUE``: only the rows of the Markdown
  table in ``PATH`` whose cells match (any of the ``|``-separated values), every other line
  of the file as it is.
* ``include PATH; ...; drop COLUMN, COLUMN``: without those columns (typically the ones the
  ``where`` fixed).
* ``csv PATH``: the CSV file ``PATH`` as a Markdown table, numbers at 4 significant digits;
  with ``; where COLUMN=VALUE|VALUE`` and ``; columns COLUMN, COLUMN`` to choose rows and
  columns.
* ``calibrations PATH, PATH``: calibration files (``behavior-id calibrate``) side by side:
  the fitted bank values and their physical reading.
* ``cli``: the command line reference, from the argparse parsers.
* ``configuration``: the configuration reference, from the frozen dataclasses that the TOML
  files and keyword arguments are loaded into (:mod:`behavior_id.config.loading`).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import re
import typing
from collections.abc import Callable, Iterable
from pathlib import Path

BLOCK = re.compile(
    r"(<!-- generated: (?P<directive>.*?) -->\n)(?P<body>.*?)(<!-- end generated -->)", re.S)
#: A Sphinx cross-reference such as :class:`~x.Y` or :mod:`.z`; the reference shows its target.
SPHINX_ROLE = re.compile(r":(?:mod|class|func|attr|data|meth):`[~.]*([^`]+)`")
#: What a table shows for a missing value (an en dash, as the result tables write it).
NONE = "\u2013"

#: The files whose keys the configuration reference lists: (title, dataclass, where it is used).
CONFIGURATION_ROOTS = (
    ("Traffic scenario files (`scenarios/*.toml`)",
     "behavior_id.config.scenario:Scenario", "behavior-id run / calibrate / plan"),
    ("Paper stage 1 (`experiments/paper_stage1.toml`)",
     "behavior_id.studies.synthetic.paper_stage1:Stage1Study", "behavior-id run"),
    ("Paper stage 2 (`experiments/paper_stage2.toml`)",
     "behavior_id.studies.synthetic.paper_stage2:Stage2Study", "behavior-id run"),
    ("Asymmetry study (`experiments/asymmetry.toml`)",
     "behavior_id.studies.synthetic.asymmetry:AsymmetryStudy", "behavior-id run"),
    ("MMAE against IMM (`experiments/mmae_vs_imm.toml`)",
     "behavior_id.studies.synthetic.mmae_vs_imm:ComparisonStudy", "behavior-id run"),
    ("Sweeps (`study = \"sweep\"`)", "behavior_id.studies.sweep:SweepStudy",
     "behavior-id sweep"),
    ("Calibration files (`results/calibration/*.toml`)",
     "behavior_id.config.calibration_file:Calibration",
     "behavior-id calibrate writes them; run / replay --calibration read them"),
    ("The gym environment's `risk=` keyword", "behavior_id.core.risk.pair_risk:RiskSettings",
     "gym.make(\"behavior_id/highway-v0\", risk={...})"),
)


class DocsError(ValueError):
    """A generated block cannot be made (a bad directive, a missing file); one line."""


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _row(cells: Iterable[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def filtered_table(text: str, where: dict[str, set[str]], drop: list[str], source: str) -> str:
    """The Markdown ``text`` with its table's rows kept where ``where`` matches, ``drop``ped.

    Raises:
        DocsError: If ``text`` holds no table, or a column named is not in it.
    """
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith("|")), None)
    if start is None or start + 1 >= len(lines) or not lines[start + 1].startswith("|-"):
        raise DocsError(f"{source}: holds no Markdown table")
    header = _cells(lines[start])
    for name in [*where, *drop]:
        if name not in header:
            raise DocsError(f"{source}: no column {name!r} (columns: {', '.join(header)})")
    keep = [i for i, name in enumerate(header) if name not in drop]
    out = [*lines[:start], _row(header[i] for i in keep), _row("---" for _ in keep)]
    end = start + 2
    while end < len(lines) and lines[end].startswith("|"):
        cells = _cells(lines[end])
        if all(cells[header.index(c)] in values for c, values in where.items()):
            out.append(_row(cells[i] for i in keep))
        end += 1
    return "\n".join(out + lines[end:]) + "\n"


def _clauses(directive: str, argument: str, root: Path, known: tuple[str, ...]
             ) -> tuple[str, Path, dict[str, set[str]], dict[str, list[str]]]:
    """Parse ``PATH; where C=V|V, C=V; WORD A, B``: the file, its ``where`` and other clauses.

    Raises:
        DocsError: If the file is missing, a clause unknown or a condition malformed.
    """
    parts = [p.strip() for p in argument.split(";")]
    path = root / parts[0]
    if not path.is_file():
        raise DocsError(f"{parts[0]}: no such file (the command that makes it is named beside "
                        f"the block)")
    where: dict[str, set[str]] = {}
    lists: dict[str, list[str]] = {}
    for part in parts[1:]:
        word, _, rest = part.partition(" ")
        if word == "where":
            for condition in rest.split(","):
                column, sep, values = condition.partition("=")
                if not sep:
                    raise DocsError(f"where {condition.strip()!r}: expected COLUMN=VALUE")
                where[column.strip()] = {v.strip() for v in values.split("|")}
        elif word in known:
            lists[word] = [c.strip() for c in rest.split(",")]
        else:
            raise DocsError(f"{directive} {argument!r}: unknown clause {word!r} (known: "
                            f"{', '.join(('where', *known))})")
    return parts[0], path, where, lists


def _include(argument: str, root: Path) -> str:
    name, path, where, lists = _clauses("include", argument, root, ("drop",))
    text = path.read_text()
    drop = lists.get("drop", [])
    if where or drop:
        text = filtered_table(text, where, drop, name)
    return text if text.endswith("\n") else text + "\n"


def _csv(argument: str, root: Path) -> str:
    import pandas as pd

    name, path, where, lists = _clauses("csv", argument, root, ("columns",))
    frame = pd.read_csv(path)
    for column, values in where.items():
        if column not in frame.columns:
            raise DocsError(f"{name}: no column {column!r}")
        frame = frame[frame[column].astype(str).isin(values)]
    if "columns" in lists:
        missing = [c for c in lists["columns"] if c not in frame.columns]
        if missing:
            raise DocsError(f"{name}: no column {missing[0]!r} (columns: "
                            f"{', '.join(frame.columns)})")
        frame = frame[lists["columns"]]

    def cell(value: object) -> str:
        if isinstance(value, float):
            return NONE if value != value else f"{value:.4g}"
        return str(value)

    lines = [_row(str(c) for c in frame.columns), _row("---" for _ in frame.columns)]
    lines += [_row(cell(v) for v in row) for row in frame.itertuples(index=False)]
    return "\n".join(lines) + "\n"


#: The rows of a calibrations table: (TOML table, key, label).
CALIBRATION_ROWS = (
    ("bank", "keep_stiffness", "lane keeping k_y [1/s²]"),
    ("bank", "keep_damping", "lane keeping k_v [1/s]"),
    ("bank", "keep_noise", "lane keeping noise q [m²/s³]"),
    ("bank", "stiffness", "lane change k_y [1/s²]"),
    ("bank", "damping", "lane change k_v [1/s]"),
    ("bank", "change_noise", "lane change noise q [m²/s³]"),
    ("bank", "curve_gain", "curve gain"),
    ("fitted", "keep_offset_std_m", "lateral wander, std of the offset [m]"),
    ("fitted", "keep_speed_std_mps", "lateral speed std in the lane [m/s]"),
    ("fitted", "keep_time_constant_s", "lane keeping time constant 1/k_v [s]"),
    ("fitted", "change_time_constant_s", "lane change time constant 1/k_v [s]"),
    ("fitted", "change_period_s", "lane change natural period 2π/√k_y [s]"),
    ("fitted", "change_duration_s", "median lane change duration [s]"),
    ("fitted", "lane_changes", "lane changes fitted on"),
    ("fitted", "keeping_samples", "lane keeping samples fitted on"),
)


def _calibrations(argument: str, root: Path) -> str:
    import tomllib

    names = [a.strip() for a in argument.split(",")]
    files = []
    for name in names:
        path = root / name
        if not path.is_file():
            raise DocsError(f"{name}: no such file (behavior-id calibrate writes it)")
        files.append(tomllib.loads(path.read_text()))
    lines = [_row(["", *(f"`{Path(n).name}`" for n in names)]),
             _row("---" for _ in range(len(names) + 1))]
    for table, key, label in CALIBRATION_ROWS:
        cells = []
        for data in files:
            value = data.get(table, {}).get(key)
            cells.append(NONE if value is None else f"{value:.3g}")
        if any(c != NONE for c in cells):
            lines.append(_row([label, *cells]))
    lines.append(_row(["calibrated on", *(str(d.get("source", "")) for d in files)]))
    return "\n".join(lines) + "\n"


def cli_reference(parser: argparse.ArgumentParser) -> str:
    """Every subcommand's usage and options, as argparse prints them, at a fixed width."""
    chunks = []
    subparsers = next(a for a in parser._actions  # argparse has no public walk of them
                      if isinstance(a, argparse._SubParsersAction))
    helps = {a.dest: a.help for a in subparsers._choices_actions}
    for name, sub in subparsers.choices.items():
        sub.formatter_class = _fixed_width(sub.formatter_class)
        chunks.append(f"### `behavior-id {name}`\n\n{helps.get(name, '')}\n\n```text\n"
                      f"{sub.format_help().rstrip()}\n```\n")
    return "\n".join(chunks)


def _fixed_width(formatter: type[argparse.HelpFormatter]
                 ) -> Callable[[str], argparse.HelpFormatter]:
    """The command's own help formatter at a fixed width.

    The terminal's width would make the reference depend on who runs the command.
    """
    return lambda prog: formatter(prog, width=100)


def attribute_docs(cls: type) -> dict[str, str]:
    """The ``Attributes:`` section of a Google-style class docstring, by name, one line each."""
    doc = (cls.__doc__ or "").expandtabs()
    lines = doc.splitlines()
    try:
        start = next(i for i, line in enumerate(lines) if line.strip() == "Attributes:")
    except StopIteration:
        return {}
    out: dict[str, str] = {}
    indent, current = None, None
    for line in lines[start + 1:]:
        if not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        if indent is None:
            indent = depth
        if depth < indent:
            break
        match = re.match(r"(\w+)(?: \([^)]*\))?: (.*)", line.strip())
        if depth == indent and match:
            current = match.group(1)
            out[current] = match.group(2)
        elif current is not None:
            out[current] += " " + line.strip()
    return out


def _type_text(tp: object) -> str:
    text = tp.__name__ if isinstance(tp, type) else str(tp)
    return re.sub(r"\b(?:typing|behavior_id(?:\.\w+)*)\.", "", text).replace("NoneType", "None")


def _default_text(field: dataclasses.Field) -> str:
    if field.default is not dataclasses.MISSING:
        value = field.default
        if dataclasses.is_dataclass(value):
            return "(the defaults below)"
        return f"`{value!r}`" if value != "" else '`""`'
    if field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
        return "(the defaults below)" if dataclasses.is_dataclass(value) else f"`{value!r}`"
    return "required"


def _nested(tp: object) -> list[type]:
    if dataclasses.is_dataclass(tp) and isinstance(tp, type):
        return [tp]
    return [c for arg in typing.get_args(tp) for c in _nested(arg)]


def dataclass_reference(cls: type, seen: set[type], heading: str = "####") -> str:
    """A table of ``cls``' keys (type, default, meaning), then each nested dataclass'."""
    hints = typing.get_type_hints(cls)
    docs = attribute_docs(cls)
    summary = (cls.__doc__ or "").strip().splitlines()[0] if cls.__doc__ else ""
    summary = SPHINX_ROLE.sub(r"`\1`", summary)
    rows = [f"{heading} `{cls.__name__}`\n", f"{summary}\n", "| key | type | default | meaning |",
            "|---|---|---|---|"]
    nested: list[type] = []
    for field in dataclasses.fields(cls):
        if not field.init:
            continue
        meaning = SPHINX_ROLE.sub(r"`\1`", docs.get(field.name, "")).replace("|", "\\|")
        kind = _type_text(hints[field.name]).replace("|", "\\|")
        rows.append(f"| `{field.name}` | `{kind}` | "
                    f"{_default_text(field)} | {meaning} |")
        nested += [c for c in _nested(hints[field.name]) if c not in seen and c not in nested]
    seen.update(nested)
    text = "\n".join(rows) + "\n"
    for child in nested:
        text += "\n" + dataclass_reference(child, seen, heading)
    return text


def configuration_reference() -> str:
    """The reference of every configuration file kind (:data:`CONFIGURATION_ROOTS`)."""
    chunks = []
    for title, target, used in CONFIGURATION_ROOTS:
        module, _, name = target.partition(":")
        cls = getattr(importlib.import_module(module), name)
        chunks.append(f"### {title}\n\nUsed by: {used}. Unknown keys are errors.\n\n"
                      + dataclass_reference(cls, {cls}))
    return "\n".join(chunks)


def render_block(directive: str, root: Path,
                 parser: Callable[[], argparse.ArgumentParser]) -> str:
    """The body of one generated block."""
    word, _, argument = directive.strip().partition(" ")
    if word == "include":
        return _include(argument, root)
    if word == "calibrations":
        return _calibrations(argument, root)
    if word == "csv":
        return _csv(argument, root)
    if word == "cli":
        return cli_reference(parser())
    if word == "configuration":
        return configuration_reference()
    raise DocsError(f"unknown directive {word!r} (known: include, csv, calibrations, cli, "
                    "configuration)")


def regenerate(text: str, root: Path, parser: Callable[[], argparse.ArgumentParser],
               source: str = "") -> str:
    """``text`` with every generated block's body made anew."""
    def replace(match: re.Match[str]) -> str:
        try:
            body = render_block(match.group("directive"), root, parser)
        except DocsError as error:
            raise DocsError(f"{source}: {error}") from None
        return match.group(1) + "\n" + body + "\n" + match.group(4)

    return BLOCK.sub(replace, text)


def documentation_files(root: Path) -> list[Path]:
    """The README and every Markdown file under ``docs/``."""
    return [root / "README.md", *sorted((root / "docs").glob("*.md"))]


def generate(root: Path, parser: Callable[[], argparse.ArgumentParser], check: bool = False
             ) -> list[Path]:
    """Rewrite (or with ``check``, only compare) every documentation file's generated blocks.

    Returns:
        The files that changed (or would change).
    """
    from behavior_id.runtime.atomic_io import write_text

    changed = []
    new_texts = {}
    for path in documentation_files(root):  # all made first: an error writes nothing
        text = path.read_text()
        new = regenerate(text, root, parser, str(path.relative_to(root)))
        if new != text:
            changed.append(path)
            new_texts[path] = new
    if not check:
        for path, new in new_texts.items():
            write_text(new, path)
    return changed
