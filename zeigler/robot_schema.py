"""The robot's schema: sensor and action domains of a simulator configuration (docs/design.md §2).

The simulator's ``SimConfig`` (the dissertation's ``#define``s and the calibrated
choices) is the one source of the numbers; this module states them as a
:class:`rulelang.schema.Schema`, in the simulator's observation and action column order.
"""

from __future__ import annotations

from robotsim.config import SimConfig
from rulelang.schema import Domain, Schema, Variable

__all__ = ["ROBOT_ALIASES", "robot_schema"]

#: docs/design.md D2: ``change_in_direction`` is the text's synonym of ``change_in_angle``.
ROBOT_ALIASES = {"change_in_direction": "change_in_angle"}


def robot_schema(sim: SimConfig | None = None) -> Schema:
    """Schema of design.md §2: speed, asonar_1..7, o_s_1..3, last_turn/time/steps; two actions."""
    p = sim or SimConfig()
    sonar = Domain(0, p.range_of_sensor, p.step_of_range, (p.no_obstacle,))
    turn = Domain(-p.max_angle_change, p.max_angle_change, p.max_angle_change)
    sensors = [Variable("speed", Domain(0, p.max_speed, p.change_in_speed))]
    sensors += [Variable(f"asonar_{i}", sonar) for i in range(1, p.no_of_sensors + 1)]
    sensors += [Variable(f"o_s_{i}", sonar) for i in range(1, p.no_of_object_sensors + 1)]
    sensors += [
        Variable("last_turn", turn),
        Variable("time", Domain(0, p.max_step, 1)),
        Variable("steps", Domain(0, p.max_step, 1)),
    ]
    actions = (
        Variable(
            "change_in_speed", Domain(-p.change_in_speed, p.change_in_speed, p.change_in_speed)
        ),
        Variable("change_in_angle", turn),
    )
    return Schema(tuple(sensors), actions, ROBOT_ALIASES)
