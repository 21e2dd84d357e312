"""gymnasium ids of the planner environment, registered on ``import behavior_id``.

``gymnasium.make("behavior_id/highway-v0", config={...}, k_nearest=5, ...)`` builds a
:class:`~behavior_id.adapters.highway.planner_env.BehaviorEnv` around highway-env's ``highway-v0``;
likewise ``merge-v0`` and ``two-way-v0``. Only gymnasium is imported here: the environment
module (and highway-env) load when an id is made.

The ids step at :data:`FREQUENCY` = 10 Hz (highway-env's simulation and policy frequency), not
at highway-env's default of one policy step per second: the bank's lane-change shapes, weight
floor, detection threshold and noise levels were all tuned on 10 Hz samples. Its process
noise is given per second (``Q_*_per_s``) and scales with the sample time; the rest does not.
``gymnasium.make(..., frequency=None)`` keeps highway-env's own frequencies, and so does a
``policy_frequency`` or ``simulation_frequency`` in ``config``.
"""

from __future__ import annotations

import gymnasium as gym

#: highway-env environments with a ``behavior_id/`` planner id.
HIGHWAY_ENVS = ("highway-v0", "merge-v0", "two-way-v0")
#: Simulation and policy frequency of the registered ids [Hz].
FREQUENCY = 10.0


def register_envs() -> None:
    """Register ``behavior_id/<env>`` for each of :data:`HIGHWAY_ENVS` (idempotent)."""
    for name in HIGHWAY_ENVS:
        env_id = f"behavior_id/{name}"
        if env_id not in gym.registry:
            gym.register(env_id, entry_point="behavior_id.adapters.highway.planner_env:BehaviorEnv",
                         kwargs={"env_id": name, "frequency": FREQUENCY})
