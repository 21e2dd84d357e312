"""A planner's environment: highway-env with behaviors, predictions and the risk map observed.

:class:`BehaviorEnv` is a ``gymnasium.Env`` that runs a highway-env environment under the
:class:`~behavior_id.adapters.highway.observer.ManeuverObserver` and adds to highway-env's own
observation, in a declared ``spaces.Dict``:

* ``vehicles``: the ``k_nearest`` tracked vehicles, nearest first (road-frame distance to the
  ego): ``present`` (1 for a real row, 0 for padding), ``behavior`` (p_straight, p_left,
  p_right), ``state`` (the combined estimate relative to the ego: ``x - x_ego`` [m], ``vx``
  [m/s], ``y - y_ego`` [m], ``vy`` [m/s], ISO 8855 road frame, y to the left) and ``predicted``
  (the mixture's mean position relative to the ego's current one at each horizon time [m]).
  Gymnasium wants finite bounds: speeds are clipped to +-100 m/s, positions to the sensor range
  plus 100 m (and 100 m/s over the horizon for the predictions);
* ``risk_map``: for each action of highway-env's ``DiscreteMetaAction`` (``LANE_LEFT``,
  ``IDLE``, ``LANE_RIGHT``, ``FASTER``, ``SLOWER``): ``p_collision``, ``time_to_conflict``
  [s] (capped at the horizon: a conflict-free action reads the horizon, and its horizon class
  is ``none``), ``horizon`` (index in
  :data:`~behavior_id.core.risk.risk_taxonomy.HORIZONS`) and ``expectation`` (index in
  :data:`~behavior_id.core.risk.risk_taxonomy.EXPECTATIONS`);
* ``action_mask``: 1 for the actions highway-env offers now.

``info["tracks"]`` and ``info["risk_map"]`` are the observer's tables. The ids
``behavior_id/highway-v0``, ``behavior_id/merge-v0`` and ``behavior_id/two-way-v0`` are
registered with ``gymnasium.register`` on ``import behavior_id``; they step at 10 Hz
(``frequency=10``: highway-env's simulation and policy frequency, one measurement every 0.1 s),
not highway-env's default of a policy step every second. Every parameter of the bank (the
lane-change shapes, the weight floor, the detection threshold, the measurement noise) was
tuned on 10 Hz samples; its process noise is given per second (``Q_*_per_s``) and scales with
the sample time, the rest does not. ``frequency=None`` keeps highway-env's own frequencies, and
a ``policy_frequency`` or ``simulation_frequency`` in ``config`` or ``settings`` replaces
``frequency`` altogether.

``render()`` (``render_mode="rgb_array"``) returns highway-env's offscreen frame with every
tracked vehicle coloured by its most likely maneuver and ringed by its risk label.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from behavior_id.adapters.highway.frame_overlay import MANEUVER_COLORS, RING_COLORS, annotate
from behavior_id.adapters.highway.observer import ManeuverObserver
from behavior_id.adapters.highway.scripted_actors import place_actors, trigger_actors
from behavior_id.adapters.highway.traffic_recording import make_env
from behavior_id.config.loading import build
from behavior_id.core.filters.prediction import predict_bank, predict_constant_velocity
from behavior_id.core.risk.pair_risk import RiskSettings
from behavior_id.core.risk.risk_map import ACTIONS
from behavior_id.core.risk.risk_taxonomy import EXPECTATIONS, HORIZONS
from behavior_id.core.tracking.maneuver_bank import LaneChangeShape, ManeuverBankConfig
from behavior_id.core.tracking.measurement_noise import NoiseModel

#: Bound of the observed speeds [m/s] (the observation clips to it).
MAX_SPEED = 100.0
#: highway-env's keys that ``frequency`` sets.
FREQUENCY_KEYS = ("simulation_frequency", "policy_frequency")



class BehaviorEnv(gym.Env):
    """highway-env with the testbed's behaviors, predictions and risk map in the observation.

    Args:
        env_id: The highway-env environment, e.g. ``highway-v0``.
        config: highway-env configuration overrides (unknown keys are errors).
        render_mode: ``None`` or ``"rgb_array"``.
        noise_std: White measurement noise of the observed positions [m].
        noise: A full noise model (white, Brownian, dropouts); overrides ``noise_std``.
        settings: The testbed's highway-env settings (frequencies, vehicle class, duration),
            applied where the environment has the key.
        actors: Scripted vehicles placed at every reset and triggered as time goes on
            (:mod:`behavior_id.adapters.highway.scripted_actors`; a scenario's ``[[actors]]``).
        duration: Episode length [s] after which a step is truncated; ``None`` leaves it to
            highway-env (``highway-v0`` has its own ``duration``; ``merge-v0`` ends when the
            ego crashes or passes the end of the merge, ``two-way-v0`` when it crashes).
        k_nearest: Tracked vehicles in the observation.
        sensor_range: Sensor range around the ego [m].
        risk: Risk settings (horizon, step, thresholds, ``prediction``), or a dict of them
            (loaded as strictly as a scenario file's ``[risk]``: unknown keys, wrong types
            and bad values are errors here, nested ``limits`` included).
        shape: Lane-change shape of the traffic (see ``behavior-id calibrate``).
        bank: Bank settings, or a dict of them (loaded as strictly as ``risk``).
        frequency: highway-env's simulation and policy frequency [Hz]; the registered ids
            pass 10, the rate the bank was tuned at (module docstring). ``None`` keeps
            highway-env's (15 Hz simulation, 1 Hz policy), and so does a
            ``simulation_frequency`` or ``policy_frequency`` in ``config`` or ``settings``.

    Raises:
        ValueError: On a bad argument; the message names it and shows its value.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, env_id: str = "highway-v0", config: dict[str, Any] | None = None,
                 render_mode: str | None = None, *, noise_std: float = 0.05,
                 noise: NoiseModel | None = None, settings: dict[str, Any] | None = None,
                 actors: Sequence[Any] = (), duration: float | None = None,
                 k_nearest: int = 5, sensor_range: float = 200.0,
                 risk: RiskSettings | dict[str, Any] | None = None,
                 shape: LaneChangeShape | None = None,
                 bank: ManeuverBankConfig | dict[str, Any] | None = None,
                 frequency: float | None = None) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode must be None or 'rgb_array'; got {render_mode!r}")
        if config is not None and not isinstance(config, dict):
            raise ValueError(f"config must be a dict of highway-env keys; got {config!r}")
        if not isinstance(k_nearest, int) or isinstance(k_nearest, bool) or k_nearest < 1:
            raise ValueError(f"k_nearest must be an integer >= 1; got {k_nearest!r}")
        if isinstance(risk, dict):
            risk = build(RiskSettings, risk, "risk")  # a ConfigError (ValueError) names it
        elif risk is None:
            risk = RiskSettings()
        elif not isinstance(risk, RiskSettings):
            raise ValueError(f"risk must be a RiskSettings or a dict of its fields; got {risk!r}")
        if isinstance(bank, dict):
            bank = build(ManeuverBankConfig, bank, "bank")
        elif bank is not None and not isinstance(bank, ManeuverBankConfig):
            raise ValueError(f"bank must be a ManeuverBankConfig or a dict of its fields; got "
                             f"{bank!r}")
        if frequency is not None and not (
                isinstance(frequency, int | float) and not isinstance(frequency, bool)
                and math.isfinite(frequency) and frequency > 0):
            raise ValueError(f"frequency must be None or a finite number > 0 [Hz]; got "
                             f"{frequency!r}")
        self.render_mode = render_mode
        self.k_nearest = k_nearest
        if duration is not None and not (isinstance(duration, int | float) and duration > 0):
            raise ValueError(f"duration must be None or > 0 [s]; got {duration!r}")
        self.duration = duration
        self.actors = tuple(actors)
        self._scripted: list[Any] = []
        if noise is None:
            noise = NoiseModel(white_std=noise_std)
        settings = {**(settings or {}), **({"offscreen_rendering": True} if render_mode else {})}
        if frequency is not None and not set(FREQUENCY_KEYS) & (set(config or {}) | set(settings)):
            settings.update(dict.fromkeys(FREQUENCY_KEYS, frequency))
        inner = make_env(env_id, dict(config or {}), settings, render_mode=render_mode)
        action_type = inner.unwrapped.action_type
        offered = tuple(getattr(action_type, "actions", {}).values())
        if offered != ACTIONS:
            inner.close()
            raise ValueError(f"the risk map needs highway-env's DiscreteMetaAction with all of "
                             f"{ACTIONS}; config['action'] gives {type(action_type).__name__} "
                             f"with {offered}")
        self.observer = ManeuverObserver(inner, noise=noise,
                                         sensor_range=sensor_range, shape=shape, bank=bank,
                                         risk=risk)
        self.risk_settings = risk
        self.action_space = inner.action_space
        steps = round(risk.horizon / risk.step)
        k, c = k_nearest, len(ACTIONS)
        box = spaces.Box
        reach = self.observer.sensor_range + MAX_SPEED  # a track's last second beyond range
        self._state_bound = np.array([reach, MAX_SPEED, reach, MAX_SPEED])
        self._predicted_bound = reach + MAX_SPEED * risk.horizon
        self.observation_space = spaces.Dict({
            "original": finite_space(inner.observation_space, inner.unwrapped.observation_type),
            "vehicles": spaces.Dict({
                "present": spaces.MultiBinary(k),
                "behavior": box(0.0, 1.0, (k, 3), np.float64),
                "state": box(-np.tile(self._state_bound, (k, 1)),
                             np.tile(self._state_bound, (k, 1)), (k, 4), np.float64),
                "predicted": box(-self._predicted_bound, self._predicted_bound, (k, steps, 2),
                                 np.float64)}),
            "risk_map": spaces.Dict({
                "p_collision": box(0.0, 1.0, (c,), np.float64),
                "time_to_conflict": box(0.0, risk.horizon, (c,), np.float64),
                "horizon": spaces.MultiDiscrete([len(HORIZONS)] * c),
                "expectation": spaces.MultiDiscrete([len(EXPECTATIONS)] * c)}),
            "action_mask": spaces.MultiBinary(c)})

    @property
    def highway(self) -> Any:
        """The unwrapped highway-env environment."""
        return self.observer.env.unwrapped

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[dict[str, Any], dict[str, Any]]:
        """Reset highway-env, the tracks and the noise generator (seeded from ``seed``)."""
        super().reset(seed=seed)
        self.observer.before_observing = self._place_actors if self.actors else None
        obs, info = self.observer.reset(seed=seed, options=options)
        return self._observation(obs), info

    def _place_actors(self) -> None:
        self._scripted = place_actors(self.highway, self.actors)

    def step(self, action: Any) -> tuple[dict[str, Any], float, bool, bool, dict[str, Any]]:
        """Step highway-env with a meta-action, then observe, identify and assess.

        Raises:
            ValueError: If ``action`` is not in the action space.
        """
        if not self._valid_action(action):
            raise ValueError(f"action must be in the action space {self.action_space} (0 .. "
                             f"{self.action_space.n - 1}: {', '.join(ACTIONS)}); got {action!r}")
        if self.actors:
            trigger_actors(self.highway, self.actors, self._scripted, float(self.highway.time))
        obs, reward, terminated, truncated, info = self.observer.step(action)
        if self.duration is not None and self.highway.time >= self.duration - 1e-9:
            truncated = True
        return self._observation(obs), float(reward), terminated, truncated, info

    def _valid_action(self, action: Any) -> bool:
        try:
            return bool(self.action_space.contains(action))
        except (TypeError, ValueError):
            return False

    def _observation(self, original: Any) -> dict[str, Any]:
        observer, k = self.observer, self.k_nearest
        bank, ego = observer.tracks.bank, observer.ego_state
        risk, s = observer.risk, self.risk_settings
        nearest = np.argsort(np.hypot(bank.x[:, 0] - ego[0], bank.x[:, 2] - ego[2]),
                             kind="stable")[:k]
        steps = round(s.horizon / s.step)
        present = np.zeros(k, dtype=np.int8)
        behavior = np.zeros((k, 3))
        state = np.zeros((k, 4))
        predicted = np.zeros((k, steps, 2))
        if nearest.size:
            m = nearest.size
            present[:m] = 1
            behavior[:m] = bank.maneuver_weights[nearest]
            state[:m] = np.clip(bank.x[nearest] - np.array([ego[0], 0.0, ego[2], 0.0]),
                                -self._state_bound, self._state_bound)
            # as the risk map predicts: the main bank's or the CV filter's tracks
            predict = predict_bank if s.prediction == "behaviors" else predict_constant_velocity
            means, _ = predict(observer.risk_tracks.bank, s.horizon, s.step, nearest).mixture()
            predicted[:m] = np.clip(means[..., [0, 2]] - ego[[0, 2]], -self._predicted_bound,
                                    self._predicted_bound)
        mask = np.zeros(len(ACTIONS), dtype=np.int8)
        mask[list(self.highway.get_available_actions())] = 1
        return {
            "original": original,
            "vehicles": {"present": present, "behavior": behavior, "state": state,
                         "predicted": predicted},
            "risk_map": {
                "p_collision": np.clip(risk.map_p_collision, 0.0, 1.0),
                "time_to_conflict": np.minimum(risk.map_time_to_conflict, s.horizon),
                "horizon": np.array([HORIZONS.index(h) for h in risk.map_horizon.tolist()]),
                "expectation": (risk.map_expectation == EXPECTATIONS[1]).astype(np.int64)},
            "action_mask": mask}

    def render(self) -> np.ndarray | None:
        """highway-env's frame, vehicles coloured by maneuver and ringed by risk label."""
        if self.render_mode is None:
            return None
        highway = self.highway
        tracks = self.observer.tracks
        by_id = {self.observer.vehicle_id(v): v for v in highway.road.vehicles}
        weights = tracks.bank.maneuver_weights
        names = ("straight", "left", "right")
        tracked = set()
        for row, vid in enumerate(tracks.ids.tolist()):
            vehicle = by_id.get(vid)
            if vehicle is not None and vehicle is not highway.vehicle:
                vehicle.color = MANEUVER_COLORS[names[int(np.argmax(weights[row]))]]
                tracked.add(vid)
        for vid, vehicle in by_id.items():
            if vid not in tracked and vehicle is not highway.vehicle:
                vehicle.color = MANEUVER_COLORS["untracked"]
        with _offscreen_video(highway.viewer is None):
            frame = highway.render()
        if highway.viewer is not None and not highway.viewer.enabled:
            # highway-env disables drawing under SDL_VIDEODRIVER=dummy, which gives black
            # frames; offscreen surfaces draw fine, so enable it and draw again
            highway.viewer.enabled = True
            frame = highway.render()
        labels = self.observer.risk.horizon
        rings = [(highway.viewer.sim_surface.pos2pix(*by_id[vid].position), str(label))
                 for vid, label in zip(tracks.ids.tolist(), labels.tolist(), strict=True)
                 if vid in by_id and label in RING_COLORS]
        return annotate(frame, rings, highway.viewer.sim_surface.pix(2.5))

    def close(self) -> None:
        """Close highway-env and its viewer."""
        self.observer.close()


