"""Roles stay apart: the pure core imports neither gymnasium nor highway_env, nor the layers
above it; ``import behavior_id`` registers the gymnasium ids without loading highway-env."""

import ast
import subprocess
import sys
from pathlib import Path

CORE = Path(__file__).resolve().parents[1] / "behavior_id" / "core"
SIMULATORS = ("gymnasium", "highway_env", "gym", "pygame")
UPPER_LAYERS = ("behavior_id.adapters", "behavior_id.studies", "behavior_id.cli")


def imported_modules(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_core_modules_import_no_simulator_and_no_upper_layer():
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 20
    for path in files:
        for name in imported_modules(path):
            assert name.split(".")[0] not in SIMULATORS, f"{path.name} imports {name}"
            assert not name.startswith(UPPER_LAYERS), f"{path.name} imports {name}"


CHECK = """
import sys
import behavior_id, behavior_id.core.filters.mmae_bank, behavior_id.core.risk.pair_risk
import gymnasium
assert "behavior_id/highway-v0" in gymnasium.registry
print(','.join(sorted(m for m in sys.modules if m.split('.')[0] in ('highway_env', 'pygame'))))
"""


def test_import_registers_the_ids_without_loading_highway_env():
    done = subprocess.run([sys.executable, "-c", CHECK], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == ""
