"""The 1 kHz closed loop inside MuJoCo's control callback."""

import math
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from invpend import InvpendError, load_plant, sim
from invpend.controllers import Switching
from invpend.metrics import figures
from invpend.recipes import LQR, DirtyDerivativeRecipe, Observer, PolePlacement, Step
from invpend.sensors import Sensors, adc
from invpend.sim import Disturbance, StopRules, rollout, run
from invpend.interfaces import Controller
from invpend.seeds import seed000_spec

FINAL = (-2.5 + 1.65j, -2.5 - 1.65j, -10, -9)
SLOW = (-0.8 + 0.6j, -0.8 - 0.6j, -10, -20)


@pytest.fixture(scope="module")
def quanser():
    return load_plant("quanser_ip01")


class Recorder(Controller):
    """A controller that remembers when it was called and what it returned."""

    def __init__(self, inner):
        self.inner, self.calls = inner, []

    def reset(self):
        self.calls.clear()
        self.inner.reset()

    def step(self, t, x, r):
        u = self.inner.step(t, x, r)
        self.calls.append((t, u))
        return u


def test_u_is_the_controller_output_sampled_at_1khz_and_held(quanser):
    """Physics at 0.25 ms, control at 1 ms: the controller runs at t = k·1 ms
    and the plant sees its clamped output held for four physics steps."""
    ctrl = Recorder(LQR(r=0.1)(quanser, 1e-3, 6.0))
    trace = run(quanser, ctrl, x0=[0, 0.1, 0, 0], duration=2.0, timestep=2.5e-4)
    t_called = np.array([t for t, _ in ctrl.calls])
    assert np.array_equal(t_called, np.arange(2001) * 1e-3)
    assert np.array_equal(trace.u_commanded, [u for _, u in ctrl.calls])
    # Replaying the held input open loop reproduces the closed-loop states exactly.
    held = np.repeat(trace.u_applied[:-1], 4)
    _, X = rollout(quanser, [0, 0.1, 0, 0], 2.0, timestep=2.5e-4, u=held)
    assert np.array_equal(X[::4], trace.state)


def test_physics_timestep_barely_changes_an_lqr_response(quanser):
    """1 ms vs 0.25 ms physics under the same 1 kHz controller, 5 s from 0.1 rad:
    measured max differences 2.3e-4 m and 1.3e-4 rad (from a 0.1 rad tilt); asserted below 1e-3."""
    ctrl = LQR(r=0.1)(quanser, 1e-3, 6.0)
    a = run(quanser, ctrl, x0=[0, 0.1, 0, 0], duration=5.0, timestep=1e-3)
    b = run(quanser, ctrl, x0=[0, 0.1, 0, 0], duration=5.0, timestep=2.5e-4)
    assert np.abs(a.state[:, 0] - b.state[:, 0]).max() < 1e-3
    assert np.abs(a.state[:, 1] - b.state[:, 1]).max() < 1e-3


@pytest.mark.parametrize("estimator", [None, DirtyDerivativeRecipe(0.03), Observer((-20, -21, -22, -23))],
                         ids=["full-state", "dirty-derivative", "observer"])
def test_seed000_final_poles_meet_the_time_specs_at_3_5_volts(quanser, estimator):
    ctrl = PolePlacement(FINAL)(quanser, 1e-3, 3.5)
    est = None if estimator is None else estimator(quanser, 1e-3)
    trace = run(quanser, ctrl, x0=[0, 0, 0, 0], duration=10.0, estimator=est, reference=Step(0.30), input_limit=3.5)
    values = figures(trace)
    rows = {r.name: r for r in seed000_spec().check(values)}
    for name in ("cart_settling_time", "pendulum_settling_time", "cart_rise_time", "pendulum_peak", "steady_state_error"):
        assert rows[name].passed, (name, rows[name].value)
    assert np.abs(trace.u_applied).max() <= 3.5
    # The table reports what the design asked for and whether it hit the clamp.
    assert values["u_peak_commanded"] > 3.5 and values["saturation_time"] > 0
    assert any(kind == "saturation" for _, kind, _ in trace.events)


