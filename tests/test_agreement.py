"""The analytic model against MuJoCo: continuous, discrete and nonlinear."""

import numpy as np
import pytest

from invpend import (
    linearize,
    linearize_discrete,
    linearize_mujoco,
    load_plant,
    plant_names,
    transition_mujoco,
)
from invpend.validate import compare_nonlinear, row_relative_error, validate


def _variants():
    """Every shipped plant, and every motor plant with and without inductance."""
    for name in plant_names():
        plant = load_plant(name)
        yield pytest.param(plant, id=name)
        if plant.motor is not None:
            other = 0.0 if plant.has_current_state else 0.18e-3
            yield pytest.param(plant.with_values({"motor.inductance": other}), id=f"{name}-L={other:g}")


@pytest.mark.parametrize("plant", list(_variants()))
@pytest.mark.parametrize("about", ["upright", "hanging"])
def test_continuous_A_B_agree(plant, about):
    A, B = linearize(plant, about)
    Am, Bm = linearize_mujoco(plant, about)
    assert A.shape == (len(plant.state_names),) * 2
    errA, errB = row_relative_error(A, B, Am, Bm)
    assert max(errA.max(), errB.max()) <= 1e-6


@pytest.mark.parametrize("plant", list(_variants()))
@pytest.mark.parametrize("about", ["upright", "hanging"])
def test_discrete_transition_matches_implicitfast_step_of_analytic_model(plant, about):
    h = 1e-3
    Ad, Bd = linearize_discrete(plant, h, about)
    Adm, Bdm = transition_mujoco(plant, h, about)
    errA, errB = row_relative_error(Ad, Bd, Adm, Bdm)
    assert max(errA.max(), errB.max()) <= 1e-6


def test_discrete_map_is_not_the_zoh_discretisation():
    """mjd_transitionFD is the integrator's map; exact ZOH (c2d) differs from it."""
    import control

    plant = load_plant("quanser_ip01")
    h = 1e-3
    A, B = linearize(plant)
    zoh = control.c2d(control.ss(A, B, np.eye(4), 0), h, method="zoh")
    Adm, Bdm = transition_mujoco(plant, h)
    errA, errB = row_relative_error(zoh.A, zoh.B, Adm, Bdm)
    assert max(errA.max(), errB.max()) > 1e-5


def test_quanser_open_loop_poles():
    """One pole at 0, one unstable, two stable."""
    poles = np.linalg.eigvals(linearize(load_plant("quanser_ip01"))[0])
    assert np.sum(np.abs(poles) < 1e-9) == 1
    assert np.sum(poles.real > 1e-9) == 1
    assert np.sum(poles.real < -1e-9) == 2


@pytest.mark.parametrize("name", plant_names())
def test_controllable(name):
    import control

    A, B = linearize(load_plant(name))
    assert np.linalg.matrix_rank(control.ctrb(A, B)) == A.shape[0]


@pytest.mark.parametrize("name", plant_names())
def test_nonlinear_agreement_and_convergence(name):
    """From 10° for 1 s: < 1e-3 rad at h = 1e-4 s, and ten times smaller h, about ten times closer."""
    plant = load_plant(name)
    x0 = np.zeros(len(plant.state_names))
    x0[1] = np.deg2rad(10)
    errors = {}
    for h in (1e-3, 1e-4):
        _, X_mj, X_an = compare_nonlinear(plant, x0, 1.0, h)
        errors[h] = np.abs(X_mj[:, 1] - X_an[:, 1]).max()
    assert errors[1e-4] < 1e-3
    assert errors[1e-4] < errors[1e-3] / 5  # first-order integrator: ratio ≈ 10


def test_validate_report_agrees_for_every_plant(shipped_plant):
    report = validate(shipped_plant)
    assert report.agree, report.checks
    assert report.max_rel_error <= 1e-6 and report.controllable
