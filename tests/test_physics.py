"""Physical sanity of the MuJoCo model: oscillation frequency, energy, end stops."""

import dataclasses

import numpy as np
import pytest

from invpend import energy, linearize, load_plant, plant_names
from invpend.params import ForceDrive
from invpend.sim import rollout


def _frictionless(plant):
    """The same rig with every friction removed and the motor replaced by an
    ideal force drive (no back-EMF), its rotor inertia kept as cart mass."""
    return dataclasses.replace(
        plant,
        motor=None,
        force=ForceDrive(gain=1.0, command_limit=1.0),
        cart=dataclasses.replace(plant.cart, mass=plant.cart_mass_total, viscous_friction=0.0),
        pendulum=dataclasses.replace(plant.pendulum, viscous_friction=0.0),
    )


def _period(t, signal):
    """Mean period from the upward zero crossings of a signal [s]."""
    s = signal - signal.mean()
    k = np.nonzero((s[:-1] < 0) & (s[1:] >= 0))[0]
    crossings = t[k] - s[k] * (t[k + 1] - t[k]) / (s[k + 1] - s[k])
    return np.diff(crossings).mean()


@pytest.mark.parametrize("name", plant_names())
def test_hanging_small_oscillation_frequency_matches_closed_form(name):
    """ω² = m g l (M + m) / ((M + m)(J + m l²) − m² l²) for the free cart-pole."""
    plant = _frictionless(load_plant(name))
    M, m = plant.cart_mass_total, plant.pendulum.mass
    l, J, g = plant.pendulum.com_distance, plant.pendulum.inertia, plant.gravity
    omega = np.sqrt(m * g * l * (M + m) / ((M + m) * (J + m * l * l) - (m * l) ** 2))
    t, X = rollout(plant, [0.0, np.pi + 0.01, 0.0, 0.0], 10.0, timestep=1e-4)
    assert 2 * np.pi / _period(t, X[:, 1]) == pytest.approx(omega, rel=1e-3)


@pytest.mark.parametrize("name", ["quanser_ip01", "usp_lasi"])
def test_damped_hanging_frequency_matches_analytic_eigenvalue(name):
    """With friction and back-EMF: the imaginary part of the hanging eigenvalues."""
    plant = load_plant(name)
    poles = np.linalg.eigvals(linearize(plant, "hanging")[0])
    omega_d = np.abs(poles.imag).max()
    t, X = rollout(plant, [0.0, np.pi + 0.01, 0.0, 0.0], 6.0, timestep=1e-4)
    assert 2 * np.pi / _period(t, X[:, 1]) == pytest.approx(omega_d, rel=5e-3)


@pytest.mark.parametrize("name", plant_names())
def test_passive_system_conserves_energy(name):
    """Frictionless, no back-EMF: energy error stays below 2e-4·m·g·l over 10 s at
    h = 1e-4 s (measured ≈ 8e-5 for quanser_ip01), and shrinks about tenfold from h = 1e-3 s."""
    plant = _frictionless(load_plant(name))
    scale = plant.pendulum.mass * plant.gravity * plant.pendulum.com_distance
    worst = {}
    for h in (1e-3, 1e-4):
        _, X = rollout(plant, [0.0, np.pi - 0.5, 0.0, 0.0], 10.0, timestep=h)
        E = np.array([energy(plant, x) for x in X])
        worst[h] = np.abs(E - E[0]).max() / scale
    assert worst[1e-4] < 2e-4
    assert worst[1e-4] < worst[1e-3] / 5


def test_energy_decays_with_friction_and_back_emf():
    plant = load_plant("quanser_ip01")
    _, X = rollout(plant, [0.0, np.pi - 0.5, 0.0, 0.0], 5.0)
    E = np.array([energy(plant, x) for x in X])
    swing = E[0] - energy(plant, [0.0, np.pi, 0.0, 0.0])  # energy above hanging at rest
    assert E[-1] < E[0] - 0.5 * swing  # most of the swing is dissipated in 5 s
    assert E.max() <= E[0] + 1e-3 * swing  # never gains more than the integration error


def test_end_stops_hold_the_cart_within_the_track():
    plant = load_plant("quanser_ip01")
    _, X = rollout(plant, [0.0, np.pi, 0.0, 0.0], 2.0, u=plant.input_limit)
    half = plant.cart.travel / 2
    assert X[:, 0].max() == pytest.approx(half, abs=5e-3)