def test_first_pole_set_is_too_slow(quanser):
    trace = run(quanser, PolePlacement(SLOW)(quanser, 1e-3, 3.5), x0=[0, 0, 0, 0], duration=10.0,
                reference=Step(0.30), input_limit=3.5)
    rows = {r.name: r for r in seed000_spec().check(figures(trace))}
    assert not rows["cart_rise_time"].passed and rows["cart_rise_time"].value > 2.0
    assert rows["pendulum_peak"].passed


def test_lqr_cost_matches_riccati(quanser):
    """Σ (xᵀQx + uᵀRu)·Ts from a small tilt equals x0ᵀ·P·x0 within 2 %."""
    from invpend.recipes import design_model

    q, r = (1.0, 1.0, 1.0, 1.0), 0.1
    ctrl = LQR(q=q, r=r)(quanser, 1e-3, 6.0)
    x0 = np.array([0.0, 0.02, 0.0, 0.0])
    trace = run(quanser, ctrl, x0=x0, duration=10.0)
    assert not trace.saturated.any()
    X, U = trace.state, trace.u_applied
    cost = np.sum(X**2 @ np.array(q) + r * U**2) * trace.control_period
    P = ctrl.gain.P
    assert cost == pytest.approx(x0 @ P @ x0, rel=0.02)
    assert design_model(quanser)[0].shape == (4, 4)


def _noisy_run(plant, seed):
    sensors = Sensors(position=adc(12, -0.5, 0.5, noise_std=2e-4), angle=adc(12, -np.pi, np.pi, noise_std=2e-3))
    return run(plant, PolePlacement(FINAL)(plant, 1e-3, 3.5), x0=[0, 0.05, 0, 0], duration=2.0,
               estimator=DirtyDerivativeRecipe(0.03)(plant, 1e-3), sensors=sensors, input_limit=3.5, seed=seed)


