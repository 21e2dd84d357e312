"""behavior_id: identify and predict the maneuvers of traffic participants (MMAE)."""

from behavior_id.adapters.highway.registration import register_on_gymnasium_import
from behavior_id.core.filters.mmae_bank import MMAEBank
from behavior_id.core.models.constant_velocity import ConstantVelocity
from behavior_id.core.models.lane_change import SinusoidalLaneChange

__all__ = ["ConstantVelocity", "MMAEBank", "SinusoidalLaneChange"]
__version__ = "0.1.0"

register_on_gymnasium_import()  # behavior_id/highway-v0, ... for gymnasium.make
