"""The observation layout: each sensor's column, values and role, the noise draws (design.md §2).

The observation is a positional int64 vector. :func:`observation_layout` is the one
place that says, for a :class:`~robotsim.config.SimConfig`, which sensor each column
holds, the values it takes (the schema's domain and the Gymnasium bounds), which
sensors are internal (covering never conditions on them) or clocks (the racing
operators do not either), and which of an episode's noise draws each noisy sensor
reads. The simulators, their kernels (through :attr:`ObservationLayout.columns`), the
controllers, the Gymnasium spaces, the pictures and ``zeigler``'s schema and covering
exclusions all read it.

The columns computed from the robot's state without noise are written by
:meth:`ObservationLayout.write_state` (numpy), ``robotsim._jit.state_row`` (the
kernels) and ``robotsim.reference`` (the plain simulator), which tests hold equal.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

if TYPE_CHECKING:
    from robotsim.config import SimConfig

__all__ = ["Columns", "ObservationLayout", "RobotState", "Sensor", "observation_layout"]


@dataclass(frozen=True, slots=True)
class Sensor:
    """One observation column: its name, its values ``lo, lo + step, …, hi`` and ``extra``,
    and its role.

    Attributes:
        group: the sensors read together (``sonar``, ``object``; a lone sensor's name).
        internal: covering never conditions on it (docs/design.md §2, §3).
        clock: it counts steps: the racing operators do not condition on it (§8.4).
        remembers: the action whose last value it holds (the racing ``hold`` operator).
    """

    name: str
    group: str
    lo: int
    hi: int
    step: int = 1
    extra: tuple[int, ...] = ()
    internal: bool = False
    clock: bool = False
    remembers: str | None = None

    @property
    def low(self) -> int:
        """The least value the column takes."""
        return min((self.lo, *self.extra))

    @property
    def high(self) -> int:
        """The greatest value the column takes."""
        return max((self.hi, *self.extra))


class Columns(NamedTuple):
    """The layout's positions as the numba kernels take them (``robotsim._jit``): the
    first column of each sensor group, and the first draw of each noise group in an
    episode's step of normals (``*_normals``) and of uniforms (the others)."""

    speed: int
    sonar: int
    objects: int
    last_turn: int
    time: int
    steps: int
    sonar_normals: int
    object_normals: int
    sonar_miss: int
    sonar_ghost: int
    ghost_distance: int
    object_miss: int


class RobotState(Protocol):
    """The B robots' state arrays (``robotsim.batch.BatchSim``, ``robotsim.robot.RobotArrays``)."""

    @property
    def x(self) -> np.ndarray: ...
    @property
    def y(self) -> np.ndarray: ...
    @property
    def heading(self) -> np.ndarray: ...
    @property
    def speed(self) -> np.ndarray: ...
    @property
    def last_turn(self) -> np.ndarray: ...
    @property
    def moved(self) -> np.ndarray: ...
    @property
    def distance(self) -> np.ndarray: ...
    @property
    def max_disp(self) -> np.ndarray: ...
    @property
    def bumps(self) -> np.ndarray: ...


@dataclass(frozen=True, slots=True)
class ObservationLayout:
    """The observation's columns and the noise draws of one step (docs/design.md §2).

    Column positions are ints (one column) and slices (a group); noise positions are
    slices into an episode's step of ``n_normals`` standard normals and ``n_uniforms``
    U(0,1) draws (``robotsim.world.Scenarios``): sonar noise and object-sensor noise;
    sonar miss, ghost, ghost distance and object-sensor miss.
    """

    sensors: tuple[Sensor, ...]
    speed: int
    sonar: slice
    objects: slice
    last_turn: int
    time: int
    steps: int
    n_normals: int
    n_uniforms: int
    sonar_normals: slice
    object_normals: slice
    sonar_miss: slice
    sonar_ghost: slice
    ghost_distance: slice
    object_miss: slice

    def __hash__(self) -> int:
        # slices are not hashable before Python 3.12; the sensors and the draws fix them
        return hash((self.sensors, self.n_normals, self.n_uniforms))

    @property
    def n_obs(self) -> int:
        """Number of observation columns."""
        return len(self.sensors)

    @property
    def names(self) -> tuple[str, ...]:
        """Column names in order (the sensor order of ``zeigler.robot_schema``)."""
        return tuple(s.name for s in self.sensors)

    @property
    def low(self) -> tuple[int, ...]:
        """Each column's least value (the Gymnasium space's ``low``)."""
        return tuple(s.low for s in self.sensors)

    @property
    def high(self) -> tuple[int, ...]:
        """Each column's greatest value (the Gymnasium space's ``high``)."""
        return tuple(s.high for s in self.sensors)

    @property
    def sonar_names(self) -> tuple[str, ...]:
        """The sonar cells' names, sonar 1 (leftmost) first."""
        return self.names[self.sonar]

    @property
    def object_names(self) -> tuple[str, ...]:
        """The object sensors' names, o_s_1 (leftmost) first."""
        return self.names[self.objects]

    @property
    def internal_names(self) -> tuple[str, ...]:
        """Sensors covering never conditions on."""
        return tuple(s.name for s in self.sensors if s.internal)

    @property
    def clock_names(self) -> tuple[str, ...]:
        """Sensors that count steps."""
        return tuple(s.name for s in self.sensors if s.clock)

    @property
    def memory(self) -> dict[str, str]:
        """Each sensor that holds an action's last value, with that action."""
        return {s.name: s.remembers for s in self.sensors if s.remembers is not None}

    def column(self, name: str) -> int:
        """The column of sensor ``name``."""
        return self.names.index(name)

    @property
    def columns(self) -> Columns:
        """The positions for the kernels."""
        return Columns(
            self.speed,
            self.sonar.start,
            self.objects.start,
            self.last_turn,
            self.time,
            self.steps,
            self.sonar_normals.start,
            self.object_normals.start,
            self.sonar_miss.start,
            self.sonar_ghost.start,
            self.ghost_distance.start,
            self.object_miss.start,
        )

    def write_state(self, obs: np.ndarray, rows: np.ndarray, t: int, robot: RobotState) -> None:
        """The columns computed from the robot's state, without noise, of ``rows`` at step ``t``."""
        obs[rows, self.speed] = robot.speed[rows]
        obs[rows, self.last_turn] = robot.last_turn[rows]
        obs[rows, self.time] = t
        obs[rows, self.steps] = robot.moved[rows]


def _sensors(c: SimConfig) -> tuple[Sensor, ...]:
    """The sensors in column order (docs/design.md §2)."""
    sonar = (0, c.range_of_sensor, c.step_of_range, (c.no_obstacle,))
    turn = (-c.max_angle_change, c.max_angle_change, c.max_angle_change)
    return (
        Sensor("speed", "speed", 0, c.max_speed, c.change_in_speed),
        *(Sensor(f"asonar_{i}", "sonar", *sonar) for i in range(1, c.no_of_sensors + 1)),
        *(Sensor(f"o_s_{i}", "object", *sonar) for i in range(1, c.no_of_object_sensors + 1)),
        Sensor("last_turn", "last_turn", *turn, internal=True, remembers="change_in_angle"),
        Sensor("time", "time", 0, c.max_step, 1, internal=True, clock=True),
        Sensor("steps", "steps", 0, c.max_step, 1, internal=True, clock=True),
    )


def _spans(groups: tuple[tuple[str, int], ...]) -> dict[str, slice]:
    """Consecutive slices of the given sizes, by name."""
    out, lo = {}, 0
    for name, n in groups:
        out[name] = slice(lo, lo + n)
        lo += n
    return out


def _groups(sensors: tuple[Sensor, ...]) -> dict[str, slice]:
    """Each group's columns; a group's sensors must be consecutive."""
    names = tuple(dict.fromkeys(s.group for s in sensors))
    spans = _spans(tuple((g, sum(s.group == g for s in sensors)) for g in names))
    for k, s in enumerate(sensors):
        if not spans[s.group].start <= k < spans[s.group].stop:
            raise ValueError(f"the {s.group} sensors are not consecutive columns")
    return spans


@cache
def observation_layout(config: SimConfig) -> ObservationLayout:
    """The observation layout of ``config`` (one value per configuration)."""
    sensors = _sensors(config)
    col = _groups(sensors)
    ns, no = config.no_of_sensors, config.no_of_object_sensors
    nrm = _spans((("sonar", ns), ("object", no)))
    uni = _spans((("miss", ns), ("ghost", ns), ("ghost_distance", ns), ("object_miss", no)))
    return ObservationLayout(
        sensors=sensors,
        speed=col["speed"].start,
        sonar=col["sonar"],
        objects=col["object"],
        last_turn=col["last_turn"].start,
        time=col["time"].start,
        steps=col["steps"].start,
        n_normals=nrm["object"].stop,
        n_uniforms=uni["object_miss"].stop,
        sonar_normals=nrm["sonar"],
        object_normals=nrm["object"],
        sonar_miss=uni["miss"],
        sonar_ghost=uni["ghost"],
        ghost_distance=uni["ghost_distance"],
        object_miss=uni["object_miss"],
    )
