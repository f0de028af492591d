"""All simulator parameters in one frozen dataclass (design.md §2, §4; dissertation section 4.4).

Defaults are the dissertation's ``#define``s where it gives one, and the calibrated
choices of ``docs/calibration.md`` where it does not (docs/design.md D3, D9, D11).

Conventions: the world's y axis points up; headings are degrees counter-clockwise
from +x, so a negative ``change_in_angle`` turns clockwise (docs/design.md §2). Sensor 1 of a
fan is its leftmost (most counter-clockwise) cell, sensor N its rightmost.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from robotsim.observation import observation_layout

__all__ = ["ACTION_NAMES", "OBS_NAMES", "SimConfig", "SimConfigError", "obs_names"]

#: Action column order (docs/design.md §2), identical to ``zeigler.robot_schema``.
ACTION_NAMES: tuple[str, str] = ("change_in_speed", "change_in_angle")


class SimConfigError(ValueError):
    """Raised when a :class:`SimConfig` holds an impossible combination of values."""


@dataclass(frozen=True, slots=True)
class SimConfig:
    """Every parameter of the world, robot, sensors, object and tasks.

    Distances are world units, angles degrees, times steps.
    """

    # World (dissertation MAXX, MAXY, OBSTACLE_PROBABILITY; docs/design.md D3)
    maxx: int = 400
    maxy: int = 400
    cell_size: int = 20
    obstacle_density: float = 0.10
    start_clear_radius: float = 40.0
    object_clear_radius: float = 40.0
    corridor_half_width: float = 20.0
    # Robot start, "in front of the path" (section 4.1.3)
    start_y: float = 40.0
    start_x_range: tuple[float, float] = (0.3, 0.7)
    start_heading_jitter: float = 15.0
    initial_speed: int = 0
    # Kinematics (MAX_SPEED, CHANGE_IN_SPEED, MAX_ANGLE_CHANGE, INITIAL_ANGLE)
    max_speed: int = 40
    change_in_speed: int = 5
    max_angle_change: int = 10
    initial_angle: float = 90.0
    # Sonar (NO_OF_SENSORS, VIEWING_ANGLE_OF_SENSOR, RANGE_OF_SENSOR, STEP_OF_RANGE, NO_OBSTACLE)
    no_of_sensors: int = 7
    viewing_angle: float = 10.0
    rays_per_cell: int = 2
    range_of_sensor: int = 200
    step_of_range: int = 10
    no_obstacle: int = 220
    # Sonar noise (section 4.1.2): Gaussian, miss, ghost
    sonar_noise_sd: float = 2.5
    sonar_miss_prob: float = 0.02
    sonar_ghost_prob: float = 0.01
    # Object sensors (NO_OF_OBJECT_SENSORS; width per sensor docs/design.md D11)
    no_of_object_sensors: int = 3
    object_sensor_width: float = 30.0
    object_sensor_range: int = 200
    object_noise_sd: float = 2.5
    object_miss_prob: float = 0.02
    # Moving object (docs/design.md D11)
    object_speed: float = 6.0
    object_start_distance: tuple[float, float] = (60.0, 100.0)
    object_start_heading_jitter: float = 30.0
    object_max_turn: float = 8.0
    object_turn_sd: float = 4.0
    object_turn_persistence: float = 0.8
    object_lookahead: float = 80.0
    object_probe_angle: float = 30.0
    object_wall_margin: float = 15.0
    # Episodes and tasks (MAX_STEP; docs/design.md D9)
    max_step: int = 100
    min_distance: float = 150.0
    #: scale a failed avoid/combined episode's payoff by the share of min_distance reached
    #: (docs/fidelity.md: without it a robot that stops outscores one that moves and crashes)
    distance_shaping: bool = True

    def __post_init__(self) -> None:
        problems: list[str] = []
        if self.maxx % self.cell_size or self.maxy % self.cell_size:
            problems.append(
                f"cell_size {self.cell_size} must divide maxx {self.maxx} and maxy {self.maxy}"
            )
        if not 0.0 <= self.obstacle_density <= 1.0:
            problems.append(f"obstacle_density {self.obstacle_density} is not in 0..1")
        if self.max_speed % self.change_in_speed:
            problems.append("change_in_speed must divide max_speed")
        if not 0 <= self.initial_speed <= self.max_speed or (
            self.initial_speed % self.change_in_speed
        ):
            problems.append(f"initial_speed {self.initial_speed} is off the speed grid")
        if self.range_of_sensor % self.step_of_range or self.no_obstacle <= self.range_of_sensor:
            problems.append("range_of_sensor must be a multiple of step_of_range below no_obstacle")
        if self.object_sensor_range > self.range_of_sensor:
            problems.append("object_sensor_range must not exceed range_of_sensor (same grid)")
        if self.no_of_sensors < 1 or self.no_of_object_sensors < 1 or self.rays_per_cell < 1:
            problems.append("sensor counts must be positive")
        if self.object_sensor_width * self.no_of_object_sensors > 360.0:
            problems.append("object sensors cover more than 360 degrees")
        if not 0.0 <= self.object_speed < self.max_speed:
            problems.append("object_speed must be below max_speed (docs/design.md §4)")
        for name in ("sonar_miss_prob", "sonar_ghost_prob", "object_miss_prob"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                problems.append(f"{name} is not a probability")
        if self.max_step < 2:
            problems.append("max_step must be at least 2")
        if problems:
            raise SimConfigError("invalid SimConfig: " + "; ".join(problems))

    @property
    def grid_shape(self) -> tuple[int, int]:
        """Obstacle grid shape ``(rows along y, columns along x)``."""
        return (self.maxy // self.cell_size, self.maxx // self.cell_size)

    @property
    def sonar_offsets(self) -> tuple[float, ...]:
        """Centre of each sonar cell relative to the heading, sonar 1 (leftmost) first."""
        return _fan(self.no_of_sensors, self.viewing_angle)

    @property
    def object_offsets(self) -> tuple[float, ...]:
        """Centre of each object sensor relative to the heading, o_s_1 (leftmost) first."""
        return _fan(self.no_of_object_sensors, self.object_sensor_width)

    @property
    def ray_offsets(self) -> tuple[float, ...]:
        """Every sonar ray's angle from the heading, cell by cell, ``rays_per_cell`` each."""
        r = self.rays_per_cell
        inner = [self.viewing_angle * ((k + 0.5) / r - 0.5) for k in range(r)]
        return tuple(c + d for c in self.sonar_offsets for d in inner)

    @property
    def n_obs(self) -> int:
        """Number of observation columns (:func:`robotsim.observation.observation_layout`)."""
        return observation_layout(self).n_obs

    def noiseless(self) -> SimConfig:
        """This configuration with all sensor noise off (for exact tests)."""
        return dataclasses.replace(
            self,
            sonar_noise_sd=0.0,
            sonar_miss_prob=0.0,
            sonar_ghost_prob=0.0,
            object_noise_sd=0.0,
            object_miss_prob=0.0,
        )

    def replace(self, **changes: object) -> SimConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


def _fan(n: int, width: float) -> tuple[float, ...]:
    centre = (n + 1) / 2.0
    return tuple((centre - i) * width for i in range(1, n + 1))


def obs_names(config: SimConfig | None = None) -> tuple[str, ...]:
    """Observation column names (:func:`robotsim.observation.observation_layout`)."""
    return observation_layout(config or SimConfig()).names


#: Observation column names for the default configuration.
OBS_NAMES: tuple[str, ...] = obs_names()
