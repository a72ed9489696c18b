"""A closed-loop run as data: the :class:`Trace`, one row per control sample, and its events.

The stepping engine (:mod:`invpend.sim`) fills one; metrics, recordings,
plots and fits read it. Nothing here steps MuJoCo.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from invpend.params import Plant

__all__ = ["INTERRUPTED", "SATURATION_MERGE", "Trace", "assemble", "spans"]

SATURATION_MERGE = 0.02
"""Saturation spans closer than this [s] are reported as one event."""

INTERRUPTED = "the run was stopped by Ctrl-C"
"""The stop reason of an interrupted run (its event's kind is "interrupted")."""


@dataclass(eq=False)  # arrays: == would raise "truth value ambiguous"; compare a field with numpy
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

    def plot(self, **options):
        """The run as a scope picture, a matplotlib Figure (:func:`invpend.scope.scope_figure`, same options)."""
        from invpend.scope import scope_figure

        return scope_figure(self, **options)

    def to_csv(self, path):
        """Write the trace as CSV with a header of names and units (:func:`invpend.scope.write_csv`); the path."""
        from invpend.scope import write_csv

        return write_csv(self, path)


def spans(flags: np.ndarray, merge: int) -> list[tuple[int, int]]:
    """[start, stop) index spans where ``flags`` is set, gaps shorter than ``merge`` samples bridged."""
    if not flags.any():  # the usual case, in a pass instead of four
        return []
    padded = np.concatenate([[0], flags.astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(padded))
    out: list[list[int]] = []
    for a, b in zip(edges[::2], edges[1::2]):
        if out and a - out[-1][1] < merge:
            out[-1][1] = b
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _current(plant: Plant, state: np.ndarray, u_app: np.ndarray) -> np.ndarray:
    """Motor current [A]: the fifth state with inductance, else algebraic from the applied voltage."""
    if plant.motor is None:
        return np.full(len(state), np.nan)
    if plant.has_current_state:
        return state[:, 4].copy()
    mot = plant.motor
    return (u_app - mot.back_emf_constant * mot.transmission * state[:, 2]) / mot.resistance


def assemble(plant: Plant, times, state, measured, estimate, ref, u_cmd, u_app, count: int, reason: str | None,
             control_period: float, timestep: float, limit: float, disturbances: Sequence,
             switches: Sequence[tuple[float, str, str]]) -> Trace:
    """The first ``count`` rows of the loop's buffers as a Trace, with the current and the events.

    Events: saturation spans (merged within :data:`SATURATION_MERGE`), the
    disturbances that started, the controller's mode ``switches`` and the
    stop (or interruption), in time order.
    """
    cut = slice(0, count)
    state, u_app, u_cmd = state[cut], u_app[cut], u_cmd[cut]
    saturated = np.abs(u_cmd) > limit
    unit = f" {plant.input_unit}".rstrip()
    events = []
    for a, b in spans(saturated, merge=round(SATURATION_MERGE / control_period)):
        held, span = np.count_nonzero(saturated[a:b]) * control_period, (b - a) * control_period
        events.append((float(times[a]), "saturation", f"input held at its ±{limit:g}{unit} limit for {held:.3f} s"
                       + ("" if held == span else f" of the next {span:.3f} s (gaps under "
                                                  f"{SATURATION_MERGE * 1e3:g} ms between them bridged)")))
    end = times[count - 1] if count else 0.0
    for dist in disturbances:
        if dist.time <= end:  # for as long as it acted
            acted = dist.steps(timestep) * timestep
            parts = [f"push {dist.force:+g} N on the cart"] * bool(dist.force) + \
                [f"tap {dist.torque:+g} N·m on the pendulum"] * bool(dist.torque)
            events.append((dist.time, "disturbance", f"{', '.join(parts) or 'a push of 0 N'} for {acted:g} s"))
    events += [(t, "mode", f"{old} -> {new}") for t, old, new in switches]
    if reason:
        events.append((float(end), "interrupted" if reason == INTERRUPTED else "stop", reason))
    events.sort(key=lambda e: e[0])
    est = np.empty((count, 0)) if estimate is None else estimate[cut]
    return Trace(
        plant=plant, t=times[cut], state=state, measured=measured[cut], estimate=est, reference=ref[cut],
        u_commanded=u_cmd, u_applied=u_app, current=_current(plant, state, u_app), saturated=saturated,
        control_period=control_period, timestep=timestep, input_limit=limit, stop_reason=reason, events=events,
    )
