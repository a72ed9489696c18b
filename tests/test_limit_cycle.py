"""The limit cycle's measurement and its describing-function prediction."""

import numpy as np
import pytest

from invpend import load_plant
from invpend.limit_cycle import force_to_velocity, measure_cycle, predict_cycle
from invpend.recipes import PolePlacement
from invpend.seeds import POLES_RIG


def test_measure_cycle_reads_a_noisy_sine():
    t = np.arange(0, 30, 1e-3)
    x = 0.01 * np.sin(2 * np.pi * t / 2.5) + np.round(np.random.default_rng(0).normal(0, 2e-4, t.size) / 2e-4) * 2e-4
    cycle = measure_cycle(t, x, after=5.0)
    assert cycle.period == pytest.approx(2.5, rel=1e-3) and cycle.cycles == 8  # crossings from 6.25 s to 26.25 s
    assert cycle.amplitude == pytest.approx(0.01, rel=0.1)
    assert np.isnan(measure_cycle(t, x, after=29.9).period)  # one crossing at most


def test_the_prediction_is_the_relay_crossing_of_the_loop():
    """Amplitude 4·F_c·|G(jω)|/(π·ω) where G(jω) is negative real; proportional to F_c, period independent of it."""
    plant = load_plant("quanser_ip01")
    K = PolePlacement(POLES_RIG)(plant, 1e-3, 3.5).gain.K
    one = predict_cycle(plant.with_values({"cart.coulomb_friction": 0.5}), K, 0.03)
    two = predict_cycle(plant.with_values({"cart.coulomb_friction": 1.0}), K, 0.03)
    assert two.amplitude == pytest.approx(2 * one.amplitude, rel=1e-3) and two.period == pytest.approx(one.period, rel=1e-3)
    w = 2 * np.pi / one.period
    G = complex(force_to_velocity(plant, K, 0.03)(1j * w))
    assert abs(G.imag) < 0.02 * abs(G) and G.real < 0  # the crossing python-control found
    assert one.amplitude == pytest.approx(4 * 0.5 * abs(G) / (np.pi * w), rel=0.02)
    assert predict_cycle(plant, K, 0.03) is None  # no dry friction, no cycle
