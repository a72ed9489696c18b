"""Stepping MuJoCo: the only module that calls ``mj_step``.

- :func:`rollout`: the plant open loop, a given input at every physics step.
- :func:`run`: the closed loop. The controller runs inside MuJoCo's control
  callback (``mujoco.set_mjcb_control``), as a digital controller runs on
  the rig: at each sample t = k·Ts the sensors read the true state, the
  estimator updates from the measurement, the controller computes u, u is
  clamped to the input limit and held (zero-order hold) until the next
  sample. The physics timestep must divide Ts. An optional pure delay
  shifts the applied input by whole physics steps.

The callback is installed by :func:`control_callback`, which refuses to
overwrite another one and always removes its own, also when the controller
raises (the exception then reaches the caller). A run stops early, with a
reason, on a non-finite state, a fallen pendulum or an end stop. Ctrl-C
ends it too: :class:`RunInterrupted` carries the samples taken so far (and
the recorder, if any, has them, with an "interrupted" event last).

Two paths, one trace. When the controller and the estimator are linear
pieces (their ``program()`` gives a :class:`~invpend.compiled.LinearProgram`),
the per-step work runs in one compiled C callback (:mod:`invpend.compiled`,
numba), which stops through memory read between ``mj_step`` chunks;
otherwise, or with ``run(..., compiled=False)`` or ``INVPEND_PYTHON_LOOP=1``
in the environment, it runs in Python (:meth:`ClosedLoop.sample`,
:meth:`ClosedLoop.physics_step`). Both give the same trace. By default
(``compiled=None``) the compiled path is taken when it pays: when numba is
loaded already (a sweep, a second run) or the run is long
(:data:`COMPILE_PAYS_STEPS`); loading numba costs about 0.3–0.5 s, which a
short single run would not win back.

Runs step with MuJoCo's built-in profiler off (:mod:`invpend.profiler`):
the bindings switch it on, and for this small model its clock reads cost
about 40 % of a step. :func:`run` also reuses the MjData of a finished run
of the same model (reset), which costs 10 µs instead of 0.3 ms.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import math
import numbers
import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from invpend import profiler
from invpend.errors import Interrupted, InvpendError
from invpend.interfaces import Controller, Estimator, Sink
from invpend.mjcf import build_model, build_spec
from invpend.model import wrap
from invpend.params import Plant
from invpend.sensors import Readout, Sensors
from invpend.state import StateMap
from invpend.trace import INTERRUPTED, Trace, assemble

_log = logging.getLogger("invpend")

POLL_SECONDS = 0.5
"""Longest ``mj_step`` call on the compiled path [s of simulated time]: how soon a stop or Ctrl-C is seen."""

BETWEEN_SECONDS = 0.01
"""Simulated time between two calls of a loop's ``between`` hook [s]: how often a paced run checks the
wall clock, and a live viewer is refreshed (100 Hz)."""


def paced(rate: float = 1.0) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
    """A ``between`` hook (see :func:`run`) that holds the simulation to ``rate`` times the wall clock:
    simulated time t is reached no sooner than t / rate seconds after the hook's first call (which comes
    after the first :data:`BETWEEN_SECONDS`, computed in far less)."""
    start = None

    def wait(model: mujoco.MjModel, data: mujoco.MjData) -> None:
        nonlocal start
        t, now = float(data.time), time.perf_counter()
        if start is None:
            start = now
        ahead = start + t / rate - now
        if ahead > 0:
            time.sleep(ahead)

    return wait

__all__ = [
    "PYTHON_LOOP",
    "ClosedLoop",
    "Disturbance",
    "LoopSettings",
    "RunInterrupted",
    "StopRules",
    "check_length",
    "control_callback",
    "rollout",
    "run",
    "steps_in",
]

PYTHON_LOOP = "INVPEND_PYTHON_LOOP"
"""Environment variable: set to 1 to run every closed loop on the Python path (to debug a controller)."""

COMPILE_PAYS_STEPS = 150_000
"""Physics steps from which a run takes the compiled path by default even when numba is not loaded yet:
the Python path costs about 4 µs per step more, numba's import and a cached kernel about 0.4 s once (a
configuration's first compile on a machine, about 3 s, once)."""


