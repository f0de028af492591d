"""SimConfig validation and derived values; the package's import-time weight."""

from __future__ import annotations

import subprocess
import sys

import pytest

from robotsim import SimConfig, SimConfigError, obs_names


@pytest.mark.parametrize(
    "changes",
    [
        {"cell_size": 30},
        {"obstacle_density": 1.5},
        {"initial_speed": 7},
        {"object_speed": 40.0},
        {"sonar_miss_prob": -0.1},
        {"object_sensor_range": 300},
    ],
    ids=["cell", "density", "speed-grid", "object-speed", "prob", "range"],
)
def test_invalid_config(changes: dict[str, object]) -> None:
    with pytest.raises(SimConfigError, match="invalid SimConfig"):
        SimConfig(**changes)  # type: ignore[arg-type]


def test_derived_values() -> None:
    c = SimConfig()
    assert c.grid_shape == (20, 20)
    assert c.sonar_offsets == (30.0, 20.0, 10.0, 0.0, -10.0, -20.0, -30.0)
    assert len(c.ray_offsets) == 7 * c.rays_per_cell
    assert c.object_offsets == (30.0, 0.0, -30.0)
    assert len(obs_names(c)) == c.n_obs == 14
    assert obs_names(SimConfig(no_of_sensors=5))[1:6] == tuple(f"asonar_{i}" for i in range(1, 6))


def test_import_is_light() -> None:
    code = "import robotsim, sys; print('matplotlib' in sys.modules, 'gymnasium' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]