def test_seeded_noise_is_bit_identical_per_seed(quanser):
    a, b, c = _noisy_run(quanser, 7), _noisy_run(quanser, 7), _noisy_run(quanser, 8)
    for field in ("state", "measured", "estimate", "u_commanded"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert not np.array_equal(a.measured, c.measured)
    # Readings are on the ADC grid: 1 m / 4096 counts for the cart.
    counts = a.measured[:, 0] / (1.0 / 4096)
    assert np.allclose(counts, np.round(counts))


class Boom(Controller):
    def reset(self):
        pass

    def step(self, t, x, r):
        if t >= 0.5:
            raise ValueError("controller failed at 0.5 s")
        return 0.0


def test_controller_exception_reaches_caller_and_callback_is_removed(quanser):
    with pytest.raises(ValueError, match="controller failed at 0.5 s"):
        run(quanser, Boom(), x0=[0, 0.01, 0, 0], duration=1.0)
    assert mujoco.get_mjcb_control() is None
    ctrl = LQR(r=0.1)(quanser, 1e-3, 6.0)
    clean = run(quanser, ctrl, x0=[0, 0.05, 0, 0], duration=1.0)
    again = run(quanser, ctrl, x0=[0, 0.05, 0, 0], duration=1.0)
    assert clean.completed and np.array_equal(clean.state, again.state)


class Constant(Controller):
    def __init__(self, u):
        self.u = u

    def step(self, t, x, r):
        return self.u


def test_stops_early_with_a_reason(quanser):
    fell = run(quanser, Constant(0.0), x0=[0, 0.05, 0, 0], duration=5.0)
    assert fell.stop_reason.startswith("pendulum fell") and len(fell) < 5001
    assert fell.events[-1][1] == "stop"
    hit = run(quanser, Constant(6.0), x0=[0, np.pi, 0, 0], duration=5.0, stop=StopRules(fall_angle=None))
    assert "end stop" in hit.stop_reason and abs(hit.state[-1, 0]) >= quanser.cart.travel / 2
    nan = run(quanser, Constant(float("nan")), x0=[0, 0.05, 0, 0], duration=1.0)
    assert nan.stop_reason == "diverged: the controller returned a non-finite command (nan)"
    assert len(nan) == 1 and np.all(np.isfinite(nan.state))


def test_bad_timing_is_refused(quanser):
    with pytest.raises(InvpendError, match="does not divide"):
        run(quanser, Constant(0.0), x0=[0, 0, 0, 0], duration=1.0, timestep=3e-4)
    with pytest.raises(InvpendError, match="input limit"):
        run(quanser, Constant(0.0), x0=[0, 0, 0, 0], duration=1.0, input_limit=12.0)


@pytest.mark.parametrize("kwargs, message", [
    ({"duration": math.inf}, "duration must be finite and > 0 [s], got inf"),
    ({"duration": math.nan}, "duration must be finite and > 0 [s], got nan"),
    ({"duration": 0.0}, "duration must be finite and > 0 [s], got 0"),
    ({"duration": -1.0}, "duration must be finite and > 0 [s], got -1"),
    ({"duration": 1.0005}, "duration 1.0005 s is not a whole number of 0.001 s control periods"),
    ({"duration": 1e12}, "duration 1e+12 s is too long: its 1e+15 samples would need more than half"),
    ({"control_period": math.nan}, "control period must be finite and > 0 [s], got nan"),
    ({"timestep": math.inf}, "physics timestep must be finite and > 0 [s], got inf"),
    ({"timestep": -1e-3}, "physics timestep must be finite and > 0 [s], got -0.001"),
    ({"input_limit": math.nan}, "input limit must be finite and > 0 [V], got nan"),
    ({"input_limit": math.inf}, "input limit must be finite and > 0 [V], got inf"),
    ({"delay": math.inf}, "delay must be finite and >= 0 [s], got inf"),
    ({"delay": "soon"}, "delay must be a number [s], got 'soon'"),
    ({"x0": [0, math.nan, 0, 0]}, "x0 must be 4 finite numbers [m, rad, m/s, rad/s], got [0.0, nan, 0.0, 0.0]"),
    ({"x0": [0, 0]}, "x0 must be 4 finite numbers [m, rad, m/s, rad/s], got [0.0, 0.0]"),
    ({"seed": -1}, "seed must be a whole number >= 0, got -1"),
    ({"stop": StopRules(fall_angle=math.nan)}, "stop.fall_angle must be > 0 [rad] or None, got nan"),
    ({"stop": StopRules(end_stop_margin=math.inf)},
     "stop.end_stop_margin must be in [0, 0.457) [m] (half the travel) or None, got inf"),
    ({"disturbances": [Disturbance(math.inf, 0.1, force=1.0)]}, "disturbance time must be finite and >= 0 [s], got inf"),
    ({"disturbances": [Disturbance(0.5, 0.05, force="1")]}, "disturbance at t = 0.5: force must be a number, got '1'"),
    ({"stop": {"fall_angle": 1.0}}, "stop: got dict; give invpend.sim.StopRules(fall_angle=..., end_stop_margin=...)"),
    ({"recorder": "x.rrd"}, "recorder: got the path 'x.rrd'; give a recorder, e.g. `with invpend.record.Recorder("),
])
def test_unusable_numbers_from_python_are_refused_in_one_line(quanser, kwargs, message):
    """sim.run refuses what it cannot run (non-finite, out of range) with an InvpendError, never a numpy/OverflowError."""
    args = {"x0": [0, 0, 0, 0], "duration": 1.0, **kwargs}
    with pytest.raises(InvpendError) as refused:
        run(quanser, Constant(0.0), **args)
    assert str(refused.value).startswith(message) and "\n" not in str(refused.value)
    assert mujoco.get_mjcb_control() is None


def test_a_non_finite_rollout_duration_is_refused(quanser):
    with pytest.raises(InvpendError, match=r"^duration must be finite and > 0 \[s\], got inf$"):
        rollout(quanser, [0, 0, 0, 0], math.inf)


def test_delay_shifts_the_applied_input(quanser):
    ctrl = LQR(r=0.1)(quanser, 1e-3, 6.0)
    trace = run(quanser, ctrl, x0=[0, 0.05, 0, 0], duration=1.0, delay=3e-3)
    clamped = np.clip(trace.u_commanded, -6, 6)
    assert np.array_equal(trace.u_applied[3:], clamped[:-3])
    assert np.all(trace.u_applied[:3] == 0)


def test_disturbance_tap_moves_the_pendulum_and_is_logged(quanser):
    ctrl = LQR(r=0.1)(quanser, 1e-3, 6.0)
    calm = run(quanser, ctrl, x0=[0, 0, 0, 0], duration=3.0)
    tapped = run(quanser, ctrl, x0=[0, 0, 0, 0], duration=3.0, disturbances=[Disturbance(1.0, 0.01, torque=0.5)])
    assert np.abs(calm.state[:, 1]).max() < 1e-9
    after = tapped.t > 1.0
    assert np.abs(tapped.state[after, 1]).max() > 0.01 and tapped.completed
    assert np.all(tapped.state[tapped.t < 1.0, 1] == 0)
    assert [e for e in tapped.events if e[1] == "disturbance"] == [(1.0, "disturbance",
                                                                    "tap +0.5 N·m on the pendulum for 0.01 s")]


def test_switching_records_mode_changes(quanser):
    lqr = LQR(r=0.1)(quanser, 1e-3, 6.0)
    idle = Constant(0.0)
    idle.reset = lambda: None
    ctrl = Switching({"idle": idle, "balance": lqr}, lambda t, x, mode: "balance" if t >= 0.2 else mode, "idle")
    trace = run(quanser, ctrl, x0=[0, 0.02, 0, 0], duration=2.0)
    assert trace.completed
    assert [e[2] for e in trace.events if e[1] == "mode"] == ["idle -> balance"]


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="threads are counted in Linux's /proc")
def test_a_process_that_imports_invpend_first_starts_no_blas_thread_pool():
    # A BLAS pool gains nothing on 4×4 matrices, and its idle workers spin a core through every run.
    code = ("import os, invpend, numpy, scipy.linalg, mujoco; numpy.ones((300, 300)) @ numpy.ones((300, 300)); "
            "print(len(os.listdir('/proc/self/task')))")
    env = {k: v for k, v in os.environ.items() if not k.endswith("_NUM_THREADS")}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert result.stdout.strip() == "1"  # the main thread only


