"""The ``behavior-id`` command line: run experiment files, the demo, and benchmarks.

Each subcommand is one entry of :data:`COMMANDS`: its help line, a function that adds its
arguments and one that runs it.

Errors in files or arguments print one line, ``behavior-id: error: ...``, and exit with code 2,
before any work starts: the files are read, and every output path checked, first. Ctrl-C
prints one line saying what was kept and how to resume, and exits with code 130.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import NamedTuple

from behavior_id.config.loading import ConfigError, load_toml
from behavior_id.reporting.summary_table import markdown

DEMO_EXPERIMENTS = ("experiments/paper_stage1.toml", "experiments/paper_stage2.toml",
                    "experiments/asymmetry.toml", "experiments/mmae_vs_imm.toml",
                    "scenarios/cut_in_avoidable.toml",
                    "scenarios/cut_in_inevitable.toml", "scenarios/broken_down.toml",
                    "scenarios/parked_shoulder.toml", "scenarios/oncoming.toml")
#: ``behavior-id plan``'s episodes per policy, as in the committed ``results/*/plan_*``.
PLAN_EPISODES = 100
#: Exit code after Ctrl-C (128 + SIGINT, as shells report it).
INTERRUPTED = 130


def _studies() -> dict:
    from behavior_id.studies import sweep
    from behavior_id.studies.synthetic import asymmetry, mmae_vs_imm, paper_stage1, paper_stage2
    from behavior_id.studies.traffic import cross_source

    return {"paper_stage1": paper_stage1, "paper_stage2": paper_stage2,
            "asymmetry": asymmetry, "mmae_vs_imm": mmae_vs_imm, "sweep": sweep,
            "cross_source": cross_source}


def _load(path: str | Path) -> tuple[object, object]:
    """Parse an experiment or scenario file: ``(module, config)``."""
    data = load_toml(path)
    if not data:
        raise ConfigError(f"{path}: the file is empty (an experiment file sets study = "
                          "\"...\", a scenario file sets scenario = \"...\")")
    if "scenario" in data:
        from behavior_id.studies import traffic

        scenario = traffic.load(path, data)
        _check_env_config(path, scenario)
        return traffic, scenario
    kind = data.get("study")
    studies = _studies()
    if kind not in studies:
        raise ConfigError(f"{path}: study = {kind!r} is not a known study "
                          f"(known: {', '.join(studies)}; a scenario file sets 'scenario')")
    return studies[kind], studies[kind].load(path, data)


def _check_env_config(path: str | Path, scenario: object) -> None:
    """Reject a highway-env scenario's bad ``env_config`` now, naming the file.

    An unknown key is rejected when the environment is made; a value of the wrong type (a
    string for ``lanes_count``) only when highway-env builds its road, so the environment is
    also reset once.
    """
    if getattr(scenario, "simulator", "highway-env") != "highway-env":
        return
    from behavior_id.adapters.highway.traffic_recording import make_env

    try:
        env = make_env(scenario.env, dict(scenario.env_config))
    except ValueError as error:
        raise ConfigError(f"{path}: {error}") from error
    try:
        env.reset(seed=0)
    except (TypeError, ValueError, KeyError, IndexError) as error:
        raise ConfigError(f"{path}: env_config {dict(scenario.env_config)}: highway-env "
                          f"cannot build the road: {type(error).__name__}: {error}") from error
    finally:
        env.close()


def _stem(path: Path) -> str:
    name = path.name
    for suffix in (".gz", ".csv", ".xml"):
        name = name.removesuffix(suffix)
    return name or "recording"


def read_recordings(paths: Sequence[Path], fmt: str | None, lanes: Path | None) -> list:
    """Every road of every recording, checked before any work (one line on a bad one)."""
    from behavior_id.adapters.recordings import detect_format, read

    recordings = []
    for path in paths:
        try:
            kind = fmt
            if kind is None:  # a lane-map CSV goes with the road-frame CSVs among them
                kind = ("csv" if lanes is not None and path.suffix.lower() != ".xml"
                        else detect_format(path))
            recordings += read(path, kind, lanes if kind == "csv" else None)
        except ValueError as error:  # the readers' one-line messages name the file
            raise ConfigError(str(error)) from error
    return recordings


def replay_file(paths: Sequence[Path], fmt: str | None, lanes: Path | None, noise: float,
                seed: int, calibration: Path | None, out: Path, progress: bool,
                tracks: bool = True):
    """Read recordings (and a calibration), then replay them into ``out``; see ``replay``."""
    from behavior_id.config import calibration_file
    from behavior_id.studies.traffic.replay import replay

    settings = (calibration_file.load(calibration) if calibration is not None
                else calibration_file.Calibration())
    recordings = read_recordings(paths, fmt, lanes)
    source = paths[0].name if len(paths) == 1 else f"{paths[0].name} and {len(paths) - 1} more"
    return replay(recordings, settings, out, noise_std=noise, seed=seed, source=source,
                  progress=progress, tracks=tracks)


def calibrate_recordings(paths: Sequence[Path], fmt: str | None, lanes: Path | None,
                         base: Path | None, out: Path):
    """Calibrate the lane-target models on recordings and write the calibration file."""
    from behavior_id.config import calibration_file
    from behavior_id.studies.traffic.lateral_calibration import calibration_of

    settings = calibration_file.load(base) if base is not None else None
    recordings = read_recordings(paths, fmt, lanes)
    source = ", ".join(p.name for p in paths)
    try:
        calibration = calibration_of(recordings, source, settings)
    except ValueError as error:
        raise ConfigError(f"{source}: {error}") from error
    calibration_file.save(calibration, out, comment=(
        "written by behavior-id calibrate " + " ".join(str(p) for p in paths)))
    return calibration


def _with_calibration(module: object, study: object, path: Path, calibration: Path
                      ) -> object:
    """A scenario whose bank takes a calibration file's lane-target values for every setting.

    The shape's values the file leaves unset take the built-in ones (the sinusoids' length
    among them), so that the run calibrates nothing.
    """
    import dataclasses

    from behavior_id.config import calibration_file
    from behavior_id.core.tracking.maneuver_bank import SHAPE_FIELDS

    if not module.__name__.endswith(".traffic"):
        raise ConfigError(f"{path}: --calibration goes with a scenario file")
    loaded = calibration_file.load(calibration)
    values = {name: getattr(loaded.bank, name) for name in SHAPE_FIELDS
              if getattr(loaded.bank, name) is not None}
    shape = calibration_file.DEFAULT_SHAPE
    values = {**{name: getattr(shape, name) for name in ("length", "stiffness", "damping")},
              **values}
    return dataclasses.replace(study, bank=dataclasses.replace(study.bank, **values))


def run_file(path: str | Path, out: str | Path | None, seeds: int | None,
             progress: bool, workers: int = 1) -> Path:
    """Run one experiment file; return the output folder.

    Args:
        path: An experiment or scenario file.
        out: Output folder (default ``results/<file stem>``).
        seeds: Override of the file's number of seeds.
        progress: Show progress bars.
        workers: Local worker processes (scenario files only).

    Raises:
        ConfigError: If the file is bad, or ``workers`` > 1 for a file that is not a scenario.
    """
    return _run_loaded(path, *_load(path), out, seeds, progress, workers)


def _run_loaded(path: str | Path, module: object, study: object, out: str | Path | None,
                seeds: int | None, progress: bool, workers: int = 1) -> Path:
    out_dir = Path(out) if out is not None else _default_out(path)
    if workers == 1:
        module.run(study, out_dir, seeds=seeds, progress=progress)
    elif module.__name__.endswith(".traffic"):
        module.run(study, out_dir, seeds=seeds, progress=progress, workers=workers)
    else:
        raise ConfigError(f"{path}: --workers applies to scenario files (the traffic studies); "
                          "this is an experiment file")
    return out_dir


def _default_out(path: str | Path) -> Path:
    return Path("results") / Path(path).stem


def output_folder(path: Path | str) -> Path:
    """Check, before any work, that results can be written into the folder ``path``.

    Raises:
        ConfigError: If it is empty, an existing file, inside a file, or not writable.
    """
    text = str(path)
    if not text.strip():
        raise ConfigError("--out must name a folder; got an empty path")
    folder = Path(text)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"--out {folder}: is a file, not a folder")
    probe = folder
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ConfigError(f"--out {folder}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {folder}: {probe} is not writable")
    return folder


def writable_folder(path: Path | str) -> Path:
    """:func:`output_folder`, and a folder can really be made there (root ignores modes).

    Raises:
        ConfigError: As :func:`output_folder`, or if the nearest existing folder refuses a
            new entry (a read-only or virtual file system such as ``/sys``).
    """
    folder = output_folder(path)
    probe = folder
    while not probe.exists():
        probe = probe.parent
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".behavior-id-probe-", dir=probe))
    except OSError as error:
        raise ConfigError(f"--out {folder}: cannot write in {probe}: {error.strerror}"
                          ) from None
    return folder


def output_file(path: Path | str, suffix: str) -> Path:
    """Check, before any work, that the file ``path`` (ending in ``suffix``) can be written.

    Raises:
        ConfigError: If it is empty, has another suffix, is a folder, or its folder cannot be
            written (see :func:`writable_folder`).
    """
    text = str(path)
    if not text.strip():
        raise ConfigError(f"--out must name a {suffix} file; got an empty path")
    file = Path(text)
    if file.suffix.lower() != suffix:
        raise ConfigError(f"--out must name a {suffix} file; got {text!r}")
    if file.is_dir():
        raise ConfigError(f"--out {file}: is a folder, not a file")
    try:
        writable_folder(file.parent)
    except ConfigError as error:
        reason = str(error).split(": ", 1)[-1]
        raise ConfigError(f"--out {file}: {reason}") from None
    if file.exists() and not os.access(file, os.W_OK):
        raise ConfigError(f"--out {file}: is not writable")
    return file


def _holds_results(folder: Path) -> bool:
    return folder.is_dir() and any(not p.name.startswith(".") for p in folder.iterdir())


def keep_reference(folder: Path, changed: Sequence[str], force: bool,
                   marker: str | None = None,
                   elsewhere: str = "pass --out DIR to write elsewhere") -> None:
    """Refuse to overwrite the results in ``folder`` with a run of other settings.

    The default output folders (``results/<file stem>``) hold the committed results, made with
    each file's own settings. A run that changes them (``changed``, e.g. ``--seeds 2 (the
    file: seeds = 200)``) writes there only with ``--force``; ``--out DIR`` writes elsewhere.

    Args:
        folder: The default output folder.
        changed: The options that differ from the reference's settings, as text.
        force: Overwrite all the same.
        marker: The file that makes the reference (default: any file in ``folder``).
        elsewhere: How to write elsewhere, for the message.

    Raises:
        ConfigError: If settings changed, ``folder`` holds results and ``force`` is not set.
    """
    held = (folder / marker).is_file() if marker else _holds_results(folder)
    if changed and not force and held:
        raise ConfigError(f"{folder}/ holds the results of the reference settings, and "
                          f"{', '.join(changed)} {'differ' if len(changed) > 1 else 'differs'}: "
                          f"{elsewhere}, or pass --force to "
                          "overwrite them")


def _seeds_changed(seeds: int | None, study: object) -> list[str]:
    own = getattr(study, "seeds", None)
    if seeds is None or seeds == own:
        return []
    return [f"--seeds {seeds} (the file: seeds = {own})"]


def _nonnegative_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not value >= 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number >= 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a seed, an integer >= 0, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not 0 < value < float("inf"):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def _scheduler_address(text: str) -> str:
    host, _, port = text.removeprefix("tcp://").rpartition(":")
    if not text.startswith("tcp://") or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT, got {text!r}")
    return text


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("behavior-id")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        from behavior_id import __version__

        return __version__


class _HelpFormatter(argparse.HelpFormatter):
    """Help that shows each option's default, unless its text already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if ("default" in text or not action.option_strings or default is None
                or default is False or default is argparse.SUPPRESS):
            return text
        shown = (" ".join(str(v) for v in default) if isinstance(default, list | tuple)
                 else str(default))
        return f"{text} (default: {shown.replace('%', '%%')})"


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (exit code 2), like the file errors."""

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:
        """Print ``PROG: error: MESSAGE (see PROG --help)`` and exit with code 2."""
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


NO_PROGRESS = "hide the progress bar"


class Session:
    """What the command is doing, for the line that Ctrl-C prints."""

    def __init__(self) -> None:
        #: The demo's experiment file being run (``None`` between them).
        self.running: str | None = None


def _run_arguments(run: argparse.ArgumentParser) -> None:
    run.add_argument("file", type=Path, help="the experiment or scenario file")
    run.add_argument("--out", help="output folder (default: results/<file stem>)")
    run.add_argument("--seeds", type=_positive_int,
                     help="override the number of seeds (default: the file's)")
    run.add_argument("--workers", type=_positive_int, default=1,
                     help="local processes for a scenario file's episodes (the tables are "
                          "the same bytes with any number)")
    run.add_argument("--calibration", type=Path,
                     help="a scenario file: take the lane-target models' values from this "
                          "calibration file (behavior-id calibrate) for every setting "
                          "(default: calibrate on the scenario's own calibration episodes, "
                          "cached in the output folder's calibration.csv)")
    run.add_argument("--force", action="store_true",
                     help="let --seeds or --calibration overwrite the results in the default "
                          "output folder")
    run.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _demo_arguments(demo: argparse.ArgumentParser) -> None:
    demo.add_argument("--seeds", type=_positive_int,
                      help="override the number of seeds (default: each file's); refused "
                           "where results/ holds results, unless --force")
    demo.add_argument("--force", action="store_true",
                      help="let --seeds overwrite the committed results in results/")
    demo.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _calibrate_arguments(cal: argparse.ArgumentParser) -> None:
    cal.add_argument("file", type=Path, nargs="+",
                     help="a scenario file (scenarios/*.toml), or recordings as for replay")
    cal.add_argument("--format", help="the recordings' format: commonroad, ngsim, highd or csv "
                                      "(default: told from the file)")
    cal.add_argument("--lanes", type=Path,
                     help="lane map of a road-frame CSV: a CSV with columns lane, centre, "
                          "width (default: estimated from the CSV's lane column)")
    cal.add_argument("--calibration", type=Path,
                     help="recordings: the calibration whose other settings the new one keeps "
                          "(default: the built-in ones)")
    cal.add_argument("--out", help="a scenario: output folder (default: results/<file stem>), "
                                   "its calibration.csv; recordings: the calibration file "
                                   "(default: results/calibration/<first file's stem>.toml)")
    cal.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _plan_arguments(plan: argparse.ArgumentParser) -> None:
    plan.add_argument("file", type=Path, help="a scenario file (scenarios/*.toml)")
    plan.add_argument("--episodes", type=_positive_int, default=PLAN_EPISODES,
                      help="episodes per policy (seeds S .. S+N-1, S the --first-seed); each "
                           "policy runs them all")
    plan.add_argument("--first-seed", type=_seed, default=0,
                      help="seed of the first episode (default: 0; the planner was developed "
                           "on seeds from 1000)")
    plan.add_argument("--workers", type=_positive_int, default=1, help="local processes")
    plan.add_argument("--policies", nargs="+",
                      help="a subset of mmae, mmae_before_fixes, constant_velocity, "
                           "constant_velocity_filter, idm_mobil, idle, random (default: all "
                           "seven)")
    plan.add_argument("--setting", help="lane-change setting (default: the scenario's first)")
    plan.add_argument("--noise", help="noise level (default: the scenario's first)")
    plan.add_argument("--out", help="output folder (default: results/<file stem>)")
    plan.add_argument("--force", action="store_true",
                      help="let other --episodes, --first-seed, --policies, --setting or --noise "
                           "overwrite the plan results in the default output folder")
    plan.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _sweep_arguments(sweep: argparse.ArgumentParser) -> None:
    sweep.add_argument("file", type=Path, help="a sweep experiment file (experiments/*.toml)")
    sweep.add_argument("--out", help="output folder (default: results/<file stem>)")
    sweep.add_argument("--seeds", type=_positive_int,
                       help="override the episodes per cell (default: the file's seeds)")
    sweep.add_argument("--workers", type=_positive_int,
                       help="local processes (default: the file's workers)")
    sweep.add_argument("--scheduler", type=_scheduler_address,
                       help="run on the Dask cluster of this scheduler, tcp://HOST:PORT "
                            "(default: the local pool)")
    sweep.add_argument("--force", action="store_true",
                       help="let --seeds overwrite the results in the default output folder")
    sweep.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _render_arguments(render: argparse.ArgumentParser) -> None:
    render.add_argument("file", type=Path, help="a scenario file (scenarios/*.toml)")
    render.add_argument("--out", required=True, help="the GIF to write (required)")
    render.add_argument("--seed", type=_seed, default=0, help="the episode's seed, >= 0")
    render.add_argument("--seconds", type=_positive_float,
                        help="length [s] (default: the scenario's duration)")
    render.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _replay_arguments(replay: argparse.ArgumentParser) -> None:
    replay.add_argument("path", type=Path, nargs="+",
                        help="the recordings: CommonRoad .xml, NGSIM trajectory files, highD "
                             "NN_tracks.csv or road-frame CSVs (one format)")
    replay.add_argument("--format", help="the recording's format: commonroad, ngsim, highd "
                                         "or csv (default: told from the file)")
    replay.add_argument("--lanes", type=Path,
                        help="lane map of a road-frame CSV: a CSV with columns lane, centre, "
                             "width (default: estimated from the CSV's lane column)")
    replay.add_argument("--noise", type=_nonnegative_float, default=0.0,
                        help="white position noise added before the bank [m] (default 0)")
    replay.add_argument("--seed", type=int, default=0, help="seed of that noise (default 0)")
    replay.add_argument("--calibration", type=Path,
                        help="a calibration file (behavior-id calibrate); default: the "
                             "built-in settings of the main bank")
    replay.add_argument("--out", help="output folder (default results/replay/<first file's "
                                      "stem>)")
    replay.add_argument("--no-tracks", action="store_true",
                        help="leave out tracks.csv (per track and sample: the table that "
                             "grows with the file)")
    replay.add_argument("--no-progress", action="store_true", help="hide the progress bars")


#: The parts of ``behavior-id benchmark``, each writing its own tables.
BENCHMARK_PARTS = ("bank", "observer", "sweep", "replay", "sumo")


def _benchmark_arguments(bench: argparse.ArgumentParser) -> None:
    bench.add_argument("--sizes", type=_positive_int, nargs="+",
                       default=[1, 100, 10_000, 100_000], help="numbers of tracks n")
    bench.add_argument("--parts", nargs="+", choices=BENCHMARK_PARTS, default=list(BENCHMARK_PARTS),
                       help="the benchmarks to run (default: all): bank (bank_throughput.csv, "
                            "soa_crossover.csv), observer, sweep, replay, sumo")
    bench.add_argument("--steps", type=_positive_int, default=20,
                       help="steps timed per repeat (the bank's at least 2000 / n)")
    bench.add_argument("--crossover-sizes", type=_positive_int, nargs="+",
                       default=[1, 4, 16, 64, 256, 512, 1024, 2048, 4096, 16384],
                       help="numbers of tracks at which the soa kernel's serial and "
                            "vectorised loops are timed")
    bench.add_argument("--filterpy-tracks", type=_positive_int, default=100,
                       help="tracks timed in the filterpy loop (its cost is linear in n)")
    bench.add_argument("--observer-vehicles", type=_positive_int, nargs="+",
                       default=[20, 50, 100],
                       help="vehicle counts for the observer overhead on highway-v0")
    bench.add_argument("--observer-steps", type=_positive_int, default=100,
                       help="highway-env steps timed per vehicle count")
    bench.add_argument("--replay-tracks", type=_positive_int, default=2000,
                       help="vehicles in the synthetic road-frame CSV whose replay is timed")
    bench.add_argument("--sumo-vehicles", type=_positive_int, nargs="+", default=[100, 1000],
                       help="vehicles on the road for SUMO plus the observer")
    bench.add_argument("--sumo-seconds", type=_positive_float, default=60.0,
                       help="simulated seconds timed per SUMO run")
    bench.add_argument("--sweep-cells", type=_positive_int, default=8,
                       help="episodes of the sweep timed with 1 and with 2 local workers")
    bench.add_argument("--out", default="results/benchmarks",
                       help="output folder of the benchmark tables")


def _soak_arguments(soak: argparse.ArgumentParser) -> None:
    soak.add_argument("--minutes", type=_positive_int, default=60, help="simulated minutes")
    soak.add_argument("--vehicles", type=_positive_int, default=30,
                      help="vehicles kept on the road besides the ego")
    soak.add_argument("--sensor-range", type=float, default=100.0,
                      help="the ego's sensor range [m]")
    soak.add_argument("--out", default="results/benchmarks",
                      help="output folder of the soak table")
    soak.add_argument("--no-progress", action="store_true", help=NO_PROGRESS)


def _docs_arguments(docs: argparse.ArgumentParser) -> None:
    docs.add_argument("--check", action="store_true",
                      help="only compare: exit 1 and name the files that differ")
    docs.add_argument("--root", default=".", help="the repository root")


def _run(args: argparse.Namespace, session: Session) -> None:
    module, study = _load(args.file)
    changed = _seeds_changed(args.seeds, study)
    if args.calibration is not None:
        study = _with_calibration(module, study, args.file, args.calibration)
        changed.append(f"--calibration {args.calibration}")
    out = writable_folder(args.out if args.out is not None
                          else _default_out(args.file))
    if args.out is None:
        keep_reference(out, changed, args.force)
    out = _run_loaded(args.file, module, study, out, args.seeds, not args.no_progress,
                      args.workers)
    print(f"wrote {out}/")


def _demo(args: argparse.Namespace, session: Session) -> None:
    for path in DEMO_EXPERIMENTS:
        if not Path(path).is_file():
            raise ConfigError(f"{path}: no such file (run the demo from the "
                              "repository root)")
    loaded = [(path, *_load(path)) for path in DEMO_EXPERIMENTS]
    for path, _, study in loaded:  # every file and folder checked before any work
        keep_reference(writable_folder(_default_out(path)),
                       _seeds_changed(args.seeds, study), args.force,
                       elsewhere="run the files one by one with --out DIR to write "
                                 "elsewhere")
    for path, module, study in loaded:
        session.running = path
        out = _run_loaded(path, module, study, None, args.seeds, not args.no_progress)
        print(f"wrote {out}/")
    session.running = None


def _sweep(args: argparse.Namespace, session: Session) -> None:
    from behavior_id.studies import sweep

    module, study = _load(args.file)
    if module is not sweep:
        raise ConfigError(f"{args.file}: sweep takes a file with study = \"sweep\"")
    for scenario in study.scenarios:
        _load(scenario)
    out = writable_folder(args.out if args.out is not None
                          else _default_out(args.file))
    if args.out is None:
        keep_reference(out, _seeds_changed(args.seeds, study), args.force)
    sweep.run(study, out, seeds=args.seeds, workers=args.workers,
              scheduler=args.scheduler, progress=not args.no_progress)
    print(f"wrote {out}/")


def _calibrate(args: argparse.Namespace, session: Session) -> None:
    from behavior_id.runtime.atomic_io import write_csv
    from behavior_id.studies import traffic

    first = args.file[0]
    if first.suffix == ".toml" and len(args.file) == 1:
        module, scenario = _load(first)
        if module is not traffic:
            raise ConfigError(f"{first}: calibrate takes a scenario file or "
                              "recordings")
        out = writable_folder(args.out if args.out is not None
                              else _default_out(first))
        table = traffic.calibrate(scenario, not args.no_progress)
        write_csv(table, traffic.calibration_path(out))
        print(table.to_string(index=False))
    else:
        path = output_file(args.out if args.out is not None else
                           Path("results") / "calibration" / f"{_stem(first)}.toml",
                           ".toml")
        calibration = calibrate_recordings(args.file, args.format, args.lanes,
                                           args.calibration, path)
        for key, value in {**calibration.fitted}.items():
            print(f"{key} = {value:.6g}")
        print(f"wrote {path}")


def _scenario_file(args: argparse.Namespace) -> object:
    """The scenario of ``plan`` and ``render`` (one line if the file is not a scenario)."""
    from behavior_id.studies import traffic

    module, scenario = _load(args.file)
    if module is not traffic:
        raise ConfigError(f"{args.file}: {args.command} takes a scenario file")
    return scenario


def _plan(args: argparse.Namespace, session: Session) -> None:
    from behavior_id.studies import planning

    scenario = _scenario_file(args)
    out = writable_folder(args.out if args.out is not None else _default_out(args.file))
    if args.out is None:
        changed = [f"--{name} {value}" for name, value in (
            ("episodes", f"{args.episodes} (the reference: {PLAN_EPISODES})"
             if args.episodes != PLAN_EPISODES else None),
            ("first-seed", args.first_seed or None),
            ("policies", " ".join(args.policies or ())), ("setting", args.setting),
            ("noise", args.noise)) if value]
        keep_reference(out, changed, args.force, "plan_summary.csv")
    summary = planning.run(scenario, out, args.episodes, first_seed=args.first_seed,
                           workers=args.workers,
                           policies=args.policies or planning.POLICIES,
                           setting=args.setting, noise=args.noise,
                           progress=not args.no_progress)
    print(planning.markdown(summary), end="")
    print(f"wrote {out}/")


def _render(args: argparse.Namespace, session: Session) -> None:
    from behavior_id.studies import episode_video

    scenario = _scenario_file(args)
    gif = output_file(args.out, ".gif")
    path = episode_video.render(scenario, gif, args.seed, args.seconds,
                                progress=not args.no_progress)
    print(f"wrote {path}")


def _replay(args: argparse.Namespace, session: Session) -> None:
    out = writable_folder(args.out if args.out is not None
                          else Path("results") / "replay" / _stem(args.path[0]))
    summary = replay_file(args.path, args.format, args.lanes, args.noise, args.seed,
                          args.calibration, out, not args.no_progress,
                          tracks=not args.no_tracks)
    print(markdown(summary.rename(columns={"source": "setting"})), end="")
    print(f"wrote {out}/")


def _benchmark(args: argparse.Namespace, session: Session) -> None:
    out = writable_folder(args.out)
    parts = set(args.parts)
    if "bank" in parts:
        from behavior_id.benchmarks.bank import run_benchmark, run_crossover

        print(run_benchmark(args.sizes, args.steps, args.filterpy_tracks, out)
              .to_string(index=False))
        print(run_crossover(args.crossover_sizes, args.steps, out).to_string(index=False))
    if "observer" in parts:
        from behavior_id.benchmarks.observer import run_observer_benchmark

        print(run_observer_benchmark(args.observer_vehicles, args.observer_steps, out)
              .to_string(index=False))
    if "sweep" in parts:
        from behavior_id.benchmarks.sweep import run_sweep_benchmark

        print(run_sweep_benchmark(args.sweep_cells, out).to_string(index=False))
    if "replay" in parts:
        from behavior_id.benchmarks.replay import run_replay_benchmark

        print(run_replay_benchmark(args.replay_tracks, out_dir=out).to_string(index=False))
    if "sumo" in parts:
        from behavior_id.benchmarks.sumo import run_sumo_benchmark

        print(run_sumo_benchmark(args.sumo_vehicles, args.sumo_seconds, out)
              .to_string(index=False))


def _docs(args: argparse.Namespace, session: Session) -> int:
    from behavior_id.reporting.docs_generation import DocsError, generate

    root = Path(args.root)
    if not (root / "README.md").is_file():
        raise ConfigError(f"{root}: holds no README.md (give --root the repository "
                          "root)")
    try:
        changed = generate(root, parser, check=args.check)
    except DocsError as error:
        raise ConfigError(str(error)) from None
    names = ", ".join(str(p.relative_to(root)) for p in changed)
    if args.check and changed:
        print(f"behavior-id: generated docs differ from results/ and the code: {names};"
              " run behavior-id docs", file=sys.stderr)
        return 1
    print(f"{'rewrote' if changed else 'up to date'}{': ' + names if changed else ''}")
    return 0


def _soak(args: argparse.Namespace, session: Session) -> None:
    from behavior_id.benchmarks.soak import run_soak

    if not args.sensor_range > 0:
        raise ConfigError(f"--sensor-range must be > 0; got {args.sensor_range!r}")
    out = writable_folder(args.out)
    table = run_soak(args.minutes, args.vehicles, args.sensor_range, out,
                     progress=not args.no_progress)
    print(table.to_string(index=False))


class Command(NamedTuple):
    """A subcommand: its help line, what adds its arguments, and what runs it."""

    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    handle: Callable[[argparse.Namespace, Session], int | None]


#: Every subcommand, in the order ``behavior-id --help`` lists them.
COMMANDS: dict[str, Command] = {
    "run": Command("run an experiment file (experiments/*.toml) or a scenario file "
                   "(scenarios/*.toml)",
                   _run_arguments, _run),
    "demo": Command("the main job: run every demo experiment into results/",
                    _demo_arguments, _demo),
    "calibrate": Command("fit the lane-target models (lane keeping and lane changes, by maximum "
                         "likelihood) to a scenario's traffic or to recordings",
                         _calibrate_arguments, _calibrate),
    "plan": Command("compare the risk-aware planner (on MMAE and constant-velocity predictions, "
                    "and before its fixes) with IDM/MOBIL, IDLE and random actions, paired on "
                    "the seeds, and trace its crashes",
                    _plan_arguments, _plan),
    "sweep": Command('run a parameter sweep (study = "sweep") on a local process pool or a Dask '
                     "cluster",
                     _sweep_arguments, _sweep),
    "render": Command("render an episode of the MMAE planner as a GIF",
                      _render_arguments, _render),
    "replay": Command("identify the maneuvers in recorded trajectories (CommonRoad, NGSIM, highD "
                      "or road-frame CSV) and score them against the lane changes their positions "
                      "show",
                      _replay_arguments, _replay),
    "benchmark": Command("bank throughput against a filterpy loop, the observer's overhead, the "
                         "sweep's speed-up, their memory, a replay's throughput and SUMO with the "
                         "observer against real time",
                         _benchmark_arguments, _benchmark),
    "soak": Command("an hour of simulated highway traffic through the observer, resident memory "
                    "sampled every minute",
                    _soak_arguments, _soak),
    "docs": Command("rewrite the generated parts of README.md and docs/ (result tables, CLI and "
                    "configuration references) from results/ and the code",
                    _docs_arguments, _docs),
}


def parser() -> argparse.ArgumentParser:
    """The argument parser: one subparser per entry of :data:`COMMANDS`."""
    p = _Parser(prog="behavior-id", description=(
        "Identify and predict the maneuvers of traffic participants with a bank of maneuver "
        "filters (MMAE), and write tables and figures."))
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    for name, command in COMMANDS.items():
        command.arguments(sub.add_parser(name, help=command.help))
    return p


def _interrupted(error: KeyboardInterrupt, command: str, running: str | None) -> str:
    """The line that says what Ctrl-C kept and how to go on."""
    from behavior_id.runtime.cell_pool import CellsInterrupted

    if isinstance(error, CellsInterrupted):
        return (f"interrupted: kept {error.kept} of {error.total} cells in {error.store}/; "
                f"run the same command again to resume")
    if running is not None:  # demo: the experiments before this one are written in full
        return (f"interrupted during {running}: the experiments before it are written in "
                "full, it and the rest are not; run the same command again to redo them")
    return (f"interrupted: {command} keeps no partial results (its files are written at "
            "the end, each one whole); run the same command again to start over")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code (0, 2 for a bad file or argument, 130 for Ctrl-C)."""
    args = parser().parse_args(argv)
    session = Session()
    try:
        code = COMMANDS[args.command].handle(args, session)
    except ConfigError as error:
        print(f"behavior-id: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as error:
        print(f"behavior-id: {_interrupted(error, args.command, session.running)}",
              file=sys.stderr)
        return INTERRUPTED
    return code or 0


if __name__ == "__main__":
    sys.exit(main())
