"""The compiled control callback (invpend.compiled) against the Python loop: the same trace, really compiled.

Both paths sum their products in the written order (:mod:`invpend.inorder`),
so their arithmetic is the same and the traces are bit-identical.
"""

import math
import os
import subprocess
import sys
from dataclasses import replace

import mujoco
import numpy as np
import pytest

from invpend import compiled, kernels, load_plant, sim
from invpend.mpc import MPC
from invpend.controllers import IntegralTracking, StateFeedbackControl
from invpend.recipes import LQR, Integral, Observer, PolePlacement
from invpend.catalogue import load_scenario, scenario_names
from invpend.runner import simulate
from invpend.sensors import Sensors, encoder
from invpend.sim import (
    ClosedLoop,
    Disturbance,
    LoopSettings,
    StopRules,
    control_callback,
    run,
)

FIELDS = ("t", "state", "measured", "estimate", "reference", "u_commanded", "u_applied", "current", "saturated")
NONLINEAR = {"swingup", "swingup_observer"}  # Switching with swing-up, the nonlinear observer


def assert_same(a, b):
    """Every Trace array, the stop reason and the events: bit-identical."""
    for name in FIELDS:
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape, name
        assert np.array_equal(x, y, equal_nan=True), (name, np.nanmax(np.abs(x - y)) if x.size else 0)
    assert a.stop_reason == b.stop_reason
    assert a.events == b.events
    assert (a.plant, a.control_period, a.timestep, a.input_limit) == (b.plant, b.control_period, b.timestep,
                                                                         b.input_limit)


@pytest.fixture
def paths(monkeypatch):
    """The path of every ClosedLoop.execute, in order."""
    seen = []
    execute = ClosedLoop.execute

    def spy(self, sink=None, between=None):
        try:
            return execute(self, sink, between)
        finally:
            seen.append((self.path, self.path_note))

    monkeypatch.setattr(ClosedLoop, "execute", spy)
    return seen


def _variants():
    for name in scenario_names():
        scenario = load_scenario(name)
        for v in scenario.variants or (None,):
            yield pytest.param(name, v.label if v else "", id=f"{name}-{v.label}" if v else name)


@pytest.mark.parametrize("name, label", list(_variants()))
def test_every_scenario_runs_the_same_on_both_paths(name, label, paths, monkeypatch):
    scenario = load_scenario(name)
    if label:
        scenario = replace(scenario, **dict(next(v for v in scenario.variants if v.label == label).changes))
    plant = load_plant(scenario.plant)
    monkeypatch.delenv(sim.PYTHON_LOOP, raising=False)
    monkeypatch.setattr(sim, "COMPILE_PAYS_STEPS", 0)  # the default path, compiled whenever it can be
    fast = simulate(scenario, plant)[0]
    monkeypatch.setenv(sim.PYTHON_LOOP, "1")
    slow = simulate(scenario, plant)[0]
    (path, note), (forced, _) = paths
    assert forced == "python"
    if name in NONLINEAR or isinstance(scenario.controller, MPC):  # the MPC: a QP per sample, no program
        assert path == "python" and "not a linear piece" in note
        return
    assert path == "compiled", note
    assert_same(fast, slow)


@pytest.fixture(scope="module")
def quanser():
    return load_plant("quanser_ip01")


def both(plant, controller, **kwargs):
    """The same run on the compiled and the Python path (the compiled one checked to be compiled)."""
    settings = LoopSettings.checked(plant, duration=kwargs.pop("duration"), control_period=kwargs.pop("control_period", 1e-3),
                                    timestep=kwargs.pop("timestep", None), input_limit=kwargs.pop("input_limit", None),
                                    delay=kwargs.pop("delay", 0.0), disturbances=kwargs.pop("disturbances", ()),
                                    stop=kwargs.pop("stop", StopRules()))
    traces = []
    for flag in (True, False):
        loop = ClosedLoop(plant, controller, kwargs.get("estimator"), kwargs.get("sensors", Sensors()),
                          kwargs.get("reference"), settings, x0=kwargs["x0"], seed=kwargs.get("seed", 0), compiled=flag)
        traces.append(loop.execute(kwargs.get("sink")))
        assert loop.path == ("compiled" if flag else "python"), loop.path_note
    return traces


