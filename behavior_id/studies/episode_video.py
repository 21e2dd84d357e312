"""An episode of the risk-aware planner as an animated GIF (``behavior-id render``).

The scenario's environment, configuration, scripted actors, first lane-change setting and first
noise level run in a :class:`~behavior_id.adapters.highway.planner_env.BehaviorEnv` with
``render_mode="rgb_array"``; the MMAE-fed planner drives the ego. Every frame is highway-env's
offscreen image with each tracked vehicle coloured by its most likely maneuver and ringed by
its risk label (:mod:`behavior_id.adapters.highway.frame_overlay`).
"""

from __future__ import annotations

import os
from pathlib import Path

from PIL import Image
from tqdm import tqdm

from behavior_id.config.loading import ConfigError
from behavior_id.runtime.atomic_io import write_with
from behavior_id.studies.traffic import Scenario, shapes

#: highway-env's frame size [px] for the videos (its default is 600 x 150).
FRAME = {"screen_width": 900, "screen_height": 200}


def frames(scenario: Scenario, seed: int, seconds: float | None = None,
           progress: bool = False) -> list:
    """The RGB frames of one episode, one per step (the first after the reset).

    Args:
        scenario: The scenario.
        seed: The episode's seed (>= 0).
        seconds: Length [s] (default the scenario's duration).
        progress: Show a progress bar over the steps.
    """
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # offscreen: no window needed
    from behavior_id.adapters.highway.planner_env import BehaviorEnv
    from behavior_id.adapters.highway.traffic_recording import env_settings
    from behavior_id.studies import planning

    setting = scenario.lane_change[0]
    # the lane-change shape of `behavior-id run`'s calibration cache (results/<scenario>/,
    # as run's default output); a missing or outdated one is calibrated first, with its bar
    shape = shapes(scenario, Path("results") / scenario.scenario, progress)[setting.name]
    env = BehaviorEnv(scenario.env, planning.planner_config(scenario), render_mode="rgb_array",
                      noise=scenario.noise[0].model(),
                      settings={**env_settings(scenario, setting), **FRAME},
                      sensor_range=scenario.sensor_range, risk=scenario.risk, shape=shape,
                      bank=scenario.bank, actors=scenario.actors, duration=scenario.duration)
    obs, _ = env.reset(seed=seed)
    out = [env.render()]
    steps = scenario.steps if seconds is None else round(seconds * scenario.frequency)
    for _ in tqdm(range(steps), desc=f"{scenario.scenario} render", unit="step",
                  disable=not progress):
        action = planning.planner_action(obs, env.highway)
        obs, _, terminated, truncated, _ = env.step(action)
        out.append(env.render())
        if terminated or truncated:
            break
    env.close()
    return out


def render(scenario: Scenario, path: str | Path, seed: int = 0,
           seconds: float | None = None, progress: bool = False) -> Path:
    """Write the episode's GIF atomically (real time: one frame per step).

    Args:
        scenario: The scenario.
        path: The GIF.
        seed: The episode's seed, an integer >= 0.
        seconds: Length [s] (default the scenario's duration).
        progress: Show a progress bar over the steps.

    Raises:
        ConfigError: On a bad seed, length or file name, before any work.
    """
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"--seed must be an integer >= 0; got {seed!r}")
    if seconds is not None and not seconds > 0:
        raise ConfigError(f"--seconds must be > 0; got {seconds!r}")
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ConfigError(f"--out must name a .gif file; got {str(path)!r}")
    images = [Image.fromarray(frame) for frame in frames(scenario, seed, seconds, progress)]
    duration = round(1000 * scenario.dt)  # [ms] per frame
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_with(path, lambda tmp: images[0].save(
        tmp, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0))