def _check_kinds(plant, stop, disturbances) -> None:
    """Refuse, in one line, a run's argument of the wrong kind: a path for the plant, a dict for the stop rules,
    something else than a list of Disturbance, or a push whose force or torque is not a number."""
    if not isinstance(plant, Plant):
        raise InvpendError(f"plant: got {type(plant).__name__} {plant!r:.60}; give a Plant, e.g. "
                           "invpend.load_plant('my_rig.toml')")
    if not isinstance(stop, StopRules):
        raise InvpendError(f"stop: got {type(stop).__name__}; give invpend.sim.StopRules(fall_angle=..., "
                           "end_stop_margin=...)")
    if not isinstance(disturbances, (list, tuple)) or not all(isinstance(d, Disturbance) for d in disturbances):
        raise InvpendError(f"disturbances: give a list of invpend.sim.Disturbance, got {disturbances!r:.60}")
    for dist in disturbances:
        for name, value in (("force", dist.force), ("torque", dist.torque)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise InvpendError(f"disturbance at t = {dist.time!r}: {name} must be a number, got {value!r}")


def _finite(name: str, value, unit: str, *, positive: bool = True) -> float:
    """``value`` as a float, or an error naming it unless it is finite and > 0 (>= 0 without ``positive``)."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise InvpendError(f"{name} must be a number [{unit}], got {value!r}") from None
    if not math.isfinite(number) or number < 0 or (positive and number == 0):
        raise InvpendError(f"{name} must be finite and {'>' if positive else '>='} 0 [{unit}], got {number:g}")
    return number


def steps_in(duration: float, timestep: float, what: str = "steps") -> int:
    """Whole number of ``timestep`` in ``duration``, or an error if it is not one (or either is not finite and > 0)."""
    duration, timestep = _finite("duration", duration, "s"), _finite("timestep", timestep, "s")
    n = round(duration / timestep)
    if n < 1 or not math.isclose(n * timestep, duration, rel_tol=1e-9, abs_tol=1e-12):
        raise InvpendError(f"duration {duration:g} s is not a whole number of {timestep:g} s {what}")
    return n


def rollout(plant: Plant, x0, duration: float, *, timestep: float = 1e-3, u=0.0) -> tuple[np.ndarray, np.ndarray]:
    """Simulate the plant in MuJoCo open loop.

    Args:
        plant: the rig.
        x0: initial state ``[x, θ, ẋ, θ̇(, i)]`` [m, rad, m/s, rad/s, A].
        duration: simulated time [s], a whole number of timesteps.
        timestep: physics timestep [s].
        u: input [V or force command]: a constant, or one value per physics step.

    Returns:
        ``t`` (N+1,) [s] and the states ``X`` (N+1, n).
    """
    model = build_model(plant, timestep=timestep)
    data = mujoco.MjData(model)
    smap = StateMap.of(model)
    smap.write(data, x0)
    n = steps_in(duration, timestep)
    inputs = np.broadcast_to(np.asarray(u, float), (n,))
    X = np.empty((n + 1, smap.size))
    smap.read(data, X[0])
    with profiler.off():
        for k in range(n):
            data.ctrl[smap.drive] = inputs[k]
            mujoco.mj_step(model, data)
            smap.read(data, X[k + 1])
    return np.arange(n + 1) * timestep, X


@contextlib.contextmanager
def control_callback(fn: Callable[[mujoco.MjModel, mujoco.MjData], None]):
    """Install ``fn`` as MuJoCo's (process-global) control callback for the block.

    Refuses to replace a callback that is already installed, and removes
    ``fn`` on leaving, whether the block ends normally or by an exception.
    """
    if mujoco.get_mjcb_control() is not None:
        raise InvpendError("a MuJoCo control callback is already installed")
    mujoco.set_mjcb_control(fn)
    try:
        yield
    finally:
        mujoco.set_mjcb_control(None)


@dataclass(frozen=True)
class Disturbance:
    """A push on the cart and/or a tap on the pendulum, held for ``duration``.

    Attributes:
        time: start [s].
        duration: how long it acts [s] (rounded to whole physics steps, at least one).
        force: force on the cart along +x [N].
        torque: torque on the pendulum, positive toward +θ [N·m].
    """

    time: float
    duration: float
    force: float = 0.0
    torque: float = 0.0

    def steps(self, h: float) -> int:
        """The physics steps of ``h`` [s] it acts for: its duration rounded to whole steps, at least one."""
        return max(1, round(self.duration / h))


@dataclass(frozen=True)
class StopRules:
    """When a run ends early.

    Attributes:
        fall_angle: stop when the pendulum is farther than this from upright
            [rad] (angle wrapped to [−π, π)); None never stops for the angle.
        end_stop_margin: stop when |x| ≥ travel/2 − margin [m]; None never
            stops for the track (the cart then rests on the stop).
    """

    fall_angle: float | None = np.pi / 2
    end_stop_margin: float | None = 0.0


@functools.lru_cache(maxsize=16)
def loop_model(plant: Plant, timestep: float) -> mujoco.MjModel:
    """The plant's model, compiled once per (plant, timestep): runs only read it.

    One ``userdata`` slot per mjData: the compiled callback finds its run there (:mod:`invpend.compiled`).
    """
    spec = build_spec(plant, timestep)
    spec.nuserdata = 1
    return spec.compile()


_SPARE_DATA: dict[tuple, list[mujoco.MjData]] = {}
"""MjData that finished runs gave back, by their model's sizes (every ``n*`` count of MjModel)."""


_SIZE_NAMES: list[str] = []  # MjModel's integer n* counts (nq, nbody, narena, …), found on the first model


def _sizes(model: mujoco.MjModel) -> tuple[int, ...] | bytes:
    sizes = getattr(model, "_sizes", None)  # the bindings' own array of every n* count: 50 times quicker
    if isinstance(sizes, np.ndarray):
        return sizes.tobytes()
    if not _SIZE_NAMES:
        _SIZE_NAMES.extend(a for a in dir(model) if a.startswith("n") and isinstance(getattr(model, a), int))
    return tuple(getattr(model, name) for name in _SIZE_NAMES)


@contextlib.contextmanager
def borrowed_data(plant: Plant, timestep: float):
    """An MjData for :func:`loop_model`'s model, given back after the block: one made costs 0.6 ms, one reset
    10 µs. An MjData fits any model of the same sizes, so a plant with other values (a sweep's sample, a
    campaign's) borrows one too; the loop resets it for its own model."""
    model = loop_model(plant, timestep)
    spare = _SPARE_DATA.setdefault(_sizes(model), [])
    data = spare.pop() if spare else mujoco.MjData(model)
    try:
        yield data
    finally:
        spare.append(data)


NAN_STATE = "diverged: the state is not finite"


def _command(u) -> float:
    """A controller's return as a float, or an InvpendError saying what it returned instead."""
    if isinstance(u, numbers.Real) and not isinstance(u, bool):
        return float(u)
    raise InvpendError(f"the controller's step returned {u!r:.60} ({type(u).__name__}); it must return the command "
                       "u, one number")


def _nan_command(u: float) -> str:
    return f"diverged: the controller returned a non-finite command ({u})"


def _end_stop(x: float, half: float) -> str:
    return f"hit the end stop at x = {x:+.3f} m (track ±{half:.3f} m)"


def _fell(theta: float, fall: float) -> str:
    angle = abs(wrap(theta))
    digits = 2 if round(angle, 2) > round(fall, 2) else 4  # one step past the limit: shown apart from it
    return f"pendulum fell: |θ| = {angle:.{digits}f} rad > {fall:.{digits}f} rad"


def _chunks(total: int, send_every: int, poll_every: int):
    """``(steps, send)`` for each ``mj_step`` call: at most ``poll_every`` steps, the sink fed every ``send_every``."""
    done = 0
    while done < total:
        end = min(total, (done // poll_every + 1) * poll_every, (done // send_every + 1) * send_every)
        yield end - done, end % send_every == 0 and end < total
        done = end


class _Stop(Exception):
    """Raised inside the callback to end a run early."""


class RunInterrupted(Interrupted, KeyboardInterrupt):
    """Ctrl-C stopped :func:`run`; the samples taken so far are in ``trace``.

    An :class:`~invpend.errors.Interrupted` for the command line and a
    ``KeyboardInterrupt`` for code that stops on Ctrl-C.

    Attributes:
        trace: the partial trace (every sample taken, all arrays the same length).
        t: simulated time reached [s].
        label: the scenario variant that was running ("" if none; set by the scenario runner).
    """

    def __init__(self, trace: Trace, label: str = ""):
        self.trace, self.label = trace, label
        self.t = float(trace.t[-1]) if len(trace) else 0.0
        super().__init__(f"interrupted at t = {self.t:.3f} s")

    def __reduce__(self):  # picklable (sweep workers), despite the custom constructor
        return type(self), (self.trace, self.label)


def check_length(duration: float, control_period: float, states: int = 5) -> int:
    """Samples of a run of ``duration`` [s] at ``control_period`` [s] (one at t = 0 and one per period).

    Refuses (InvpendError) a duration that is not finite and > 0, not a whole
    number of control periods, or so long that a trace of ``states`` states
    would not fit in half the machine's memory.
    """
    samples = steps_in(duration, control_period, "control periods") + 1
    need = float(samples) * 8 * (3 * states + 12)  # bytes: the log, the estimate, times, reference, inputs, ...
    try:
        have = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, ValueError, OSError):
        return samples
    if need > have / 2:
        raise InvpendError(f"duration {duration:g} s is too long: its {float(samples):.4g} samples would need "
                           f"more than half of this machine's {have / 1e9:.3g} GB")
    return samples


@dataclass(frozen=True)
class LoopSettings:
    """The numbers of one closed-loop run, checked (see :func:`run` for their meaning).

    Attributes:
        control_period: Ts [s].
        timestep: the physics step h [s], a divisor of Ts.
        sub: physics steps per control period.
        samples: control samples, one at t = 0 and one per period.
        limit: the clamp on |u| [V].
        delay_steps: pure input delay in physics steps.
        disturbances: pushes and taps.
        stop: early-stop rules.
    """

    control_period: float
    timestep: float
    sub: int
    samples: int
    limit: float
    delay_steps: int
    disturbances: tuple[Disturbance, ...]
    stop: StopRules

    @classmethod
    def checked(cls, plant: Plant, *, duration, control_period, timestep, input_limit, delay, disturbances,
                stop: StopRules) -> LoopSettings:
        """The settings, or an InvpendError naming the first number that is not usable."""
        _check_kinds(plant, stop, disturbances)
        control_period = _finite("control period", control_period, "s")
        h = control_period if timestep is None else _finite("physics timestep", timestep, "s")
        sub = round(control_period / h)
        if sub < 1 or not math.isclose(sub * h, control_period, rel_tol=1e-9):
            raise InvpendError(f"physics timestep {h:g} s does not divide the control period {control_period:g} s")
        samples = check_length(duration, control_period, len(plant.state_names))
        limit = plant.input_limit if input_limit is None else _finite("input limit", input_limit, "V")
        if not limit <= plant.input_limit:
            raise InvpendError(f"input limit {limit:g} must be in (0, {plant.input_limit:g}] (the plant's limit)")
        delay = _finite("delay", delay, "s", positive=False)
        delay_steps = round(delay / h)
        if not math.isclose(delay_steps * h, delay, abs_tol=1e-12):
            raise InvpendError(f"delay {delay:g} s is not a whole number of {h:g} s physics steps")
        for dist in disturbances:
            _finite("disturbance time", dist.time, "s", positive=False)
            _finite("disturbance duration", dist.duration, "s", positive=False)
            if not (math.isfinite(dist.force) and math.isfinite(dist.torque)):
                raise InvpendError(f"disturbance at t = {dist.time:g} s: force and torque must be finite, "
                                   f"got {dist.force:g} N, {dist.torque:g} N·m")
        if stop.fall_angle is not None and not stop.fall_angle > 0:  # inf: never; NaN refused too
            raise InvpendError(f"stop.fall_angle must be > 0 [rad] or None, got {stop.fall_angle!r}")
        if stop.end_stop_margin is not None and not 0 <= stop.end_stop_margin < plant.cart.travel / 2:
            raise InvpendError(f"stop.end_stop_margin must be in [0, {plant.cart.travel / 2:g}) [m] (half the travel) "
                               f"or None, got {stop.end_stop_margin!r}")
        return cls(control_period, h, sub, samples, limit, delay_steps, tuple(disturbances), stop)

    @property
    def physics_steps(self) -> int:
        """Physics steps from the first sample to the last."""
        return (self.samples - 1) * self.sub


def _checked_x0(x0, n: int) -> np.ndarray:
    try:
        x0 = np.asarray(x0, float)
    except (TypeError, ValueError):
        raise InvpendError(f"x0 must be numbers [m, rad, m/s, rad/s], got {x0!r:.60}") from None
    if x0.ndim != 1 or not 4 <= len(x0) <= n or not np.all(np.isfinite(x0)):
        count, units = ("4 or 5", ", A") if n > 4 else ("4", "")
        raise InvpendError(f"x0 must be {count} finite numbers [m, rad, m/s, rad/s{units}], got {x0.tolist()}")
    if abs(x0[1]) > 3 * math.pi:  # past a turn and a half: an angle in degrees, most likely
        raise InvpendError(f"x0: θ = {x0[1]:g} rad is more than a turn and a half (θ is from upright, in radians: "
                           "degrees?)")
    return x0


def _pushes(disturbances, h: float) -> dict[int, list[tuple[float, float]]]:
    """Physics step -> (force [N], torque [N·m]) changes: each disturbance on at its start, off after its duration."""
    pushes: dict[int, list[tuple[float, float]]] = {}
    for dist in disturbances:
        start = round(dist.time / h)
        pushes.setdefault(start, []).append((dist.force, dist.torque))
        pushes.setdefault(start + dist.steps(h), []).append((-dist.force, -dist.torque))
    return pushes


def _reference(reference, times: np.ndarray) -> np.ndarray:
    """r(t) at every sample time [m], read-only; an InvpendError for a reference that is not a function of t or
    gives a value that is not a finite number."""
    if not callable(reference):
        raise InvpendError(f"reference: give a function r(t) [m], e.g. invpend.recipes.Step(0.3); got "
                           f"{reference!r:.40} ({type(reference).__name__})")
    try:
        r = np.array([reference(t) for t in times], float)
    except (TypeError, ValueError) as exc:
        raise InvpendError(f"reference: r(t) must give one number [m] at each t; {exc}") from None
    if r.ndim != 1:
        raise InvpendError(f"reference: r(t) must give one number [m] at each t, got {reference(times[0])!r:.40}")
    bad = ~np.isfinite(r)
    if bad.any():
        k = int(np.argmax(bad))
        raise InvpendError(f"reference: r(t) is {r[k]} at t = {times[k]:g} s; it must be a finite number [m]")
    return _read_only(r)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@functools.lru_cache(maxsize=4)
def _sample_times(samples: int, control_period: float) -> np.ndarray:
    """The sample times [s], read-only and shared by the runs of that length and period (a sweep's samples)."""
    return _read_only(np.arange(samples) * control_period)


@functools.lru_cache(maxsize=4)
def _no_reference(samples: int) -> np.ndarray:
    """A reference of zeros, read-only and shared as :func:`_sample_times`."""
    return _read_only(np.zeros(samples))


def check_pieces(controller, estimator, sensors, control_period: float) -> None:
    """Refuse, in one line, a piece that is not one (a recipe not yet designed, a duck) or one designed for
    another control period."""
    for what, piece, base, design in (("controller", controller, Controller, "(plant, dt, limit)"),
                                      ("estimator", estimator, Estimator, "(plant, dt)")):
        if piece is None and what == "estimator":
            continue
        if base not in type(piece).__mro__:
            hint = (f"a recipe, not a designed {what}: design it first, {type(piece).__name__}(...){design}"
                    if callable(piece) and not callable(getattr(piece, "step", None)) else
                    f"not a {what}: subclass invpend.interfaces.{base.__name__} ({', '.join(_METHODS[what])})")
            raise InvpendError(f"{what}: got {type(piece).__name__}, {hint}")
        period = piece.sample_period()
        if period is not None and not math.isclose(period, control_period, rel_tol=1e-9):
            raise InvpendError(f"{what}: designed for a {period * 1e3:g} ms period, and this run samples every "
                               f"{control_period * 1e3:g} ms: design it at the run's period")
    if not isinstance(sensors, Sensors):
        raise InvpendError(f"sensors: got {type(sensors).__name__}; give invpend.sensors.Sensors(position=..., "
                           "angle=...)")


_METHODS = {"controller": ("step", "reset", "describe", "mode_switches"), "estimator": ("step", "reset", "describe")}


class ClosedLoop:
    """One closed-loop run: the MuJoCo model and data, the sample buffers, and the callback that fills them.

    :meth:`sample` is one control sample (read, estimate, control, log, hold
    the clamped input); :meth:`physics_step` runs at every physics step
    (disturbances, a sample every ``sub`` steps, the delay line);
    :meth:`snapshot` is the trace so far; :meth:`execute` steps MuJoCo with
    the callback installed and feeds the sink. Built by :func:`run`.

    With ``compiled`` (and neither ``INVPEND_PYTHON_LOOP=1`` nor a piece
    without a program), :meth:`execute` installs the compiled callback of
    :mod:`invpend.compiled` instead, which does the work of :meth:`sample` and
    :meth:`physics_step` into the same buffers. Afterwards ``path`` says
    which ran ("compiled" or "python") and ``path_note`` why not compiled.
    ``data`` lends an MjData of the model's sizes instead of making one (0.5 ms).
    """

    def __init__(self, plant: Plant, controller: Controller, estimator: Estimator | None, sensors: Sensors,
                 reference: Callable[[float], float] | None, settings: LoopSettings, *, x0, seed: int,
                 compiled: bool | None = None, data: mujoco.MjData | None = None):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise InvpendError(f"seed must be a whole number >= 0, got {seed!r}")
        check_pieces(controller, estimator, sensors, settings.control_period)
        self.plant, self.controller, self.estimator, self.settings = plant, controller, estimator, settings
        self.model = loop_model(plant, settings.timestep)
        if data is None:
            self.data = mujoco.MjData(self.model)
        else:  # lent by the caller (a batch's scratch for a model of these sizes): reset, as a new one would be
            self.data = data
            mujoco.mj_resetData(self.model, data)
        self.smap = StateMap.of(self.model)
        x0 = _checked_x0(x0, self.smap.size)
        if abs(x0[0]) > plant.cart.travel / 2:
            raise InvpendError(f"x0: the cart starts at x = {x0[0]:g} m, beyond the end stops at ±{plant.cart.travel / 2:g} m")
        self.smap.write(self.data, x0)
        self.readout: Readout = sensors.start(np.random.default_rng(seed), settings.samples)
        controller.reset()  # a fresh start: integrators, filters and estimates from the beginning
        if estimator is not None:
            estimator.reset()
        samples, n = settings.samples, self.smap.size
        self.times = _sample_times(samples, settings.control_period)
        self.ref = _no_reference(samples) if reference is None else _reference(reference, self.times)
        # The trace's buffers. Only the first k_next rows are ever read, so the log and the estimate are left
        # unset: filling them with NaN cost a sweep's 10 s sample 0.4 ms, a quarter of its Python.
        self.log = np.empty((samples, n + 3))  # per sample: [true state (n) | measured x, θ | u commanded]
        self.estimate: np.ndarray | None = None  # allocated at the first sample, from the estimate's length
        # The applied input, only with a delay (a stopped sample's stays NaN); else it is clip(u commanded).
        self.u_app = np.full(samples if settings.delay_steps else 1, np.nan)
        self.fused = None  # on the Python path, a linear estimator + state feedback as one step (execute)
        self.pushes = _pushes(settings.disturbances, settings.timestep)
        self.ring = [0.0] * settings.delay_steps  # commands of the last delay_steps physics steps
        self.u_prev, self.reason, self.k_next, self.step_index = 0.0, None, 0, 0
        self._y, self._s = [0.0, 0.0], np.empty(n)
        self._ref: list[float] = []  # the reference as Python floats, made for the Python path (execute)
        half, stop = plant.cart.travel / 2, settings.stop
        self._half = half
        self._x_stop = math.inf if stop.end_stop_margin is None else half - stop.end_stop_margin
        self._fall = math.inf if stop.fall_angle is None else stop.fall_angle
        self.compiled, self.path, self.path_note = compiled, "python", ""
        self._engine = None  # the compiled run (invpend.compiled.Run) while execute uses it

    def sample(self, m=None, d=None) -> None:
        """One control sample; also the control callback itself when there is nothing else to do per step."""
        k = self.k_next
        smap, y = self.smap, self._y
        q, v = self.data.qpos.tolist(), self.data.qvel.tolist()
        x, th, xdot, thdot = q[smap.x_qpos], q[smap.theta_qpos], v[smap.x_dof], v[smap.theta_dof]
        if x + th + xdot + thdot != x + th + xdot + thdot:  # NaN
            self._stop(NAN_STATE)
        if self.readout.ideal:
            y[0], y[1] = x, th
        else:
            self.readout.measure(k, x, th, y)
        act = smap.current_act
        if self.fused is not None:
            xh, u = self.fused(y, self.u_prev, self._ref[k])
        else:
            if self.estimator is None:
                xh = self._s
                xh[0], xh[1], xh[2], xh[3] = x, th, xdot, thdot
                if act is not None:
                    xh[4] = self.data.act[act]
            else:
                xh = self.estimator.step(y, self.u_prev)
        if self.estimate is None:  # the first sample: the estimate's length is checked once
            if not 4 <= len(xh) <= smap.size:
                raise InvpendError(f"the estimator's step returned {len(xh)} entries; it must return the state "
                                   f"estimate [x, θ, ẋ, θ̇]{' (and the current)' if smap.size > 4 else ''}, "
                                   f"{'4' if smap.size == 4 else f'4 or {smap.size}'} entries")
            self.estimate = np.empty((self.settings.samples, len(xh)))
        self.estimate[k] = xh  # logged before the controller sees it: a step that changes x in place changes no log
        if self.fused is None:
            u = self.controller.step(k * self.settings.control_period, xh, self._ref[k])
            if type(u) is not float:
                u = _command(u)
        self.log[k] = (x, th, xdot, thdot, y[0], y[1], u) if act is None else \
            (x, th, xdot, thdot, self.data.act[act], y[0], y[1], u)
        self.k_next = k + 1  # the samples in the log: a sample stopped before this line is not in the trace
        if u - u != 0.0:  # NaN or ±inf
            self._stop(_nan_command(u))
        limit = self.settings.limit
        self.u_prev = limit if u > limit else (-limit if u < -limit else u)
        if not self.settings.delay_steps:
            self.data.ctrl[smap.drive] = self.u_prev
        if x >= self._x_stop or x <= -self._x_stop:
            self._stop(_end_stop(x, self._half))
        fall = self._fall
        if (th > fall or th < -fall) and abs(wrap(th)) > fall:
            self._stop(_fell(th, fall))

    def _stop(self, reason: str) -> None:
        self.reason = reason
        raise _Stop

    def physics_step(self, m=None, d=None) -> None:
        """Every physics step: disturbances, a sample every ``sub`` steps, the delay line."""
        step, settings = self.step_index, self.settings
        if step in self.pushes:
            applied, smap = self.data.qfrc_applied, self.smap
            for force, torque in self.pushes[step]:
                applied[smap.x_dof] += force
                applied[smap.theta_dof] += torque
        if step % settings.sub == 0:
            self.sample()
        delay = settings.delay_steps
        if delay:  # applied input = the held command of delay physics steps ago
            slot = step % delay
            self.data.ctrl[self.smap.drive] = self.ring[slot]
            if step % settings.sub == 0:
                self.u_app[step // settings.sub] = self.ring[slot]
            self.ring[slot] = self.u_prev
        self.step_index = step + 1

    @property
    def callback(self) -> Callable[[mujoco.MjModel, mujoco.MjData], None]:
        """What MuJoCo calls every physics step: a sample alone when that is all a step does."""
        s = self.settings
        return self.sample if s.sub == 1 and not s.delay_steps and not self.pushes else self.physics_step

    def snapshot(self, reason: str | None = None) -> Trace:
        """The samples taken so far as a Trace (every array the same length)."""
        self._pull()
        taken, s, n = self.k_next, self.settings, self.smap.size
        u_cmd = self.log[:taken, n + 2]
        applied = self.u_app[:taken] if s.delay_steps else np.minimum(np.maximum(u_cmd, -s.limit), s.limit)  # np.clip: 4×
        return assemble(self.plant, self.times, self.log[:, :n], self.log[:, n:n + 2], self.estimate, self.ref,
                        u_cmd, applied, taken, reason, s.control_period, s.timestep, s.limit, s.disturbances,
                        self.controller.mode_switches())

    def execute(self, sink: Sink | None = None, between=None) -> Trace:
        """Step MuJoCo through the run with the callback installed; the trace, also sent to ``sink``.

        ``between(model, data)``: see :func:`run`.

        Ctrl-C raises KeyboardInterrupt inside the Python callback, or between
        ``mj_step`` chunks (at most 0.5 s of simulated time each on the
        compiled path): the samples taken so far go to the sink, ending with
        an "interrupted" event, and :class:`RunInterrupted` carries them to
        the caller. Any other exception is recorded as an event and propagates.
        """
        if isinstance(sink, (str, os.PathLike)):
            raise InvpendError(f"recorder: got the path {str(sink)!r}; give a recorder, e.g. `with "
                               f"invpend.record.Recorder({str(sink)!r}) as rec:` then recorder=rec")
        started = time.perf_counter()
        try:
            self._engine = self._compiled_run()  # None: the Python path
            if self._engine is None:
                self._ref = self.ref.tolist()
                if self.estimator is not None:  # a linear estimator + state feedback: one fused product a sample
                    self.fused = self.estimator.fuse(self.controller)
            with control_callback(self.callback if self._engine is None else self._engine.callback), profiler.off():
                self._step_through(sink, between)
        except _Stop:
            pass
        except KeyboardInterrupt:
            self.reason = INTERRUPTED
        except BaseException as exc:
            if sink is not None:
                partial = self.snapshot()
                sink.send(partial)
                sink.event(float(partial.t[-1]) if len(partial) else 0.0, "error",
                           f"run aborted: {type(exc).__name__}: {exc}")
            raise
        finally:
            if self._engine is not None:
                self._engine.detach()
        trace = self._finish(sink)
        _log.info("%.4g s simulated in %.3g s of wall time, %s loop%s", trace.t[-1] if len(trace) else 0.0,
                  time.perf_counter() - started, self.path, f" ({self.path_note})" if self.path_note else "")
        return trace

    def _step_through(self, sink: Sink | None, between) -> None:
        """Every physics step and the final sample, in ``mj_step`` chunks; the sink fed and ``between``
        called between them."""
        s = self.settings
        poll = s.physics_steps if self._engine is None else max(1, round(POLL_SECONDS / s.timestep))
        if between is not None:
            poll = min(poll, max(1, round(BETWEEN_SECONDS / s.timestep)))
        send = s.physics_steps if sink is None else max(1, round(sink.chunk_seconds / s.timestep))
        for todo, feed in _chunks(s.physics_steps, send, poll):
            mujoco.mj_step(self.model, self.data, todo)
            self._pull(raise_stop=True)
            if feed and sink is not None:
                sink.send(self.snapshot(), final=False)
            if between is not None and (reason := self._call_between(between)) and self.reason is None:
                self.reason = reason
                raise _Stop
        mujoco.mj_forward(self.model, self.data)  # runs the callback once more: the final sample
        self._pull(raise_stop=True)

    def _call_between(self, between) -> str | None:
        """``between(model, data)`` with the control callback out of the way: a viewer's sync runs
        ``mj_forward``, which must not take a sample, and may write ``ctrl``, which the held input keeps."""
        callback, ctrl = mujoco.get_mjcb_control(), self.data.ctrl.copy()
        mujoco.set_mjcb_control(None)
        try:
            return between(self.model, self.data)
        finally:
            mujoco.set_mjcb_control(callback)
            self.data.ctrl[:] = ctrl

    def _compiled_run(self):
        """The compiled run of this loop (attached to its mjData), or None with ``path_note`` saying why."""
        if self.compiled is False or os.environ.get(PYTHON_LOOP, "") not in ("", "0"):
            self.path_note = "the Python loop was asked for" + (f" ({PYTHON_LOOP}=1)" if self.compiled else "")
            return None
        from invpend import compiled

        try:
            compiled.programs(self.controller, self.estimator)  # a piece without a program: the real reason, first
            if self.compiled is None and "numba" not in sys.modules and self.settings.physics_steps < COMPILE_PAYS_STEPS:
                self.path_note = "a short run in a process without numba loaded: the Python loop is quicker"
                return None
            engine = compiled.prepare(self)
        except compiled.Unavailable as why:
            self.path_note = str(why)
            if why.surprising:
                warnings.warn(f"the compiled loop is not available ({why}); running the Python loop",
                              RuntimeWarning, stacklevel=3)
            return None
        self.estimate = engine.estimate
        engine.attach()
        self.path, self.path_note = "compiled", ""
        return engine

    def _pull(self, raise_stop: bool = False) -> None:
        """Counters and stop from the compiled run, if one is running (with ``raise_stop``: _Stop on a stop)."""
        if self._engine is None:
            return
        self.k_next, self.step_index, self.u_prev, code, k = self._engine.pull()
        nan_state = code == 1  # the codes of invpend.compiled: STOP_NAN_STATE, _NAN_COMMAND, _END, _FALL
        if nan_state:  # as on the Python path: the sample of a state that is not finite is not in the trace
            self.k_next = k
        if code and self.reason is None:
            if nan_state:
                self.reason = NAN_STATE
                if k == 0:
                    self.estimate = None  # as on the Python path: no estimate was ever made
            else:
                x, th, u = self.log[k, 0], self.log[k, 1], self.log[k, self.smap.size + 2]
                self.reason = (_nan_command(u), _end_stop(x, self._half), _fell(th, self._fall))[code - 2]
        if code and raise_stop:
            raise _Stop

    def _finish(self, sink: Sink | None) -> Trace:
        trace = self.snapshot(self.reason)
        if sink is not None:
            try:
                sink.send(trace)
            except KeyboardInterrupt:  # during the final flush: it completed; the interruption is recorded after it
                if self.reason != INTERRUPTED:
                    trace = self.snapshot(INTERRUPTED)
                    sink.send(trace)
        if trace.stop_reason == INTERRUPTED:
            raise RunInterrupted(trace)
        return trace


def run(
    plant: Plant,
    controller: Controller,
    *,
    x0: Sequence[float],
    duration: float,
    estimator: Estimator | None = None,
    sensors: Sensors = Sensors(),
    reference: Callable[[float], float] | None = None,
    control_period: float = 1e-3,
    timestep: float | None = None,
    input_limit: float | None = None,
    delay: float = 0.0,
    disturbances: Sequence[Disturbance] = (),
    stop: StopRules = StopRules(),
    seed: int = 0,
    recorder: Sink | None = None,
    compiled: bool | None = None,
    between: Callable[[mujoco.MjModel, mujoco.MjData], str | None] | None = None,
) -> Trace:
    """Run a controller (and estimator) against the plant in MuJoCo.

    Args:
        plant: the rig.
        controller: a :class:`~invpend.interfaces.Controller`, ``step(t, x̂, r) -> u``
            (see :mod:`invpend.controllers`); reset first.
        x0: initial true state [m, rad, m/s, rad/s(, A)].
        duration: simulated time [s], a whole number of control periods.
        estimator: an :class:`~invpend.interfaces.Estimator`, ``step(y, u_prev) -> x̂``,
            fed by the sensors only; None gives the controller the true state ("full state"). Reset first too.
        sensors: how x and θ are measured.
        reference: cart position reference r(t) [m]; None is 0.
        control_period: Ts [s], default 1 ms (1 kHz).
        timestep: physics step [s], a divisor of Ts; default Ts.
        input_limit: clamp on |u| [V]; default the plant's limit, never above it.
        delay: pure delay of the applied input [s], whole physics steps.
        disturbances: pushes and taps.
        stop: early-stop rules.
        seed: seeds the sensor noise (``numpy.random.default_rng(seed)``).
        recorder: a :class:`~invpend.interfaces.Sink` (a :class:`~invpend.record.Recorder`, begun here with the
            run's settings and design if not yet) fed every ``chunk_seconds`` of simulated time and at the end, also
            on an early stop or an error (an event before it propagates). None costs nothing.
        compiled: True runs the per-step work in the compiled callback when every piece has a ``program()``
            (:mod:`invpend.compiled`): the same trace, faster. None (the default) does so when it pays (numba
            loaded already, or at least :data:`COMPILE_PAYS_STEPS` physics steps). False, or
            ``INVPEND_PYTHON_LOOP=1``, forces the Python path, to debug a controller (breakpoints in ``step``).
        between: ``between(model, data)`` every :data:`BETWEEN_SECONDS` between ``mj_step`` calls (:func:`paced`:
            the wall clock's speed); a string it returns stops the run with that reason. The trace is the same.

    Raises:
        InvpendError: an argument not usable (out of range, not finite, a recipe undesigned, another period).
        RunInterrupted: Ctrl-C (a KeyboardInterrupt) during the run; it carries the partial trace and the time reached.
    """
    settings = LoopSettings.checked(plant, duration=duration, control_period=control_period, timestep=timestep,
                                    input_limit=input_limit, delay=delay, disturbances=disturbances, stop=stop)
    with borrowed_data(plant, settings.timestep) as data:
        loop = ClosedLoop(plant, controller, estimator, sensors, reference, settings, x0=x0, seed=seed,
                          compiled=compiled, data=data)
        _begin_recording(recorder, loop, seed)
        return loop.execute(recorder, between)


def _begin_recording(recorder: Sink | None, loop: ClosedLoop, seed: int) -> None:
    """Begin a Recorder given to :func:`run` directly (a scenario begins its own), with what ran in its summary: the
    loop's settings and the design."""
    record = sys.modules.get("invpend.record")  # loaded if a Recorder was made: no Rerun import for other sinks
    if recorder is None or record is None or not isinstance(recorder, record.Recorder) or recorder.created:
        return
    from invpend.reports import run_markdown

    s, plant, estimator = loop.settings, loop.plant, loop.estimator
    design = loop.controller.describe() + ([] if estimator is None else estimator.describe())
    about = run_markdown(plant.name, plant, duration=(s.samples - 1) * s.control_period, control_period=s.control_period,
                         timestep=s.timestep, limit=s.limit, seed=seed, design=design, delay=s.delay_steps * s.timestep)
    recorder.begin(plant, title=plant.name, input_limit=s.limit, estimated=estimator is not None, about=about)