def test_integral_tracking_saturated_with_an_observer_and_an_encoder(quanser):
    """Anti-windup while the clamp holds, the observer not fused (an integral controller), encoder counts."""
    ctrl = Integral(q=(10.0, 10.0, 1.0, 1.0, 20.0), r=0.1)(quanser, 1e-3, 1.5)
    est = Observer((-20, -21, -22, -23))(quanser, 1e-3)
    sensors = Sensors(position=encoder(20000, noise_std=1e-4), angle=encoder(652, noise_std=1e-3))
    a, b = both(quanser, ctrl, x0=[0, 0.02, 0, 0], duration=6.0, estimator=est, sensors=sensors, input_limit=1.5,
                reference=lambda t: 0.3 if t >= 0.5 else 0.0, seed=3)
    assert a.saturated.any() and a.completed
    assert_same(a, b)


def test_five_states_delay_and_disturbances_on_a_motor_with_inductance():
    plant = load_plant("ifam_lqr")
    ctrl = LQR(r=0.1)(plant, 1e-3, plant.input_limit)
    a, b = both(plant, ctrl, x0=[0, 0.05, 0, 0, 0], duration=3.0, timestep=2.5e-4, delay=2e-3,
                disturbances=(Disturbance(1.0, 0.01, torque=0.05), Disturbance(1.0, 0.02, force=1.0)))
    assert a.state.shape[1] == 5 and a.estimate.shape[1] == 5
    assert_same(a, b)


def test_stops_fall_end_stop_and_non_finite_command(quanser):
    from invpend.controllers import OpenLoop

    fell = both(quanser, OpenLoop(0.0), x0=[0, 0.05, 0, 0], duration=5.0)
    assert fell[0].stop_reason.startswith("pendulum fell") and len(fell[0]) < 5001
    hit = both(quanser, OpenLoop(6.0), x0=[0, np.pi, 0, 0], duration=5.0, stop=StopRules(fall_angle=None))
    assert "end stop" in hit[0].stop_reason
    lqr = LQR(r=0.1)(quanser, 1e-3, 6.0)
    nan = both(quanser, OpenLoop(math.nan), x0=[0, 0.05, 0, 0], duration=1.0)  # a reference of NaN is refused
    assert nan[0].stop_reason == "diverged: the controller returned a non-finite command (nan)" and len(nan[0]) == 1
    inf = both(quanser, OpenLoop(-math.inf), x0=[0, 0.05, 0, 0], duration=1.0)
    assert inf[0].stop_reason == "diverged: the controller returned a non-finite command (-inf)"
    # A turn and a bit: |θ| > π/2 but 0.01 rad from upright, not a fall (the wrap test) until the feedback,
    # which sees 2π + 0.01, throws it over.
    wrapped = both(quanser, lqr, x0=[0, 2 * np.pi + 0.01, 0, 0], duration=1.0)
    for a, b in (fell, hit, nan, inf, wrapped):
        assert_same(a, b)
    assert len(wrapped[0]) > 100 and wrapped[0].stop_reason.startswith("pendulum fell")


def test_a_non_finite_state_stops_both_paths_alike(quanser):
    """MuJoCo resets a NaN state before mj_step's callback, so the check is exercised through mj_forward."""
    ctrl = PolePlacement((-2.5 + 1.65j, -2.5 - 1.65j, -10, -9))(quanser, 1e-3, 3.5)
    settings = LoopSettings.checked(quanser, duration=1.0, control_period=1e-3, timestep=None, input_limit=None,
                                    delay=0.0, disturbances=(), stop=StopRules())
    traces = []
    for flag in (True, False):
        loop = ClosedLoop(quanser, ctrl, None, Sensors(), None, settings, x0=[0, 0.05, 0, 0], seed=0, compiled=flag)
        loop._engine = loop._compiled_run()
        loop._ref = loop.ref.tolist()
        with control_callback(loop.callback if loop._engine is None else loop._engine.callback):
            mujoco.mj_step(loop.model, loop.data, 10)
            loop.data.qvel[loop.smap.theta_dof] = np.nan
            with pytest.raises(sim._Stop):
                mujoco.mj_forward(loop.model, loop.data)
                loop._pull(raise_stop=True)
        traces.append(loop.snapshot(loop.reason))
    assert traces[0].stop_reason == "diverged: the state is not finite" and len(traces[0]) == 10
    assert_same(*traces)


