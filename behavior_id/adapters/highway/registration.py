"""gymnasium ids of the planner environment, registered when gymnasium is imported.

``gymnasium.make("behavior_id/highway-v0", config={...}, k_nearest=5, ...)`` builds a
:class:`~behavior_id.adapters.highway.planner_env.BehaviorEnv` around highway-env's
``highway-v0``; likewise ``merge-v0`` and ``two-way-v0``.

Registration is lazy: ``import behavior_id`` calls :func:`register_on_gymnasium_import`, which
registers the ids at once if gymnasium is already imported, and otherwise as soon as it is
(an import hook that runs once, right after gymnasium's own module has run). So the pure core
never loads gymnasium, and the ids are there whichever of the two is imported first. Without
``import behavior_id``, gymnasium's ``module:id`` form imports the package itself:
``gymnasium.make("behavior_id:behavior_id/highway-v0")``. The environment module (and
highway-env) load only when an id is made.

The ids step at :data:`FREQUENCY` = 10 Hz (highway-env's simulation and policy frequency), not
at highway-env's default of one policy step per second: the bank's lane-change shapes, weight
floor, detection threshold and noise levels were all tuned on 10 Hz samples. Its process
noise is given per second (``Q_*_per_s``) and scales with the sample time; the rest does not.
``gymnasium.make(..., frequency=None)`` keeps highway-env's own frequencies, and so does a
``policy_frequency`` or ``simulation_frequency`` in ``config``.
"""

from __future__ import annotations

import importlib.abc
import importlib.util
import sys
from types import ModuleType

#: highway-env environments with a ``behavior_id/`` planner id.
HIGHWAY_ENVS = ("highway-v0", "merge-v0", "two-way-v0")
#: Simulation and policy frequency of the registered ids [Hz].
FREQUENCY = 10.0


def register_envs() -> None:
    """Register ``behavior_id/<env>`` for each of :data:`HIGHWAY_ENVS` (idempotent)."""
    import gymnasium as gym

    for name in HIGHWAY_ENVS:
        env_id = f"behavior_id/{name}"
        if env_id not in gym.registry:
            gym.register(env_id,
                         entry_point="behavior_id.adapters.highway.planner_env:BehaviorEnv",
                         kwargs={"env_id": name, "frequency": FREQUENCY})


class _ThenRegister(importlib.abc.Loader):
    """gymnasium's own loader, followed by :func:`register_envs`."""

    def __init__(self, loader: importlib.abc.Loader) -> None:
        self.loader = loader

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType | None:
        return self.loader.create_module(spec)

    def exec_module(self, module: ModuleType) -> None:
        module.__loader__ = module.__spec__.loader = self.loader
        self.loader.exec_module(module)
        register_envs()


class _OnGymnasiumImport(importlib.abc.MetaPathFinder):
    """Finds gymnasium once, through the other finders, and wraps its loader."""

    def find_spec(self, fullname: str, path: object, target: object = None
                  ) -> importlib.machinery.ModuleSpec | None:
        if fullname != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(fullname)
        if spec is not None and spec.loader is not None:
            spec.loader = _ThenRegister(spec.loader)
        return spec


def register_on_gymnasium_import() -> None:
    """Register the ids now if gymnasium is imported, else right after it is (idempotent)."""
    if "gymnasium" in sys.modules:
        register_envs()
    elif not any(isinstance(finder, _OnGymnasiumImport) for finder in sys.meta_path):
        sys.meta_path.insert(0, _OnGymnasiumImport())
