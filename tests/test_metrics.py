"""Step-response figures and the spec table, on responses with known answers."""

import math

import numpy as np
import pytest

from invpend import load_plant
from invpend.metrics import figures, pendulum_settling_time, ratio, recovery, rms
from invpend.trace import Trace
from invpend.seeds import seed000_spec


def _trace(t, x, theta, u, limit=3.5, reference=0.3):
    n = len(t)
    state = np.column_stack([x, theta, np.gradient(x, t), np.gradient(theta, t)])
    return Trace(plant=load_plant("quanser_ip01"), t=t, state=state, measured=state[:, :2], estimate=state,
                 reference=np.full(n, reference), u_commanded=u, u_applied=np.clip(u, -limit, limit),
                 current=np.zeros(n), saturated=np.abs(u) > limit, control_period=t[1] - t[0],
                 timestep=t[1] - t[0], input_limit=limit)


def test_first_order_step_has_textbook_rise_and_settling_times():
    tau = 0.5
    t = np.arange(0, 10.0001, 1e-3)
    x = 0.3 * (1 - np.exp(-t / tau))
    v = figures(_trace(t, x, np.zeros_like(t), np.zeros_like(t)))
    assert v["cart_rise_time"] == pytest.approx(tau * math.log(9), abs=2e-3)
    assert v["cart_settling_time"] == pytest.approx(tau * math.log(50), abs=2e-3)
    assert v["cart_overshoot"] < 1e-5 and v["steady_state_error"] < 1e-6


def test_overshoot_peak_saturation_and_steady_state_error():
    t = np.arange(0, 10.0001, 1e-3)
    x = 0.294 + 0.1 * np.exp(-t) * np.sin(5 * t) - 0.294 * np.exp(-5 * t)  # ends 2 % short of 0.3
    theta = 0.2 * np.exp(-t) * np.sin(3 * t)
    u = np.where(t < 0.25, 5.0, 0.0)
    v = figures(_trace(t, x, theta, u))
    assert v["steady_state_error"] == pytest.approx(0.02, abs=1e-4)
    assert v["pendulum_peak"] == pytest.approx(np.abs(theta).max())
    assert v["u_peak_commanded"] == 5.0 and v["u_peak_applied"] == 3.5
    assert v["saturation_time"] == pytest.approx(0.25, abs=2e-3)
    assert v["cart_overshoot"] > 0


def test_pendulum_settling_band_is_two_percent_of_its_peak():
    t = np.arange(0, 10, 1e-3)
    theta = 0.1 * np.exp(-t)
    # |θ| falls below 0.002 (2 % of 0.1) at t = ln 50.
    assert pendulum_settling_time(t, theta) == pytest.approx(math.log(50), abs=2e-3)
    assert pendulum_settling_time(t, theta, band_floor=0.01) == pytest.approx(math.log(10), abs=2e-3)


def test_spec_rows_pass_and_fail():
    t = np.arange(0, 10.0001, 1e-3)
    slow = 0.3 * (1 - np.exp(-t / 1.0))  # rise time 2.2 s
    rows = {r.name: r for r in seed000_spec().check(figures(_trace(t, slow, np.zeros_like(t), np.zeros_like(t))))}
    assert not rows["cart_rise_time"].passed and rows["cart_settling_time"].passed
    assert rows["u_peak_commanded"].limit is None and rows["u_peak_commanded"].passed
    assert rows["completed"].passed


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_a_run_too_short_for_the_step_figures_reports_them_not_measurable():
    """10 ms: the final value (mean of the last 0.5 s) would be the transient itself; NaN, and the spec fails."""
    t = np.arange(0, 0.0101, 1e-3)
    x = 0.3 * (1 - np.exp(-t / 0.5))
    v = figures(_trace(t, x, 0.01 * np.ones_like(t), np.zeros_like(t)))
    for name in ("cart_rise_time", "cart_settling_time", "cart_overshoot", "steady_state_error"):
        assert math.isnan(v[name]), name
    assert v["x_peak"] == pytest.approx(x.max()) and v["completed"] == 1.0  # what can be measured is
    rows = {r.name: r for r in seed000_spec().check(v)}
    assert not rows["cart_rise_time"].passed and not rows["steady_state_error"].passed


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_figures_of_a_run_that_ends_before_its_step():
    t = np.arange(0, 0.0101, 1e-3)
    v = figures(_trace(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)), step_time=1.0)
    assert math.isnan(v["pendulum_settling_time"]) and math.isnan(v["cart_rise_time"])