class Loud(IntegralTracking):
    """Overrides step (as when debugging with a print): it must run, so the loop cannot be compiled."""

    def step(self, t, x, r):
        if t >= 0.3:
            raise ValueError("debugging at 0.3 s")
        return super().step(t, x, r)


def test_the_compiled_path_is_really_used_and_can_be_refused(quanser, paths, monkeypatch):
    gain = LQR(r=0.1)(quanser, 1e-3, 6.0).gain
    monkeypatch.delenv(sim.PYTHON_LOOP, raising=False)
    run(quanser, StateFeedbackControl(gain), x0=[0, 0.05, 0, 0], duration=0.5, compiled=True)
    run(quanser, StateFeedbackControl(gain), x0=[0, 0.05, 0, 0], duration=0.5, compiled=False)
    monkeypatch.setenv(sim.PYTHON_LOOP, "1")
    run(quanser, StateFeedbackControl(gain), x0=[0, 0.05, 0, 0], duration=0.5, compiled=True)
    assert [p for p, _ in paths] == ["compiled", "python", "python"]
    assert "INVPEND_PYTHON_LOOP=1" in paths[2][1]
    monkeypatch.delenv(sim.PYTHON_LOOP)
    # The compiled callback never calls the controller's Python step: break it and the run is unchanged.
    broken = StateFeedbackControl(gain)
    reference = run(quanser, broken, x0=[0, 0.05, 0, 0], duration=0.5, compiled=True)
    broken.reset = lambda: setattr(broken, "step", None)  # reset() as the loop calls it leaves no step at all
    assert_same(run(quanser, broken, x0=[0, 0.05, 0, 0], duration=0.5, compiled=True), reference)
    assert paths[-1][0] == "compiled"


def test_a_controller_that_raises_on_the_python_path_propagates_and_the_callback_is_removed(quanser, paths):
    gain = Integral(q=(10.0, 10.0, 1.0, 1.0, 20.0), r=0.1)(quanser, 1e-3, 6.0).gain
    with pytest.raises(ValueError, match="debugging at 0.3 s"):
        run(quanser, Loud(gain, 1e-3, 6.0), x0=[0, 0.05, 0, 0], duration=1.0)
    assert paths[-1] == ("python", "the controller (Loud) overrides step() but not program()")
    assert mujoco.get_mjcb_control() is None
    clean = run(quanser, LQR(r=0.1)(quanser, 1e-3, 6.0), x0=[0, 0.05, 0, 0], duration=1.0)
    assert clean.completed and paths[-1][0] == "compiled" and mujoco.get_mjcb_control() is None


class Sink:
    """A recorder stand-in: the length of every send, and Ctrl-C at the n-th send if asked."""

    chunk_seconds = 0.7

    def __init__(self, interrupt_at=None):
        self.sends, self.events, self.interrupt_at = [], [], interrupt_at

    def send(self, trace, *, final=True):
        self.sends.append((len(trace), final))
        if len(self.sends) == self.interrupt_at:
            raise KeyboardInterrupt

    def event(self, t, kind, text):
        self.events.append((t, kind, text))


def test_recorder_chunks_and_ctrl_c_between_them_match(quanser):
    ctrl = LQR(r=0.1)(quanser, 1e-3, 6.0)
    sinks = Sink(), Sink()
    traces = [run(quanser, ctrl, x0=[0, 0.05, 0, 0], duration=3.0, recorder=s, compiled=c)
              for s, c in zip(sinks, (True, False))]
    assert sinks[0].sends == sinks[1].sends and len(sinks[0].sends) == 5
    assert_same(*traces)
    cut = []
    for flag in (True, False):
        with pytest.raises(sim.RunInterrupted) as stopped:
            run(quanser, ctrl, x0=[0, 0.05, 0, 0], duration=3.0, recorder=Sink(interrupt_at=2), compiled=flag)
        cut.append(stopped.value.trace)
    assert cut[0].stop_reason == sim.INTERRUPTED and len(cut[0]) == 1400  # samples 0 to 1399 before 1.4 s
    assert_same(*cut)
    assert mujoco.get_mjcb_control() is None


