"""highway-env vehicle classes with a chosen lane-change duration.

highway-env's lateral controller (``TAU_LATERAL = 0.6 s``, ``TAU_HEADING = 0.2 s``) completes a
lane change in about 1 s; real highway lane changes last about 5-6 s. A scenario sets the time
constants, and this module makes an ``IDMVehicle`` subclass with them, importable by path for
highway-env's ``other_vehicles_type`` setting.
"""

from __future__ import annotations

from highway_env.vehicle.behavior import IDMVehicle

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
