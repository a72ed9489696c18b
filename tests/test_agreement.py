"""The analytic model against MuJoCo: continuous, discrete and nonlinear."""

import numpy as np
import pytest
from conftest import shipped_variants

from invpend import (
    linearize,
    linearize_discrete,
    linearize_mujoco,
    load_plant,
    plant_names,
    transition_mujoco,
)
from invpend.validate import compare_nonlinear, relative_error, validate

# What the README's "Measured agreement" states, entry by entry (invpend.validate.relative_error):
CONTINUOUS = 1e-9  # measured ≤ 9.2e-11 for every plant without inductance
CONTINUOUS_WITH_INDUCTANCE = 1e-5  # measured ≤ 2.5e-6: the dcmotor's end-of-step current at the 1e-12 s step
DISCRETE = 1e-8  # measured ≤ 2.2e-9 (hanging; ≤ 4.1e-11 upright)
NONLINEAR = 6e-4  # rad, from 10° over 1 s at h = 0.1 ms; measured ≤ 5.0e-4


def _error(pair, other) -> float:
    errA, errB = relative_error(*pair, *other)
    return float(max(errA.max(), errB.max()))


def _slightly_off(plant, bound):
    """The plant with its pendulum mass off by 10·bound, relative, its inertia kept (a defaulted rod's would follow
    the mass and partly cancel the error): a model error the bound must catch."""
    return plant.with_values({"pendulum.mass": plant.pendulum.mass * (1 + 10 * bound),
                              "pendulum.inertia": plant.pendulum.inertia})


@pytest.mark.parametrize("plant", list(shipped_variants()))
@pytest.mark.parametrize("about", ["upright", "hanging"])
def test_continuous_A_B_agree(plant, about):
    """Within the README's figure; and a pendulum mass off by ten times that figure is caught."""
    bound = CONTINUOUS_WITH_INDUCTANCE if plant.has_current_state else CONTINUOUS
    A, B = linearize(plant, about)
    mujoco_pair = linearize_mujoco(plant, about)
    assert A.shape == (len(plant.state_names),) * 2
    assert _error((A, B), mujoco_pair) <= bound
    assert _error(linearize(_slightly_off(plant, bound), about), mujoco_pair) > bound


@pytest.mark.parametrize("plant", list(shipped_variants()))
@pytest.mark.parametrize("about", ["upright", "hanging"])
def test_discrete_transition_matches_implicitfast_step_of_analytic_model(plant, about):
    """Within the README's figure; and a pendulum mass off by ten times that figure is caught."""
    h = 1e-3
    mujoco_pair = transition_mujoco(plant, h, about)
    assert _error(linearize_discrete(plant, h, about), mujoco_pair) <= DISCRETE
    assert _error(linearize_discrete(_slightly_off(plant, DISCRETE), h, about), mujoco_pair) > DISCRETE


def test_relative_error_is_taken_entry_by_entry():
    """A 10 % error in a small entry reads as 0.1 next to a large one; a zero is judged against the floor."""
    ref_A, ref_B = np.array([[100.0, 1.0]]), np.array([[0.0]])
    errA, errB = relative_error(ref_A, ref_B, np.array([[100.0, 1.1]]), np.array([[1e-9]]))
    assert errA[0, 1] == pytest.approx(0.1 / 1.1)
    assert errB[0, 0] == pytest.approx(1e-9 / (1e-2 * 100))


def test_discrete_map_is_not_the_zoh_discretisation():
    """mjd_transitionFD is the integrator's map; exact ZOH (c2d) differs from it."""
    import control

    plant = load_plant("quanser_ip01")
    h = 1e-3
    A, B = linearize(plant)
    zoh = control.c2d(control.ss(A, B, np.eye(4), 0), h, method="zoh")
    Adm, Bdm = transition_mujoco(plant, h)
    assert _error((zoh.A, zoh.B), (Adm, Bdm)) > 1e-5


def test_quanser_open_loop_poles():
    """One pole at 0, one unstable, two stable."""
    poles = np.linalg.eigvals(linearize(load_plant("quanser_ip01"))[0])
    assert np.sum(np.abs(poles) < 1e-9) == 1
    assert np.sum(poles.real > 1e-9) == 1
    assert np.sum(poles.real < -1e-9) == 2


@pytest.mark.parametrize("name", plant_names())
def test_nonlinear_agreement_and_convergence(name):
    """From 10° for 1 s: within 6e-4 rad at h = 1e-4 s (measured ≤ 5.0e-4), and ten times closer than at
    h = 1e-3 s (measured 10.0: MuJoCo's integrator is first order)."""
    plant = load_plant(name)
    x0 = np.zeros(len(plant.state_names))
    x0[1] = np.deg2rad(10)
    errors = {}
    for h in (1e-3, 1e-4):
        _, X_mj, X_an = compare_nonlinear(plant, x0, 1.0, h)
        errors[h] = np.abs(X_mj[:, 1] - X_an[:, 1]).max()
    assert errors[1e-4] < NONLINEAR
    assert 8 < errors[1e-3] / errors[1e-4] < 12


def test_validate_report_agrees_for_every_plant(shipped_plant):
    report = validate(shipped_plant)
    assert report.agree, report.checks
    bound = CONTINUOUS_WITH_INDUCTANCE if shipped_plant.has_current_state else CONTINUOUS
    assert report.max_rel_error <= bound and report.discrete_rel_error <= DISCRETE
    assert report.controllable and report.ok
