"""highway-env vehicle classes: a chosen lane-change duration, and an IDM/MOBIL ego.

highway-env's lateral controller (``TAU_LATERAL = 0.6 s``, ``TAU_HEADING = 0.2 s``) completes a
lane change in about 1 s; real highway lane changes last about 5-6 s. A scenario sets the time
constants, and this module makes an ``IDMVehicle`` subclass with them, importable by path for
highway-env's ``other_vehicles_type`` setting.

:class:`IDMEgo` is highway-env's IDM/MOBIL driver in the ego's place (the sensor car of a
traffic run, the ``idm_mobil`` row of ``behavior-id plan``).
"""

from __future__ import annotations

from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.controller import MDPVehicle

from behavior_id.core.argument_checks import positive_scalar


def lane_change_vehicle(tau_lateral: float, tau_heading: float) -> str:
    """Return the import path of an ``IDMVehicle`` subclass with these lateral time constants.

    Args:
        tau_lateral: Time constant of the lateral position controller [s].
        tau_heading: Time constant of the heading controller [s].

    Returns:
        A path such as ``"behavior_id.adapters.highway.vehicle_classes.IDMVehicle_lat3_head1"``.
    """
    tau_lateral = positive_scalar("tau_lateral", tau_lateral)
    tau_heading = positive_scalar("tau_heading", tau_heading)
    name = f"IDMVehicle_lat{tau_lateral:g}_head{tau_heading:g}".replace(".", "p")
    if name not in globals():
        globals()[name] = type(name, (IDMVehicle,), {
            "TAU_LATERAL": tau_lateral, "KP_LATERAL": 1.0 / tau_lateral,
            "TAU_HEADING": tau_heading, "KP_HEADING": 1.0 / tau_heading,
            "TAU_PURSUIT": 0.5 * tau_heading, "__module__": __name__,
        })
    return f"{__name__}.{name}"


class IDMEgo(IDMVehicle):
    """highway-env's IDM/MOBIL driver as the ego: it ignores the meta-action it is given.

    It keeps the discrete target speeds of the meta-action ego it replaced, and the index of
    its speed among them, only so that highway-env can still list the meta-actions on offer
    (an environment's action mask); they do not steer it.
    """

    target_speeds = MDPVehicle.DEFAULT_TARGET_SPEEDS

    @property
    def speed_index(self) -> int:
        """Index of the nearest discrete target speed (highway-env's ``speed_to_index``)."""
        return MDPVehicle.speed_to_index(self, self.speed)