def test_a_plant_with_other_values_reuses_a_finished_runs_mjdata_and_runs_as_on_a_fresh_one(monkeypatch):
    """Sweep samples and campaign plants differ in values, not sizes: they borrow the MjData a finished run
    gave back (reset for their own model) instead of making one, and the trace is the one a fresh MjData gives."""
    from invpend.recipes import LQR

    plant = load_plant("quanser_ip01")
    other = plant.with_values({"pendulum.mass": 0.25, "cart.viscous_friction": 3.0})
    controller = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    made = []
    real = sim.mujoco.MjData
    monkeypatch.setattr(sim.mujoco, "MjData", lambda model: made.append(model) or real(model))

    def trace(p):
        return sim.run(p, controller, x0=[0.1, 0.05, 0, 0], duration=1.0, compiled=False)

    sim._SPARE_DATA.clear()
    trace(plant)
    reused = trace(other)  # makes none
    sim._SPARE_DATA.clear()
    fresh = trace(other)
    assert made == [sim.loop_model(plant, 1e-3), sim.loop_model(other, 1e-3)]
    assert np.array_equal(reused.state, fresh.state) and np.array_equal(reused.u_applied, fresh.u_applied)


def test_a_piece_that_is_not_one_or_was_designed_for_another_period_is_refused():
    """A recipe not yet designed, a duck without the protocol, a design made at 10 ms run at 1 ms, a channel given
    as the sensors: each one line (InvpendError), before anything runs."""
    from invpend.recipes import LQR, Observer
    from invpend.sensors import adc

    plant = load_plant("quanser_ip01")
    lqr = LQR()(plant, 1e-3, 6.0)

    class Duck:
        def step(self, t, x, r):
            return 0.0

    cases = [
        (dict(controller=LQR()), "controller: got LQR, a recipe, not a designed controller: design it first, "
                                 "LQR(...)(plant, dt, limit)"),
        (dict(controller=Duck()), "controller: got Duck, not a controller: subclass invpend.interfaces.Controller "
                                  "(step, reset, describe, mode_switches)"),
        (dict(controller=lqr, estimator=Observer((-20, -21, -22, -23))(plant, 1e-2)),
         "estimator: designed for a 10 ms period, and this run samples every 1 ms: design it at the run's period"),
        (dict(controller=LQR(digital=True)(plant, 1e-2, 6.0)),
         "controller: designed for a 10 ms period, and this run samples every 1 ms: design it at the run's period"),
        (dict(controller=lqr, sensors=adc(12, -1, 1)),
         "sensors: got Channel; give invpend.sensors.Sensors(position=..., angle=...)"),
    ]
    for kwargs, message in cases:
        controller = kwargs.pop("controller")
        with pytest.raises(InvpendError) as info:
            run(plant, controller, x0=[0, 0.05, 0, 0], duration=0.1, **kwargs)
        assert str(info.value) == message