@pytest.mark.filterwarnings("error::RuntimeWarning")
def test_empty_windows_are_not_measurable_without_numpy_warnings():
    assert math.isnan(pendulum_settling_time(np.array([]), np.array([])))
    assert math.isnan(rms([]))
    assert math.isnan(ratio(1.0, 0.0)) and math.isnan(ratio(math.nan, 2.0)) and ratio(1.0, 4.0) == 0.25
    assert recovery(np.arange(3.0), np.zeros(3), 5.0, 6.0, 0.1) == (pytest.approx(math.nan, nan_ok=True),) * 2


def test_step_info_gives_python_controls_numbers():
    """metrics.step_info (numpy, so judging a run never imports python-control) against control.step_info."""
    import control

    from invpend.metrics import step_info

    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 10.0, 2001)
    for _ in range(200):
        zeta, wn, final = rng.uniform(0.1, 1.5), rng.uniform(0.5, 5.0), rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 2)
        sys = control.tf([final * wn**2], [1, 2 * zeta * wn, wn**2])
        y = control.step_response(sys, t).outputs
        ours, theirs = step_info(y, t, final), control.step_info(y, t, yfinal=final)
        for key in ("RiseTime", "SettlingTime", "Overshoot"):
            assert ours[key] == pytest.approx(theirs[key], rel=1e-12, abs=1e-12, nan_ok=True), key


def test_a_run_that_stopped_early_has_no_final_values():
    """A fall: the last 0.5 s are the fall itself (0.4–0.5 rad "final" |θ| in a sweep's results); n/a, and a
    final_theta bound fails on it."""
    from dataclasses import replace

    from invpend.metrics import Spec

    t = np.arange(0, 2.0, 1e-3)
    fell = replace(_trace(t, np.zeros_like(t), np.linspace(0, 1.6, len(t)), np.zeros_like(t)),
                   stop_reason="pendulum fell")
    v = figures(fell)
    assert math.isnan(v["final_theta"]) and math.isnan(v["final_x"]) and v["pendulum_peak"] == pytest.approx(1.6)
    [row] = Spec(final_theta=0.05, info=()).check(v)[1:]
    assert not row.passed


def test_traces_compare_by_identity_not_by_raising():
    """``==`` on two traces was the dataclass's field-by-field comparison, which raises on numpy arrays."""
    t = np.arange(0, 1.0001, 1e-3)
    a, b = (_trace(t, np.zeros_like(t), np.zeros_like(t), np.zeros_like(t)) for _ in range(2))
    assert a == a and a != b and a in [a]


def test_a_failing_value_is_printed_with_the_digits_that_tell_it_from_its_limit():
    """tracking_integral on a 0.3 m track printed "largest |x| / (travel/2)  1  ≤ 1  FAIL" for 1.00016."""
    from invpend.metrics import Row, apart
    from invpend.reports import format_value

    assert format_value(Row.bound("largest |x| / (travel/2)", 1.00016, 1.0)) == "1.0002"
    assert format_value(Row.bound("caught at", 10.004, 10.0, "s")) == "10.004 s"
    assert format_value(Row.bound("x", 0.123456, 1.0, "m")) == "0.1235 m"  # far from its limit: 4 digits
    assert apart(1.0, 1.0) == "1" and apart(2.0, None) == "2"


def test_a_saturation_event_over_bridged_gaps_says_how_long_the_input_was_held():
    """Commands at the limit every other sample for 1 s: one event (gaps under 20 ms bridged), which said "held
    for 1.000 s" of an input saturated half the time, and gave the limit without its unit."""
    from invpend.trace import assemble

    n, dt = 2001, 1e-3
    t = np.arange(n) * dt
    u = np.where((t < 1.0) & (np.arange(n) % 2 == 0), 10.0, 0.0)
    tr = assemble(load_plant("quanser_ip01"), t, np.zeros((n, 4)), np.zeros((n, 2)), None, np.zeros(n), u,
                  np.clip(u, -6, 6), n, None, dt, dt, 6.0, (), ())
    [(start, kind, text)] = tr.events
    assert (start, kind) == (0.0, "saturation")
    assert text == "input held at its ±6 V limit for 0.500 s of the next 0.999 s (gaps under 20 ms between them bridged)"
