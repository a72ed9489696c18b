"""Coulomb (dry) friction: MuJoCo's friction loss and the analytic model's law, the same law."""

import mujoco
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from invpend import load_plant
from invpend.mjcf import build_model
from invpend.model import FRICTION_IMPEDANCE, FRICTION_TIME_CONSTANT, dynamics, linearize
from invpend.validate import validate

FRICTIONS = {"cart.coulomb_friction": 0.3, "pendulum.coulomb_friction": 0.002, "motor.coulomb_friction": 0.004}


@pytest.fixture(scope="module")
def rough():
    """Seed 000's rig with dry friction on the track, the pivot and the motor shaft (2.63 N at the cart)."""
    return load_plant("quanser_ip01").with_values(FRICTIONS)


def mujoco_trajectory(plant, h, duration, x0, u):
    model = build_model(plant, h)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:], data.ctrl[0] = x0[:2], x0[2:], u
    out = [np.r_[data.qpos, data.qvel]]
    for _ in range(round(duration / h)):
        mujoco.mj_step(model, data)
        out.append(np.r_[data.qpos, data.qvel])
    return np.arange(len(out)) * h, np.array(out)


def analytic_trajectory(plant, t, x0, u):
    return solve_ivp(lambda _t, s: dynamics(plant, s, u), (0, t[-1]), x0, t_eval=t, method="Radau",
                     rtol=1e-10, atol=1e-12).y.T


def test_the_motor_and_cart_frictions_add_at_the_cart(rough):
    G = rough.motor.transmission
    assert rough.coulomb_limits == pytest.approx((0.3 + 0.004 * G, 0.002))
    viscous = rough.with_values({"motor.viscous_friction": 2e-6})
    assert viscous.cart_viscous_total == pytest.approx(rough.cart.viscous_friction + 2e-6 * G * G)


def test_mujoco_solves_friction_loss_with_the_constants_the_analytic_law_uses(rough):
    """The constraint rows MuJoCo builds: limit η, regulariser R = (1 − d)/d·diag(M⁻¹(q0)), a_ref = −2/(d·τ)·v."""
    model = build_model(rough, 1e-3)
    data = mujoco.MjData(model)
    data.qpos[1], data.qvel[:] = 0.3, [0.1, -0.2]
    mujoco.mj_forward(model, data)
    assert data.nefc == 2
    np.testing.assert_allclose(model.dof_frictionloss, rough.coulomb_limits)
    d = FRICTION_IMPEDANCE
    np.testing.assert_allclose(data.efc_R, (1 - d) / d * model.dof_invweight0, rtol=1e-12)
    np.testing.assert_allclose(data.efc_aref, -2 / (d * FRICTION_TIME_CONSTANT) * data.qvel, rtol=1e-12)


@pytest.mark.parametrize("u, sticks", [(0.8, True), (2.0, False)])
def test_mujoco_matches_the_analytic_model_with_dry_friction_closer_as_the_timestep_shrinks(rough, u, sticks):
    """0.5 s falling from 0.2 rad: at 0.8 V (1.4 N, below the 2.63 N the friction holds) the cart stays put while a
    frictionless one runs off; at 2 V it slides. Tolerance: 3e-3 rad and 1e-3 m·s⁻¹ at 1 ms, halving with h."""
    x0 = np.array([0.0, 0.2, 0.0, 0.0])
    errors = []
    for h in (1e-3, 5e-4, 2.5e-4):
        t, physics = mujoco_trajectory(rough, h, 0.5, x0, u)
        errors.append(np.abs(analytic_trajectory(rough, t, x0, u) - physics).max(0))
    errors = np.array(errors)
    assert np.all(errors[0] <= [1e-4, 3e-3, 1e-3, 3e-3])
    assert np.all(errors[2] <= 0.3 * errors[0] + 1e-9)  # first order: a quarter of the step, about a quarter
    _, smooth = mujoco_trajectory(load_plant("quanser_ip01"), 1e-3, 0.5, x0, u)
    if sticks:
        assert abs(physics[-1, 0]) < 1e-4 < 1e-2 < abs(smooth[-1, 0])
    else:
        assert 1e-2 < abs(physics[-1, 0]) < abs(smooth[-1, 0])


def test_validate_agrees_and_says_the_linearisation_leaves_dry_friction_out(rough):
    report = validate(rough, "upright")
    assert report.agree
    assert "left out of both linearisations" in report.friction_note and "cart 2.631 N" in report.friction_note
    np.testing.assert_array_equal(linearize(rough)[0], linearize(load_plant("quanser_ip01"))[0])
    assert validate(load_plant("quanser_ip01"), "upright").friction_note is None


def test_motor_viscous_friction_reaches_the_cart_in_both_models():
    plant = load_plant("quanser_ip01").with_values({"motor.viscous_friction": 3e-6})
    report = validate(plant, "upright")
    assert report.agree
    assert linearize(plant)[0][2, 2] < linearize(load_plant("quanser_ip01"))[0][2, 2]