def test_what_a_python_user_gets_wrong_is_one_clear_error():
    """A controller returning no number, a reference that is not a function or gives NaN, x0 beyond the end stops
    or not numbers, one Disturbance for a list: each an InvpendError naming it; inf from a controller stops the run
    as NaN does."""
    from invpend.interfaces import Controller
    from invpend.recipes import LQR, Step

    plant = load_plant("quanser_ip01")
    lqr = LQR()(plant, 1e-3, 6.0)

    class Returns(Controller):
        def __init__(self, value):
            self.value = value

        def step(self, t, x, r):
            return self.value

    cases = [
        (dict(controller=Returns(None)), "the controller's step returned None (NoneType); it must return the command "
                                         "u, one number"),
        (dict(controller=Returns(np.array([1.0]))), "the controller's step returned array([1.]) (ndarray); it must "
                                                    "return the command u, one number"),
        (dict(reference=0.3), "reference: give a function r(t) [m], e.g. invpend.recipes.Step(0.3); got 0.3 (float)"),
        (dict(reference=Step(float("nan"))), "reference: r(t) is nan at t = 0 s; it must be a finite number [m]"),
        (dict(x0=[2.0, 0, 0, 0]), "x0: the cart starts at x = 2 m, beyond the end stops at ±0.457 m"),
        (dict(x0="abcd"), "x0 must be numbers [m, rad, m/s, rad/s], got 'abcd'"),
        (dict(disturbances=sim.Disturbance(0.01, 0.01, force=1.0)),
         "disturbances: give a list of invpend.sim.Disturbance, got Disturbance(time=0.01, duration=0.01, force=1.0, "),
    ]
    for kwargs, message in cases:
        args = {"controller": lqr, "x0": [0, 0.05, 0, 0], "duration": 0.05, **kwargs}
        with pytest.raises(InvpendError) as info:
            run(plant, args.pop("controller"), **args)
        assert str(info.value).startswith(message)
    trace = run(plant, Returns(float("inf")), x0=[0, 0.05, 0, 0], duration=0.05)
    assert trace.stop_reason == "diverged: the controller returned a non-finite command (inf)" and len(trace) == 1


def test_a_step_that_changes_its_input_in_place_changes_no_log():
    """The estimate is logged before the controller sees it: a controller zeroing x in place leaves the trace's
    estimate the state it was given."""
    from invpend.interfaces import Controller

    class Zeroes(Controller):
        def step(self, t, x, r):
            u = 3 * x[0] + 40 * x[1] + 4 * x[2] + 6 * x[3]
            x[:] = 0.0
            return u

    trace = run(load_plant("quanser_ip01"), Zeroes(), x0=[0, 0.05, 0, 0], duration=0.05)
    assert np.array_equal(trace.estimate, trace.state[:, :4]) and trace.estimate[:, 1].min() > 0.04


def test_a_plant_file_path_where_a_plant_belongs_is_refused_in_one_line():
    with pytest.raises(InvpendError, match=r"^plant: got str 'mine/my_rig.toml'; give a Plant, e\.g\. "
                                           r"invpend\.load_plant\('my_rig\.toml'\)$"):
        run("mine/my_rig.toml", Constant(0.0), x0=[0, 0, 0, 0], duration=1.0)
    from invpend.recipes import LQR

    with pytest.raises(InvpendError, match=r"^plant: got str 'mine/my_rig.toml'; a recipe designs for a Plant"):
        LQR()("mine/my_rig.toml", 1e-3, 6.0)


