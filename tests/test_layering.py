"""Roles stay apart.

* The pure core imports no simulator (gymnasium, highway_env, pygame, SUMO, CommonRoad) and no
  matplotlib, neither itself nor through anything it imports: each core module is imported
  alone in a fresh interpreter and none of them may be in ``sys.modules`` afterwards.
* The core imports nothing of the layers above it (adapters, studies, reporting, benchmarks,
  config, runtime, the CLI); the adapters nothing of studies, reporting, benchmarks or the CLI;
  config and runtime nothing but the core and each other, and no simulator; reporting nothing
  of the simulations (adapters, studies, benchmarks) or the CLI; the studies draw no figure
  themselves (matplotlib is reporting's).
* ``import behavior_id`` does not import gymnasium, yet the ids are registered whenever
  gymnasium is imported (before or after it), and gymnasium's ``module:id`` form needs no
  import of the package at all.
"""

import ast
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "behavior_id"
SIMULATORS = ("gymnasium", "gym", "highway_env", "pygame", "libsumo", "traci", "sumolib",
              "commonroad", "matplotlib")
ABOVE_CORE = ("behavior_id.adapters", "behavior_id.studies", "behavior_id.reporting",
              "behavior_id.benchmarks", "behavior_id.config", "behavior_id.runtime",
              "behavior_id.cli")
ABOVE_ADAPTERS = ("behavior_id.studies", "behavior_id.reporting", "behavior_id.benchmarks",
                  "behavior_id.cli")
ABOVE_FILES = ("behavior_id.adapters", "behavior_id.studies", "behavior_id.reporting",
               "behavior_id.benchmarks", "behavior_id.cli")
SIMULATIONS = ("behavior_id.adapters", "behavior_id.studies", "behavior_id.benchmarks",
               "behavior_id.cli")


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts).removesuffix(".__init__")


def modules_under(folder: str) -> list[Path]:
    files = sorted((PACKAGE / folder).rglob("*.py"))
    assert files, folder
    return files


def imported_modules(path: Path) -> set[str]:
    """Every module an import statement of the file names, at any depth of the file."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def forbidden_imports(folder: str, forbidden: tuple[str, ...],
                      packages: tuple[str, ...] = ()) -> list[str]:
    """Imports of modules under ``forbidden`` (or of top-level ``packages``) in ``folder``."""
    return [f"{module_name(path)} imports {name}" for path in modules_under(folder)
            for name in sorted(imported_modules(path))
            if name == "behavior_id.cli" or name.startswith(forbidden)
            or name.split(".")[0] in packages]


def test_core_imports_no_simulator_and_no_upper_layer():
    assert len(modules_under("core")) > 40
    assert forbidden_imports("core", ABOVE_CORE, SIMULATORS) == []


def test_adapters_import_no_study_reporting_or_cli():
    assert forbidden_imports("adapters", ABOVE_ADAPTERS) == []


@pytest.mark.parametrize("folder", ["config", "runtime"])
def test_config_and_runtime_import_only_the_core_and_no_simulator(folder):
    assert forbidden_imports(folder, ABOVE_FILES, SIMULATORS) == []


def test_reporting_imports_no_simulation_and_studies_draw_no_figure():
    assert forbidden_imports("reporting", SIMULATIONS) == []
    assert forbidden_imports("studies", (), ("matplotlib",)) == []


LOADED = ("import sys, {module}\n"
          "print(','.join(sorted({{m.split('.')[0] for m in sys.modules}}"
          " & set({simulators!r}))))")


def simulators_loaded(module: str) -> tuple[str, str]:
    done = subprocess.run([sys.executable, "-c", LOADED.format(module=module,
                                                               simulators=SIMULATORS)],
                          capture_output=True, text=True,
                          env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    assert done.returncode == 0, f"import {module}: {done.stderr.strip().splitlines()[-1:]}"
    return module, done.stdout.strip()


def test_no_core_module_loads_a_simulator_even_transitively():
    modules = ["behavior_id", *map(module_name, modules_under("core"))]
    with ThreadPoolExecutor(max_workers=min(4, os.cpu_count() or 1)) as pool:
        loaded = dict(pool.map(simulators_loaded, modules))
    assert {module: names for module, names in loaded.items() if names} == {}


CHECK_AFTER = """
import sys
import behavior_id, behavior_id.core.filters.mmae_bank, behavior_id.core.risk.pair_risk
assert "gymnasium" not in sys.modules
import gymnasium
assert all(f"behavior_id/{name}" in gymnasium.registry
           for name in ("highway-v0", "merge-v0", "two-way-v0"))
print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in ('highway_env', 'pygame'))))
"""
CHECK_BEFORE = """
import gymnasium
import behavior_id
assert "behavior_id/highway-v0" in gymnasium.registry
"""
CHECK_WITHOUT = """
import gymnasium
env = gymnasium.make("behavior_id:behavior_id/highway-v0")
assert type(env.unwrapped).__name__ == "BehaviorEnv"
"""


@pytest.mark.parametrize("code", [CHECK_AFTER, CHECK_BEFORE, CHECK_WITHOUT],
                         ids=["gymnasium-after", "gymnasium-before", "module-colon-id"])
def test_the_ids_are_registered_without_loading_highway_env_at_import(code):
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    if code is CHECK_AFTER:
        assert done.stdout.strip() == ""
