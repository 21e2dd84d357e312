"""The ``behavior-id`` command line: run experiment files, the demo, and benchmarks.

Errors in files or arguments print one line, ``behavior-id: error: ...``, and exit with code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from behavior_id.config_loading import ConfigError, load_toml

DEMO_EXPERIMENTS = ("experiments/paper_stage1.toml", "experiments/paper_stage2.toml",
                    "experiments/asymmetry.toml", "experiments/mmae_vs_imm.toml",
                    "scenarios/cut_in_avoidable.toml",
                    "scenarios/cut_in_inevitable.toml", "scenarios/broken_down.toml",
                    "scenarios/parked_shoulder.toml", "scenarios/oncoming.toml")


def _studies() -> dict:
    from behavior_id.studies import asymmetry, mmae_vs_imm, paper_stage1, paper_stage2, sweep

    return {"paper_stage1": paper_stage1, "paper_stage2": paper_stage2,
            "asymmetry": asymmetry, "mmae_vs_imm": mmae_vs_imm, "sweep": sweep}


def _load(path: str | Path) -> tuple[object, object]:
    """Parse an experiment or scenario file: ``(module, config)``."""
    data = load_toml(path)
    if "scenario" in data:
        from behavior_id.studies import traffic

        return traffic, traffic.load(path, data)
    kind = data.get("study")
    studies = _studies()
    if kind not in studies:
        raise ConfigError(f"{path}: study = {kind!r} is not a known study "
                          f"(known: {', '.join(studies)}; a scenario file sets 'scenario')")
    return studies[kind], studies[kind].load(path, data)


def run_file(path: str | Path, out: str | Path | None, seeds: int | None,
             progress: bool) -> Path:
    """Run one experiment file; return the output folder."""
    module, study = _load(path)
    out_dir = Path(out) if out is not None else Path("results") / Path(path).stem
    module.run(study, out_dir, seeds=seeds, progress=progress)
    return out_dir


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def _scheduler_address(text: str) -> str:
    host, _, port = text.removeprefix("tcp://").rpartition(":")
    if not text.startswith("tcp://") or not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT, got {text!r}")
    return text


def parser() -> argparse.ArgumentParser:
    """The argument parser."""
    p = argparse.ArgumentParser(prog="behavior-id", description=(
        "Identify and predict the maneuvers of traffic participants with a bank of maneuver "
        "filters (MMAE), and write tables and figures."))
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run an experiment file (experiments/*.toml)")
    run.add_argument("file", type=Path)
    run.add_argument("--out", type=Path, help="output folder (default results/<file stem>)")
    run.add_argument("--seeds", type=_positive_int, help="override the number of seeds")
    run.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    demo = sub.add_parser("demo", help="the main job: run every demo experiment into results/")
    demo.add_argument("--seeds", type=_positive_int, help="override the number of seeds")
    demo.add_argument("--no-progress", action="store_true")
    cal = sub.add_parser("calibrate", help="measure the lane-change shape (length L, lateral "
                                           "gains) at a scenario's speeds")
    cal.add_argument("file", type=Path)
    cal.add_argument("--out", type=Path, help="output folder (default results/<file stem>)")
    cal.add_argument("--no-progress", action="store_true")
    plan = sub.add_parser("plan", help="compare the risk-aware planner (MMAE and constant-"
                                       "velocity predictions) with IDLE and random actions")
    plan.add_argument("file", type=Path, help="a scenario file (scenarios/*.toml)")
    plan.add_argument("--episodes", type=_positive_int, default=100,
                      help="episodes per policy (seeds 0 .. N-1)")
    plan.add_argument("--workers", type=_positive_int, default=1, help="local processes")
    plan.add_argument("--policies", nargs="+", help="a subset of mmae, constant_velocity, "
                                                    "idle, random")
    plan.add_argument("--setting", help="lane-change setting (default the scenario's first)")
    plan.add_argument("--noise", help="noise level (default the scenario's first)")
    plan.add_argument("--out", type=Path, help="output folder (default results/<file stem>)")
    plan.add_argument("--no-progress", action="store_true")
    sweep = sub.add_parser("sweep", help="run a parameter sweep (study = \"sweep\") on a local "
                                         "process pool or a Dask cluster")
    sweep.add_argument("file", type=Path, help="a sweep experiment file (experiments/*.toml)")
    sweep.add_argument("--out", type=Path, help="output folder (default results/<file stem>)")
    sweep.add_argument("--seeds", type=_positive_int, help="override the episodes per cell")
    sweep.add_argument("--workers", type=_positive_int, help="local processes (default the "
                                                             "file's workers)")
    sweep.add_argument("--scheduler", type=_scheduler_address,
                       help="run on the Dask cluster of this scheduler, tcp://HOST:PORT")
    sweep.add_argument("--no-progress", action="store_true")
    render = sub.add_parser("render", help="render an episode of the MMAE planner as a GIF")
    render.add_argument("file", type=Path, help="a scenario file (scenarios/*.toml)")
    render.add_argument("--out", type=Path, required=True, help="the GIF to write")
    render.add_argument("--seed", type=int, default=0)
    render.add_argument("--seconds", type=float, help="length (default the scenario's)")
    bench = sub.add_parser("benchmark", help="bank throughput against a filterpy loop, the "
                                             "observer's overhead, the sweep's speed-up, and "
                                             "their memory")
    bench.add_argument("--sizes", type=_positive_int, nargs="+",
                       default=[1, 100, 10_000, 100_000], help="numbers of tracks n")
    bench.add_argument("--steps", type=_positive_int, default=20, help="steps timed per repeat")
    bench.add_argument("--filterpy-tracks", type=_positive_int, default=100,
                       help="tracks timed in the filterpy loop (its cost is linear in n)")
    bench.add_argument("--observer-vehicles", type=_positive_int, nargs="+",
                       default=[20, 50, 100],
                       help="vehicle counts for the observer overhead on highway-v0")
    bench.add_argument("--observer-steps", type=_positive_int, default=100)
    bench.add_argument("--sweep-cells", type=_positive_int, default=8,
                       help="episodes of the sweep timed with 1 and with 2 local workers")
    bench.add_argument("--out", type=Path, default=Path("results/benchmarks"))
    soak = sub.add_parser("soak", help="an hour of simulated highway traffic through the "
                                       "observer, resident memory sampled every minute")
    soak.add_argument("--minutes", type=_positive_int, default=60, help="simulated minutes")
    soak.add_argument("--vehicles", type=_positive_int, default=30,
                      help="vehicles kept on the road besides the ego")
    soak.add_argument("--sensor-range", type=float, default=100.0, help="[m]")
    soak.add_argument("--out", type=Path, default=Path("results/benchmarks"))
    soak.add_argument("--no-progress", action="store_true")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = parser().parse_args(argv)
    try:
        if args.command == "run":
            out = run_file(args.file, args.out, args.seeds, not args.no_progress)
            print(f"wrote {out}/")
        elif args.command == "demo":
            for path in DEMO_EXPERIMENTS:
                if not Path(path).is_file():
                    raise ConfigError(f"{path}: no such file (run the demo from the "
                                      "repository root)")
                out = run_file(path, None, args.seeds, not args.no_progress)
                print(f"wrote {out}/")
        elif args.command == "sweep":
            from behavior_id.studies import sweep

            module, study = _load(args.file)
            if module is not sweep:
                raise ConfigError(f"{args.file}: sweep takes a file with study = \"sweep\"")
            out = Path(args.out) if args.out else Path("results") / Path(args.file).stem
            sweep.run(study, out, seeds=args.seeds, workers=args.workers,
                      scheduler=args.scheduler, progress=not args.no_progress)
            print(f"wrote {out}/")
        elif args.command == "calibrate":
            from behavior_id.atomic_io import write_csv
            from behavior_id.studies import traffic

            module, scenario = _load(args.file)
            if module is not traffic:
                raise ConfigError(f"{args.file}: calibrate takes a scenario file")
            out = Path(args.out) if args.out else Path("results") / Path(args.file).stem
            table = traffic.calibrate(scenario, not args.no_progress)
            write_csv(table, traffic.calibration_path(out))
            print(table.to_string(index=False))
        elif args.command in ("plan", "render"):
            from behavior_id.studies import planning, traffic

            module, scenario = _load(args.file)
            if module is not traffic:
                raise ConfigError(f"{args.file}: {args.command} takes a scenario file")
            if args.command == "plan":
                out = Path(args.out) if args.out else Path("results") / Path(args.file).stem
                summary = planning.run(scenario, out, args.episodes, workers=args.workers,
                                       policies=args.policies or planning.POLICIES,
                                       setting=args.setting, noise=args.noise,
                                       progress=not args.no_progress)
                print(planning.markdown(summary), end="")
                print(f"wrote {out}/")
            else:
                from behavior_id.studies import episode_video

                path = episode_video.render(scenario, args.out, args.seed, args.seconds)
                print(f"wrote {path}")
        elif args.command == "benchmark":
            from behavior_id.bank_benchmark import run_benchmark
            from behavior_id.observer_benchmark import run_observer_benchmark

            table = run_benchmark(args.sizes, args.steps, args.filterpy_tracks, args.out)
            print(table.to_string(index=False))
            table = run_observer_benchmark(args.observer_vehicles, args.observer_steps, args.out)
            print(table.to_string(index=False))
            from behavior_id.sweep_benchmark import run_sweep_benchmark

            table = run_sweep_benchmark(args.sweep_cells, args.out)
            print(table.to_string(index=False))
        elif args.command == "soak":
            from behavior_id.soak_benchmark import run_soak

            if not args.sensor_range > 0:
                raise ConfigError(f"--sensor-range must be > 0; got {args.sensor_range!r}")
            table = run_soak(args.minutes, args.vehicles, args.sensor_range, args.out,
                             progress=not args.no_progress)
            print(table.to_string(index=False))
    except ConfigError as error:
        print(f"behavior-id: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
