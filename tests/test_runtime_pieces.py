"""Sensors, estimators and controllers on their own, without MuJoCo."""

import numpy as np
import pytest

from invpend import design, load_plant
from invpend.controllers import IntegralTracking
from invpend.estimators import DirtyDerivative, LinearObserver
from invpend.recipes import design_model, measured_outputs
from invpend.sensors import Channel, Sensors, adc, encoder


def test_adc_quantises_and_clips():
    ch = adc(10, -1.0, 1.0)
    assert ch.quantum == 2.0 / 1024
    assert ch.read(0.3004, 0.0) == pytest.approx(round(0.3004 / ch.quantum) * ch.quantum)
    assert ch.read(5.0, 0.0) == pytest.approx(1.0)


def test_encoder_offset_and_noise_statistics():
    ch = encoder(4096 / (2 * np.pi), noise_std=0.01, offset=0.05)
    readout = Sensors(angle=ch).start(np.random.default_rng(1), 20000)
    y = [0.0, 0.0]
    vals = np.array([readout.measure(k, 0.0, 0.2, y)[1] for k in range(20000)])
    assert vals.mean() == pytest.approx(0.25, abs=5e-4)
    assert vals.std() == pytest.approx(0.01, rel=0.03)
    assert not readout.ideal and Sensors().start(np.random.default_rng(1), 3).ideal


def test_dirty_derivative_of_a_ramp_converges_to_its_slope():
    """Exact (ZOH) discretisation of s/(τs + 1): a sampled ramp of slope a reads
    a·dt/((1 − e^(−dt/τ))·τ) = a·(1 + dt/2τ + …), here 1.7 % above a."""
    dt, tau = 1e-3, 0.03
    dd = DirtyDerivative(tau, dt)
    for k in range(1000):
        out = dd.step([0.5 * k * dt, -2.0 * k * dt], 0.0)
    gain = dt / ((1 - np.exp(-dt / tau)) * tau)
    assert out[2] == pytest.approx(0.5 * gain, rel=1e-9) and out[3] == pytest.approx(-2.0 * gain, rel=1e-9)
    assert gain == pytest.approx(1 + dt / (2 * tau), rel=1e-3)
    dd.reset()
    assert dd.step([1.0, 1.0], 0.0)[2] == 0.0  # no kick at the first sample


def test_observer_converges_on_the_discrete_model():
    A, B = design_model(load_plant("quanser_ip01"))
    C = measured_outputs()
    est = design.observer(A, C, [-30, -31, -32, -33], B=B, dt=1e-3)
    obs = LinearObserver(est)
    x = np.array([0.01, 0.02, 0.1, -0.2])  # the observer starts at 0
    u_prev = 0.0
    errors = []
    for k in range(1000):
        xh = obs.step(C @ x, u_prev)
        errors.append(np.abs(xh - x).max())
        u_prev = 0.1 * np.sin(0.05 * k)
        x = est.Ad @ x + est.Bd[:, 0] * u_prev
    assert errors[0] > 0.05 and errors[-1] < 1e-6


def test_integral_anti_windup_holds_the_integrator_while_saturated():
    A, B = design_model(load_plant("quanser_ip01"))
    gain = design.integral_place(A, B, measured_outputs()[:1], [-2.5 + 1.65j, -2.5 - 1.65j, -10, -9, -3], dt=1e-3)
    ki = gain.ki[0, 0]
    x = np.zeros(4)
    ctrl = IntegralTracking(gain, 1e-3, limit=3.5)
    ctrl.xi = 10.0 / ki  # the integrator alone asks for 10 V
    r_more = np.sign(ki) * 1.0  # an error that would push u further beyond the limit
    u = ctrl.step(0.0, x, r_more)
    assert u == pytest.approx(10.0) and ctrl.xi == 10.0 / ki  # held, not wound up
    ctrl.step(0.001, x, -r_more)  # an error that brings u back: integrates
    assert ctrl.xi == pytest.approx(10.0 / ki - 1e-3 * r_more)
    free = IntegralTracking(gain, 1e-3, limit=None)
    free.xi = 10.0 / ki
    free.step(0.0, x, r_more)
    assert free.xi == pytest.approx(10.0 / ki + 1e-3 * r_more)


def test_ideal_channel_is_the_identity():
    assert Channel().read(0.123, 0.0) == 0.123