@contextmanager
def _offscreen_video(first: bool) -> Iterator[None]:
    """While highway-env makes its viewer, let SDL take its dummy video driver.

    The frames are offscreen surfaces, which need no display; without a driver named, SDL
    probes Wayland and X11 first, and the Wayland probe prints "XDG_RUNTIME_DIR is invalid or
    not set" on a machine without a desktop session. A driver the user chose is kept, and the
    variable is restored afterwards (SDL reads it once, when the display starts).
    """
    if not first or "SDL_VIDEODRIVER" in os.environ:
        yield
        return
    os.environ["SDL_VIDEODRIVER"] = "dummy"
    try:
        yield
    finally:
        os.environ.pop("SDL_VIDEODRIVER", None)


def finite_space(space: spaces.Space, observation_type: Any) -> spaces.Space:
    """highway-env's observation space with finite bounds, as gymnasium's checker asks.

    highway-env declares ``Box(-inf, inf)`` for its ``Kinematics`` observation even though it
    normalises and clips the features to [-1, 1] by default; that is what we declare when every
    observed feature is clipped or bounded by construction (presence, cos and sin features).
    Other infinite bounds become the dtype's largest finite value, which contains every finite
    observation.
    """
    if not isinstance(space, spaces.Box) or np.all(np.isfinite(space.low) & np.isfinite(
            space.high)):
        return space
    ranged = set(getattr(observation_type, "features_range", None) or ("x", "y", "vx", "vy"))
    bounded = ranged | {"presence", "cos_h", "sin_h", "cos_d", "sin_d"}  # within [-1, 1]
    features = set(getattr(observation_type, "features", ()) or ())
    if (getattr(observation_type, "normalize", False) and getattr(observation_type, "clip", False)
            and features and features <= bounded):
        return spaces.Box(-1.0, 1.0, space.shape, space.dtype)
    big = np.finfo(space.dtype).max
    return spaces.Box(np.clip(space.low, -big, big), np.clip(space.high, -big, big),
                      space.shape, space.dtype)
