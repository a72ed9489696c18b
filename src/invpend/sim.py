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
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from invpend.errors import Interrupted, InvpendError
from invpend.mjcf import build_model
from invpend.model import wrap
from invpend.params import Plant
from invpend.sensors import Sensors
from invpend.state import StateMap

__all__ = ["Disturbance", "RunInterrupted", "StopRules", "Trace", "check_length", "control_callback", "rollout", "run",
           "steps_in"]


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
        raise RuntimeError("a MuJoCo control callback is already installed")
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


@dataclass
class Trace:
    """A closed-loop run, one row per control sample (t = k·Ts).

    Attributes:
        plant: the rig simulated.
        t: sample times (N,) [s].
        state: true state (N, n) [m, rad, m/s, rad/s(, A)].
        measured: sensor readings (N, 2) [m, rad].
        estimate: the controller's state estimate (N, n_est).
        reference: cart position reference (N,) [m].
        u_commanded: controller output before the clamp (N,) [V].
        u_applied: input acting on the plant at the sample (N,) [V].
        current: motor current (N,) [A]; NaN for a force drive.
        saturated: True where |u_commanded| exceeded the limit (N,).
        control_period, timestep: Ts and the physics step [s].
        input_limit: the clamp [V].
        stop_reason: why the run ended early, or None if it ran to the end.
        events: ``(t, kind, text)`` in time order.
    """

    plant: Plant
    t: np.ndarray
    state: np.ndarray
    measured: np.ndarray
    estimate: np.ndarray
    reference: np.ndarray
    u_commanded: np.ndarray
    u_applied: np.ndarray
    current: np.ndarray
    saturated: np.ndarray
    control_period: float
    timestep: float
    input_limit: float
    stop_reason: str | None = None
    events: list[tuple[float, str, str]] = field(default_factory=list)

    @property
    def completed(self) -> bool:
        """True when the run reached its full duration."""
        return self.stop_reason is None

    def __len__(self) -> int:
        return len(self.t)


@functools.lru_cache(maxsize=16)
def _compiled(plant: Plant, timestep: float) -> mujoco.MjModel:
    """The plant's model, compiled once per (plant, timestep): runs only read it."""
    return build_model(plant, timestep=timestep)


class _Stop(Exception):
    """Raised inside the callback to end a run early."""


INTERRUPTED = "the run was stopped by Ctrl-C"
"""The stop reason of an interrupted run (its event's kind is "interrupted")."""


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