def test_an_api_user_s_mistakes_are_one_line_each(quanser, tmp_path):
    """From a trial of the Python API: an estimator returning two entries ran 'completed' with no velocity
    feedback; a Controller class as a scenario's recipe became Pend(kth=plant) and crashed in its step; x0 in
    degrees ran from a wrapped angle; a scenario x0 with a nonzero entry past the plant's state was cut off; a
    Plant object as a scenario's plant printed its whole repr; recorders=Recorder(...) raised TypeError."""
    from invpend.catalogue import load_scenario
    from invpend.interfaces import Estimator
    from invpend.record import Recorder
    from invpend.runner import run_scenario
    from invpend.scenario import Scenario

    class Positions(Estimator):
        def step(self, y, u_prev):
            return np.array([y[0], y[1]])

        def reset(self):
            pass

    lqr = LQR(r=0.1)(quanser, 1e-3, 6.0)
    with pytest.raises(InvpendError, match=r"^the estimator's step returned 2 entries; it must return the state "
                                           r"estimate \[x, θ, ẋ, θ̇\], 4 entries$"):
        run(quanser, lqr, estimator=Positions(), x0=[0, 0.05, 0, 0], duration=0.1, compiled=False)
    assert mujoco.get_mjcb_control() is None
    with pytest.raises(InvpendError, match=r"^state feedback: got an estimate of 2 entries for a gain of 4$"):
        lqr.step(0.0, [0.0, 0.05], 0.0)

    class Pend(Controller):
        def __init__(self, kth=40.0):
            self.kth = kth

        def step(self, t, x, r):
            return self.kth * x[1]

    with pytest.raises(InvpendError, match=r"controller= is the class Pend; give a recipe, called as \(plant, dt, "
                                           r"limit\), that returns a Pend\(\.\.\.\)"):
        Scenario(name="s", summary="", plant="quanser_ip01", duration=1.0, controller=Pend)
    with pytest.raises(InvpendError, match=r"^x0: θ = 10 rad is more than a turn and a half \(θ is from upright, "
                                           r"in radians: degrees\?\)$"):
        run(quanser, lqr, x0=[0, 10, 0, 0], duration=0.1)
    base = load_scenario("lqr_balance")
    from dataclasses import replace

    with pytest.raises(InvpendError, match=r"x0 = \(0, 0.05, 0, 0, 0.3\) has 5 entries; this plant's state has 4"):
        run_scenario(scenario=replace(base, variants=(), x0=(0, 0.05, 0, 0, 0.3)), plant=quanser)
    zero_current = run_scenario(scenario=replace(base, variants=(), duration=0.5, x0=(0, 0.05, 0, 0, 0.0)),
                                plant=quanser)
    assert zero_current.runs[0].trace.completed  # a zero current on a plant without one: nothing is lost
    as_object = run_scenario(scenario=replace(base, variants=(), duration=0.5, plant=quanser))
    assert as_object.runs[0].trace.completed
    assert run_scenario(scenario=replace(base, variants=(), duration=0.5), plant="quanser_ip01").runs[0].trace.completed
    with pytest.raises(InvpendError, match=r"^recorders: got Recorder; give a function of the variant's label"):
        with Recorder(tmp_path / "r.rrd") as rec:
            run_scenario(scenario=replace(base, variants=(), duration=0.5), recorders=rec)


def test_a_seed_that_is_not_one_a_misspelt_plant_file_and_a_missing_recording_are_one_line(tmp_path, capsys):
    from invpend.cli import main
    from invpend.rigs import random_rig

    for seed in (1.5, -1, True):
        with pytest.raises(InvpendError, match=r"^random_rig: the seed must be a whole number >= 0"):
            random_rig(seed)
    with pytest.raises(InvpendError, match=r"^my_rig\.tom: no such file$"):
        load_plant("my_rig.tom")  # it said: no plant named 'my_rig.tom'; shipped plants: ...
    assert main(["plot", str(tmp_path / "nofile.rrd"), "--out", str(tmp_path / "a.png")]) == 2
    assert capsys.readouterr().err == f"invpend: error: {tmp_path / 'nofile.rrd'}: no such file\n"
