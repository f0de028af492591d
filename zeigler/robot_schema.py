"""The robot's schema: sensor and action domains from the dissertation's ``#define``s (SPEC §2)."""

from __future__ import annotations

from dataclasses import dataclass

from rulelang.schema import Domain, Schema, Variable

__all__ = ["ROBOT_ALIASES", "RobotSchemaParams", "robot_schema"]

#: SPEC D2: ``change_in_direction`` is the text's synonym of ``change_in_angle``.
ROBOT_ALIASES = {"change_in_direction": "change_in_angle"}


@dataclass(frozen=True, slots=True)
class RobotSchemaParams:
    """The dissertation's section 4.4 constants that shape the schema."""

    no_of_sensors: int = 7
    no_of_object_sensors: int = 3
    range_of_sensor: int = 200
    step_of_range: int = 10
    no_obstacle: int = 220
    max_speed: int = 40
    change_in_speed: int = 5
    max_angle_change: int = 10
    max_step: int = 100
    internal: bool = True


def robot_schema(params: RobotSchemaParams | None = None) -> Schema:
    """Schema of SPEC §2: speed, asonar_1..7, o_s_1..3, last_turn/time/steps; two actions."""
    p = params or RobotSchemaParams()
    sonar = Domain(0, p.range_of_sensor, p.step_of_range, (p.no_obstacle,))
    sensors = [Variable("speed", Domain(0, p.max_speed, p.change_in_speed))]
    sensors += [Variable(f"asonar_{i}", sonar) for i in range(1, p.no_of_sensors + 1)]
    sensors += [Variable(f"o_s_{i}", sonar) for i in range(1, p.no_of_object_sensors + 1)]
    if p.internal:
        sensors += [
            Variable(
                "last_turn", Domain(-p.max_angle_change, p.max_angle_change, p.max_angle_change)
            ),
            Variable("time", Domain(0, p.max_step, 1)),
            Variable("steps", Domain(0, p.max_step, 1)),
        ]
    actions = (
        Variable(
            "change_in_speed", Domain(-p.change_in_speed, p.change_in_speed, p.change_in_speed)
        ),
        Variable(
            "change_in_angle",
            Domain(-p.max_angle_change, p.max_angle_change, p.max_angle_change),
        ),
    )
    return Schema(tuple(sensors), actions, ROBOT_ALIASES)
