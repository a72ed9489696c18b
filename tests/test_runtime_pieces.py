"""Sensors, estimators and controllers on their own, without MuJoCo."""

import numpy as np
import pytest

from invpend import InvpendError, design, load_plant
from invpend.controllers import IntegralTracking
from invpend.estimators import DirtyDerivative, LinearObserver, ramp_coefficients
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


@pytest.mark.parametrize("rate", [1000, 50, 10])  # Hz
def test_dirty_derivative_reads_a_sampled_ramps_slope_exactly(rate):
    """Ramp-invariant discretisation of s/(τs + 1): in steady state a sampled ramp reads its slope to 1e-9,
    at 1 kHz, 50 Hz and 10 Hz (the piecewise-constant form read 1.7 %, 37 % and far more above it)."""
    dt, tau = 1.0 / rate, 0.03
    dd = DirtyDerivative(tau, dt)
    for k in range(max(200, round(2.0 / dt))):  # many time constants
        out = dd.step([0.5 * k * dt, -2.0 * k * dt], 0.0)
    assert abs(out[2] - 0.5) <= 1e-9 * 0.5 and abs(out[3] + 2.0) <= 1e-9 * 2.0
    dd.reset()
    assert dd.step([1.0, 1.0], 0.0)[2] == 0.0  # no kick at the first sample
    for _ in range(50):
        still = dd.step([1.0, 1.0], 0.0)
    assert abs(still[2]) < 1e-12  # a constant reads no velocity


def test_dirty_derivative_matches_the_continuous_filter_at_low_frequency():
    """Its frequency response tends to s/(τs + 1)'s as the frequency falls (the error shrinks with ω; the
    piecewise-constant form's does not: it stays near dt/2τ = 1.7 %)."""
    dt, tau = 1e-3, 0.03
    a, b0, b1 = ramp_coefficients(tau, dt)
    errors = []
    for w in (5.0, 1.0, 0.1):  # rad/s
        z = np.exp(1j * w * dt)
        continuous = 1j * w / (tau * 1j * w + 1)
        ramp = (1 - (b0 + b1 / z) / (1 - a / z)) / tau
        staircase = (1 - (1 - a) / z / (1 - a / z)) / tau
        errors.append(abs(ramp / continuous - 1))
        assert abs(staircase / continuous - 1) > 0.015
    assert errors[0] < 2e-5 and errors[2] < errors[1] < errors[0]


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


@pytest.mark.parametrize("make, message", [
    (lambda: adc(12, 1.0, -1.0), "sensor channel: the range must have low < high, got [1, -1]"),
    (lambda: Channel(noise_std=-0.01), "sensor channel: noise_std and quantum must be >= 0, got -0.01 and 0"),
    (lambda: Channel(offset=float("nan")), "sensor channel: offset must be a finite number, got nan"),
    (lambda: adc(0, -1, 1), "adc: bits must be a whole number in 1..32, got 0"),
    (lambda: adc(12.5, -1, 1), "adc: bits must be a whole number in 1..32, got 12.5"),
    (lambda: encoder(0), "encoder: counts_per_unit must be a finite number > 0, got 0"),
    (lambda: encoder(-100), "encoder: counts_per_unit must be a finite number > 0, got -100"),
])
def test_a_sensor_that_cannot_be_is_refused(make, message):
    with pytest.raises(InvpendError) as info:
        make()
    assert str(info.value) == message
