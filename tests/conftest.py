"""Shared fixtures: the shipped plants and a way to write plant files."""

import textwrap

import pytest

from invpend import load_plant, plant_names

GOOD_PLANT = """\
name = "test rig"
source = "written by the test"
gravity = 9.81
[cart]
mass = 0.5
viscous_friction = 0.1
travel = 0.8
[pendulum]
mass = 0.2
com_distance = 0.3
viscous_friction = 0.001
[motor]
torque_constant = 0.008
back_emf_constant = 0.008
resistance = 2.5
inductance = 0.0
rotor_inertia = 4e-7
gear_ratio = 4.0
pinion_radius = 0.006
voltage_limit = 6.0
"""


@pytest.fixture(params=plant_names())
def shipped_plant(request):
    return load_plant(request.param)


@pytest.fixture
def write_plant(tmp_path):
    """Write TOML text to a plant file in tmp_path and return its path."""

    def write(text: str, name: str = "rig.toml"):
        path = tmp_path / name
        path.write_text(textwrap.dedent(text), encoding="utf-8")
        return path

    return write


def shipped_variants():
    """Every shipped plant as a pytest param; motor plants also with the other inductance (0 or 0.18 mH)."""
    for name in plant_names():
        plant = load_plant(name)
        yield pytest.param(plant, id=name)
        if plant.motor is not None:
            other = 0.0 if plant.has_current_state else 0.18e-3
            yield pytest.param(plant.with_values({"motor.inductance": other}), id=f"{name}-L={other:g}")


class StopAfter:
    """A progress bar whose user presses Ctrl-C after n samples."""

    def __init__(self, n):
        self.n = n

    def update(self, k):
        self.n -= k
        if self.n <= 0:
            raise KeyboardInterrupt