def test_the_early_stop_flag_is_read_between_chunks_of_at_most_half_a_second():
    assert sim.POLL_SECONDS == 0.5
    assert list(sim._chunks(2500, 2500, 1000)) == [(1000, False), (1000, False), (500, False)]
    assert list(sim._chunks(2500, 700, 1000)) == [(700, True), (300, False), (400, True), (600, False),
                                                  (100, True), (400, False)]


def test_programs_are_frozen_and_typed(quanser):
    prog = LQR(r=0.1)(quanser, 1e-3, 6.0).program()
    assert prog.kind == "feedback" and not prog.K.flags.writeable
    with pytest.raises(ValueError):
        prog.K[0] = 1.0
    assert Observer((-20, -21, -22, -23))(quanser, 1e-3).program().M.shape == (4, 7)
    with pytest.raises(ValueError, match="kind"):
        compiled.LinearProgram("quadratic")


def _in_subprocess(code: str, **env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], env={**os.environ, **env}, capture_output=True, text=True,
                          timeout=300, check=False)


def test_importing_the_package_does_not_import_numba():
    code = ("import sys, invpend, invpend.sim, invpend.controllers, invpend.estimators, invpend.compiled, "
            "invpend.kernels, invpend.recipes; print('numba' in sys.modules)")
    assert _in_subprocess(code).stdout.strip() == "False"


def test_a_cache_that_cannot_be_written_costs_a_compile_not_the_run(tmp_path):
    """NUMBA_CACHE_DIR under a file (it cannot be created): the run is still compiled and the same."""
    blocked = tmp_path / "file"
    blocked.write_text("")
    code = ("import numpy as np, invpend.sim as sim; from invpend import load_plant; from invpend.recipes import LQR\n"
            "p = load_plant('quanser_ip01'); c = LQR(r=0.1)(p, 1e-3, 6.0); seen = []\n"
            "a = sim.run(p, c, x0=[0, 0.05, 0, 0], duration=0.5, compiled=True); b = sim.run(p, c, x0=[0, 0.05, 0, 0], duration=0.5, compiled=False)\n"
            "from invpend import kernels; print(bool(kernels._KERNELS), np.array_equal(a.state, b.state))")
    result = _in_subprocess(code, NUMBA_CACHE_DIR=str(blocked / "cache"))
    assert result.stdout.split() == ["True", "True"], result.stderr[-2000:]


def test_by_default_the_compiled_path_is_taken_when_it_pays():
    """A short run in a fresh process takes the Python path (numba's load would cost more than it saves);
    once numba is loaded, or for a long run, the compiled one."""
    code = ("import sys, invpend.sim as sim; from invpend import load_plant; from invpend.recipes import LQR\n"
            "p = load_plant('quanser_ip01'); c = LQR(r=0.1)(p, 1e-3, 6.0); paths = []\n"
            "def go(**kw):\n"
            "    s = sim.LoopSettings.checked(p, duration=kw.pop('duration'), control_period=1e-3, timestep=None,\n"
            "        input_limit=None, delay=0.0, disturbances=(), stop=sim.StopRules())\n"
            "    loop = sim.ClosedLoop(p, c, None, sim.Sensors(), None, s, x0=[0, 0.05, 0, 0], seed=0, **kw)\n"
            "    loop.execute(); paths.append(loop.path)\n"
            "go(duration=1.0); go(duration=sim.COMPILE_PAYS_STEPS * 1e-3); go(duration=1.0)\n"
            "print(' '.join(paths))")
    assert _in_subprocess(code).stdout.split() == ["python", "compiled", "compiled"]


