"""The supervisor's default limits, declared once and without pydantic: the defaults of the
scenario's :class:`agent.scenario.controllers.SupervisorSpec` and of the supervisor's own
:class:`agent.safety.safe_following.SupervisorParams` (which an onboard agent builds without
importing pydantic), and the hardest brake of the plant's orphan driver
(``simulator_bridge.plant_process.lockstep``).
"""

from __future__ import annotations

from typing import Final

__all__ = ["COMFORT_DECEL_MPS2", "COMFORT_JERK_MPS3", "EMERGENCY_DECEL_MPS2",
           "EMERGENCY_JERK_MPS3", "HOLD_MARGIN_M"]

EMERGENCY_DECEL_MPS2: Final = 6.0
"""Emergency deceleration [m/s^2]."""
EMERGENCY_JERK_MPS3: Final = 10.0
"""Jerk of an emergency brake application [m/s^3]."""
COMFORT_DECEL_MPS2: Final = 3.0
"""Deceleration of a comfortable hold [m/s^2]."""
COMFORT_JERK_MPS3: Final = 3.0
"""Jerk of a comfortable hold [m/s^3]."""
HOLD_MARGIN_M: Final = 0.5
"""A held vehicle's front stops this far before the stop line [m]."""
