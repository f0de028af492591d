"""The robot's schema: sensor and action domains of a simulator configuration (docs/design.md §2).

The simulator's ``SimConfig`` (the dissertation's ``#define``s and the calibrated
choices) is the one source of the numbers, and its observation layout
(``robotsim.observation``) of the sensors, their order and their values; this module
states them as a :class:`rulelang.schema.Schema`, in the simulator's observation and
action column order.
"""

from __future__ import annotations

from robotsim.config import SimConfig
from robotsim.observation import observation_layout
from rulelang.schema import Domain, Schema, Variable

__all__ = ["ROBOT_ALIASES", "robot_schema"]

#: docs/design.md D2: ``change_in_direction`` is the text's synonym of ``change_in_angle``.
ROBOT_ALIASES = {"change_in_direction": "change_in_angle"}


def robot_schema(sim: SimConfig | None = None) -> Schema:
    """Schema of design.md §2: the layout's sensors (speed, asonar_1..7, o_s_1..3,
    last_turn/time/steps) with their values; two actions."""
    p = sim or SimConfig()
    sensors = tuple(
        Variable(s.name, Domain(s.lo, s.hi, s.step, s.extra)) for s in observation_layout(p).sensors
    )
    turn = Domain(-p.max_angle_change, p.max_angle_change, p.max_angle_change)
    actions = (
        Variable(
            "change_in_speed", Domain(-p.change_in_speed, p.change_in_speed, p.change_in_speed)
        ),
        Variable("change_in_angle", turn),
    )
    return Schema(sensors, actions, ROBOT_ALIASES)