def run(
    plant: Plant,
    controller,
    *,
    x0: Sequence[float],
    duration: float,
    estimator=None,
    sensors: Sensors = Sensors(),
    reference: Callable[[float], float] | None = None,
    control_period: float = 1e-3,
    timestep: float | None = None,
    input_limit: float | None = None,
    delay: float = 0.0,
    disturbances: Sequence[Disturbance] = (),
    stop: StopRules = StopRules(),
    seed: int = 0,
    recorder=None,
) -> Trace:
    """Run a controller (and estimator) against the plant in MuJoCo.

    Args:
        plant: the rig.
        controller: ``step(t, x̂, r) -> u`` (see :mod:`invpend.controllers`);
            its ``reset()``, if any, is called first.
        x0: initial true state [m, rad, m/s, rad/s(, A)].
        duration: simulated time [s], a whole number of control periods.
        estimator: ``step(y, u_prev) -> x̂`` fed by the sensors only; None
            gives the controller the true state ("full state"). Reset first too.
        sensors: how x and θ are measured.
        reference: cart position reference r(t) [m]; None is 0.
        control_period: Ts [s], default 1 ms (1 kHz).
        timestep: physics step [s], a divisor of Ts; default Ts.
        input_limit: clamp on |u| [V]; default the plant's limit, never above it.
        delay: pure delay of the applied input [s], whole physics steps.
        disturbances: pushes and taps.
        stop: early-stop rules.
        seed: seeds the sensor noise (``numpy.random.default_rng(seed)``).
        recorder: an :class:`invpend.record.Recorder` (begun) fed with the
            samples every ``recorder.chunk_seconds`` of simulated time and at
            the end; also when the run stops early or the controller raises,
            in which case the error is recorded as an event before it
            propagates. None records nothing and costs nothing.

    Raises:
        InvpendError: an argument that is not usable (non-finite or out of range).
        RunInterrupted: Ctrl-C (a KeyboardInterrupt) during the run; it carries
            the partial trace and the simulated time reached.
    """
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
    if delay < 0 or not math.isclose(delay_steps * h, delay, abs_tol=1e-12):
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
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvpendError(f"seed must be a whole number >= 0, got {seed!r}")

    model = _compiled(plant, h)
    data = mujoco.MjData(model)
    smap = StateMap.of(model)
    n = smap.size
    x0 = np.asarray(x0, float)
    if x0.ndim != 1 or not 4 <= len(x0) <= n or not np.all(np.isfinite(x0)):
        count, units = ("4 or 5", ", A") if n > 4 else ("4", "")
        raise InvpendError(f"x0 must be {count} finite numbers [m, rad, m/s, rad/s{units}], got {x0.tolist()}")
    smap.write(data, x0)
    readout = sensors.start(np.random.default_rng(seed), samples)
    for part in (controller, estimator):
        if part is not None and hasattr(part, "reset"):
            part.reset()  # a fresh start: integrators, filters and estimates from the beginning
    times = np.arange(samples) * control_period
    ref = np.zeros(samples) if reference is None else np.array([reference(t) for t in times], float)

    estimate = None  # allocated at the first sample, from the estimate's length
    u_app = np.full(samples, np.nan)  # filled here only with a delay; else clip(u_cmd)

    xq, tq, xd, td = smap.x_qpos, smap.theta_qpos, smap.x_dof, smap.theta_dof
    act = smap.current_act
    drive = smap.drive
    half = plant.cart.travel / 2
    x_stop = math.inf if stop.end_stop_margin is None else half - stop.end_stop_margin
    fall = math.inf if stop.fall_angle is None else stop.fall_angle
    qpos, qvel, ctrl, act_arr = data.qpos, data.qvel, data.ctrl, data.act
    # One row per sample: [true state (n) | measured x, θ | u commanded].
    log = np.full((samples, n + 3), np.nan)
    ref_list = ref.tolist()
    y = [0.0, 0.0]
    ideal = readout.ideal
    s = np.empty(n)  # the true state, handed to a full-state controller
    # A linear estimator followed by linear state feedback: one fused product per sample.
    fused = None
    if hasattr(estimator, "fuse") and getattr(controller, "affine", None) is not None:
        fused = estimator.fuse(controller.affine)
    u_prev = 0.0
    reason = None
    k_next = 0  # index of the next sample
    no_delay = not delay_steps

    def sample(m, d) -> None:
        """One sample: read, estimate, control, log, and hold the clamped input.

        Also the control callback itself when a sample falls on every
        physics step and there is no delay or disturbance.
        """
        nonlocal u_prev, estimate, reason, k_next
        k = k_next
        k_next = k + 1
        q, v = qpos.tolist(), qvel.tolist()
        x, th, xdot, thdot = q[xq], q[tq], v[xd], v[td]
        total = x + th + xdot + thdot
        if total != total:
            reason = "diverged: the state is not finite"
            raise _Stop
        if ideal:
            y[0], y[1] = x, th
        else:
            readout.measure(k, x, th, y)
        if fused is not None:
            xh, u = fused(y, u_prev, ref_list[k])
        else:
            if estimator is None:
                s[0], s[1], s[2], s[3] = x, th, xdot, thdot
                if act is not None:
                    s[4] = act_arr[act]
                xh = s
            else:
                xh = estimator.step(y, u_prev)
            u = controller.step(k * control_period, xh, ref_list[k])
        if estimate is None:
            estimate = np.full((samples, len(xh)), np.nan)
        estimate[k] = xh
        if act is None:
            log[k] = (x, th, xdot, thdot, y[0], y[1], u)
        else:
            log[k] = (x, th, xdot, thdot, act_arr[act], y[0], y[1], u)
        if u != u:
            reason = f"diverged: the controller returned a non-finite command ({u})"
            raise _Stop
        u_prev = limit if u > limit else (-limit if u < -limit else u)
        if no_delay:
            ctrl[drive] = u_prev
        if x >= x_stop or x <= -x_stop:
            reason = f"hit the end stop at x = {x:+.3f} m (track ±{half:.3f} m)"
            raise _Stop
        if (th > fall or th < -fall) and abs(wrap(th)) > fall:
            reason = f"pendulum fell: |θ| = {abs(wrap(th)):.2f} rad > {fall:.2f} rad"
            raise _Stop

    pushes: dict[int, list[tuple[float, float]]] = {}
    for dist in disturbances:
        start = round(dist.time / h)
        pushes.setdefault(start, []).append((dist.force, dist.torque))
        pushes.setdefault(start + max(1, round(dist.duration / h)), []).append((-dist.force, -dist.torque))
    applied = data.qfrc_applied
    ring = [0.0] * delay_steps  # commands of the last delay_steps physics steps
    step = 0

    def callback(m, d):
        """Every physics step: disturbances, a sample every `sub` steps, the delay line."""
        nonlocal step
        if step in pushes:
            for f, tau in pushes[step]:
                applied[xd] += f
                applied[td] += tau
        if step % sub == 0:
            sample(m, d)
        if delay_steps:  # applied input = the held command of delay_steps physics steps ago
            slot = step % delay_steps
            ctrl[drive] = ring[slot]
            if step % sub == 0:
                u_app[step // sub] = ring[slot]
            ring[slot] = u_prev
        step += 1

    simple = sub == 1 and not delay_steps and not pushes
    total_steps = (samples - 1) * sub
    chunk = total_steps if recorder is None else max(1, round(recorder.chunk_seconds / h))

    def trace_so_far(reason=None) -> Trace:
        taken = k_next
        if taken and np.isnan(log[taken - 1, 0]):  # the last sample never reached the log
            taken -= 1
        u_cmd = log[:, n + 2]
        applied = u_app if delay_steps else np.clip(u_cmd, -limit, limit)
        return _assemble(plant, times, log[:, :n], log[:, n:n + 2], estimate, ref, u_cmd, applied, taken,
                         reason, control_period, h, limit, disturbances, controller)

    # Ctrl-C raises KeyboardInterrupt inside the callback (or between chunks): the samples
    # taken so far are sent to the recorder, ending with an "interrupted" event, and
    # RunInterrupted carries them to the caller. The recorder's own calls hold SIGINT
    # until they are done, so what it has been sent stays consistent.
    with control_callback(sample if simple else callback):
        try:
            done = 0
            while done < total_steps:
                todo = min(chunk, total_steps - done)
                mujoco.mj_step(model, data, todo)
                done += todo
                if recorder is not None and done < total_steps:
                    recorder.send(trace_so_far(), final=False)
            mujoco.mj_forward(model, data)  # runs the callback once more: the final sample
        except _Stop:
            pass
        except KeyboardInterrupt:
            reason = INTERRUPTED
        except BaseException as exc:
            if recorder is not None:
                partial = trace_so_far()
                recorder.send(partial)
                end = partial.t[-1] if len(partial) else 0.0
                recorder.event(float(end), "error", f"run aborted: {type(exc).__name__}: {exc}")
            raise
    trace = trace_so_far(reason)
    if recorder is not None:
        try:
            recorder.send(trace)
        except KeyboardInterrupt:  # during the final flush: it completed, the interruption is recorded after it
            if reason != INTERRUPTED:
                trace = trace_so_far(INTERRUPTED)
                recorder.send(trace)
    if trace.stop_reason == INTERRUPTED:
        raise RunInterrupted(trace)
    return trace


SATURATION_MERGE = 0.02
"""Saturation spans closer than this [s] are reported as one event."""


def _spans(flags: np.ndarray, merge: int) -> list[tuple[int, int]]:
    """[start, stop) index spans where ``flags`` is set, gaps shorter than ``merge`` samples bridged."""
    padded = np.concatenate([[0], flags.astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(padded))
    spans: list[list[int]] = []
    for a, b in zip(edges[::2], edges[1::2]):
        if spans and a - spans[-1][1] < merge:
            spans[-1][1] = b
        else:
            spans.append([a, b])
    return [(a, b) for a, b in spans]


def _assemble(plant, times, state, measured, estimate, ref, u_cmd, u_app, count, reason,
              control_period, h, limit, disturbances, controller) -> Trace:
    """Cut the arrays to the samples taken, add the current and the events."""
    cut = slice(0, count)
    state, u_app = state[cut], u_app[cut]
    if plant.motor is None:
        current = np.full(count, np.nan)
    elif plant.has_current_state:
        current = state[:, 4].copy()
    else:
        mot = plant.motor
        current = (u_app - mot.back_emf_constant * mot.transmission * state[:, 2]) / mot.resistance
    u_cmd = u_cmd[cut]
    saturated = np.abs(u_cmd) > limit
    events = [(float(times[a]), "saturation", f"input held at its ±{limit:g} limit for {(b - a) * control_period:.3f} s")
              for a, b in _spans(saturated, merge=round(SATURATION_MERGE / control_period))]
    end = times[count - 1] if count else 0.0
    for dist in disturbances:
        if dist.time <= end:
            events.append((dist.time, "disturbance",
                           f"push {dist.force:+g} N on the cart, {dist.torque:+g} N·m on the pendulum for {dist.duration:g} s"))
    for t, old, new in getattr(controller, "switches", ()):
        events.append((t, "mode", f"{old} -> {new}"))
    if reason:
        events.append((float(end), "interrupted" if reason == INTERRUPTED else "stop", reason))
    events.sort(key=lambda e: e[0])
    est = np.empty((count, 0)) if estimate is None else estimate[cut]
    return Trace(
        plant=plant, t=times[cut], state=state, measured=measured[cut], estimate=est, reference=ref[cut],
        u_commanded=u_cmd, u_applied=u_app, current=current, saturated=saturated,
        control_period=control_period, timestep=h, input_limit=limit, stop_reason=reason, events=events,
    )