def test_a_short_swing_up_says_it_has_no_compiled_program_not_that_it_is_short():
    """A swing-up always runs in Python: the reason given is the controller without a program, also for a short run
    in a fresh process (where the short-run rule would otherwise answer first)."""
    code = ("import sys, invpend.sim as sim; from invpend import load_plant; from invpend.recipes import SwingUp\n"
            "p = load_plant('usp_lasi'); c = SwingUp()(p, 1e-3, p.input_limit)\n"
            "s = sim.LoopSettings.checked(p, duration=0.2, control_period=1e-3, timestep=None, input_limit=None,\n"
            "    delay=0.0, disturbances=(), stop=sim.StopRules())\n"
            "loop = sim.ClosedLoop(p, c, None, sim.Sensors(), None, s, x0=[0, 3.1, 0, 0], seed=0); loop.execute()\n"
            "print(loop.path, '|', loop.path_note, '|', 'numba' in sys.modules)")
    path, note, numba = (part.strip() for part in _in_subprocess(code).stdout.split("|"))
    assert path == "python" and numba == "False"
    assert note == "the controller (Switching) is not a linear piece with a program"


def test_a_configuration_s_kernel_is_written_once_and_loaded_from_the_cache_after(tmp_path):
    """The first process compiles the kernel of its configuration into the cache; the next loads it (a cache hit)."""
    code = ("import sys, invpend.sim as sim; from invpend import kernels, load_plant; from invpend.recipes import LQR\n"
            "p = load_plant('quanser_ip01'); c = LQR(r=0.1)(p, 1e-3, 6.0)\n"
            "t = sim.run(p, c, x0=[0, 0.05, 0, 0], duration=0.2, compiled=True)\n"
            "(shape, cf), = kernels._KERNELS.items(); print(cf.cache_hits, ' '.join(map(str, shape)))")
    env = {"XDG_CACHE_HOME": str(tmp_path), "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    first, second = _in_subprocess(code, **env), _in_subprocess(code, **env)
    assert first.returncode == 0 and second.returncode == 0, first.stderr[-2000:] + second.stderr[-2000:]
    (hits1, *shape1), (hits2, *shape2) = first.stdout.split(), second.stdout.split()
    assert (hits1, hits2) == ("0", "1") and shape1 == shape2
    files = list((tmp_path / "numba" / "kernels").glob("invpend_kernel_*.py"))
    assert len(files) == 1 and f"header values ({', '.join(shape1)})" in files[0].read_text()


def test_without_the_kernel_s_source_the_run_takes_the_python_path_and_says_why(quanser, monkeypatch):
    """An installation without .py files (inspect cannot read the kernel's template): a warning, the Python path."""
    import inspect

    def no_source(_):
        raise OSError("could not get source code")

    monkeypatch.setattr(kernels, "_KERNELS", {})
    monkeypatch.setattr(kernels, "_POINTERS", {})
    monkeypatch.setattr(inspect, "getsource", no_source)
    kernels._texts.cache_clear()
    settings = sim.LoopSettings.checked(quanser, duration=0.05, control_period=1e-3, timestep=None, input_limit=None,
                                        delay=0.0, disturbances=(), stop=sim.StopRules())
    loop = sim.ClosedLoop(quanser, LQR(r=0.1)(quanser, 1e-3, 6.0), None, Sensors(), None, settings,
                          x0=[0, 0.05, 0, 0], seed=0, compiled=True)
    with pytest.warns(RuntimeWarning, match="kernel's source cannot be read"):
        trace = loop.execute()
    assert loop.path == "python" and trace.completed


def test_the_log_says_whether_a_kernel_was_compiled_or_loaded(quanser, monkeypatch, caplog):
    monkeypatch.setattr(kernels, "_KERNELS", {})
    monkeypatch.setattr(kernels, "_POINTERS", {})
    settings = sim.LoopSettings.checked(quanser, duration=0.05, control_period=1e-3, timestep=None, input_limit=None,
                                        delay=0.0, disturbances=(), stop=sim.StopRules())
    loop = sim.ClosedLoop(quanser, LQR(r=0.1)(quanser, 1e-3, 6.0), None, Sensors(), None, settings,
                          x0=[0, 0.05, 0, 0], seed=0, compiled=True)
    with caplog.at_level("INFO", logger="invpend"):
        loop.execute()
    assert loop.path == "compiled"
    assert any(r.getMessage().startswith("the closed loop's kernel for this configuration: ")
               and ("loaded from the cache in" in r.getMessage() or "compiled (once per machine) in" in r.getMessage())
               for r in caplog.records)
