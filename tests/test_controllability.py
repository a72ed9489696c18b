"""Controllability: the PBH test of invpend.validate, and the report's second verdict."""

import json

import numpy as np
import pytest
from conftest import GOOD_PLANT, shipped_variants

from invpend import linearize, load_plant
from invpend.cli import main
from invpend.validate import CONTROLLABILITY_TOLERANCE, controllability

# A pendulum balanced on its pivot: the centre of mass on the axis (com_distance = 0, the
# inertia given). The cart then exerts no torque on it (the coupling m·l·cos θ·ẍ is 0) and
# gravity none either, so θ and θ̇ move only under pivot friction, whatever u does: θ is
# not controllable from u, while both models still describe the same (decoupled) physics.
BALANCED_ON_PIVOT = GOOD_PLANT.replace("com_distance = 0.3\n", "com_distance = 0.0\ninertia = 0.006\n")


@pytest.mark.parametrize("plant", list(shipped_variants()))
@pytest.mark.parametrize("about", ["upright", "hanging"])
def test_every_shipped_plant_is_controllable(plant, about):
    """Measured margins 0.059 to 0.24, with and without inductance: six decades above the tolerance."""
    result = controllability(*linearize(plant, about), plant.state_names)
    assert result.controllable and result.margin > 1e-2 and result.uncontrollable == ()


def test_the_raw_controllability_matrix_rank_is_what_failed():
    """Why PBH: with inductance the raw rank of ctrb(A, B) reads 1 of 5 (singular values 20 decades apart)."""
    import control

    plant = load_plant("quanser_ip01").with_values({"motor.inductance": 0.18e-3})
    A, B = linearize(plant)
    assert np.linalg.matrix_rank(control.ctrb(A, B)) < 5
    assert controllability(A, B).controllable


@pytest.mark.parametrize("inductance", [0.0, 0.18e-3])
def test_the_margin_does_not_depend_on_units(inductance):
    """The same plant in mm, degrees, mm/s, deg/s (and mA), with u in mV: the same margin to 1e-3."""
    A, B = linearize(load_plant("quanser_ip01").with_values({"motor.inductance": inductance}))
    T = np.diag([1e3, np.rad2deg(1.0), 1e3, np.rad2deg(1.0), 1e3][: A.shape[0]])
    scaled = controllability(T @ A @ np.linalg.inv(T), T @ B / 1e3)
    assert scaled.margin == pytest.approx(controllability(A, B).margin, rel=1e-3)


def test_an_input_that_reaches_one_of_two_modes():
    """Two decoupled first-order modes, u drives only the first: the second is not controllable."""
    result = controllability(np.diag([-1.0, -2.0]), np.array([[1.0], [0.0]]), ("a", "b"))
    assert not result.controllable and result.margin <= CONTROLLABILITY_TOLERANCE
    assert result.uncontrollable == ((-2.0 + 0j, ("b",)),)


def test_a_pendulum_balanced_on_its_pivot_is_not_controllable_though_the_models_agree(capsys, write_plant):
    path = str(write_plant(BALANCED_ON_PIVOT))
    assert main(["validate", path]) == 1
    out = capsys.readouterr().out
    assert "ok   continuous A, B" in out and "ok   discrete Ad, Bd" in out and "ok   nonlinear" in out
    assert "FAIL not controllable from u: u cannot move the modes at λ = -0.166667 (theta_dot), " \
           "λ = 0 (theta, theta_dot): PBH margin 0.0e+00 (tolerance 1e-08)" in out
    assert out.rstrip().endswith("verdict: analytic model and MuJoCo agree; the plant is NOT controllable")

    assert main(["validate", path, "--json", "--set", "motor.inductance=0.00018"]) == 1
    data = json.loads(capsys.readouterr().out)
    assert data["agree"] is True and all(data["checks"].values())
    assert data["controllable"] is False and data["ok"] is False
    assert {"theta", "theta_dot"} <= {s for mode in data["controllability"]["uncontrollable"] for s in mode["states"]}
