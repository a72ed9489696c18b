"""What the closed loop talks to, declared: controllers, estimators, linear pieces, and the run's sink.

The loop (:mod:`invpend.sim`) calls only the methods below; a runtime piece
says what it is by subclassing one of these protocols (whose defaults cover
what it does not do), so a reader — or a type checker — can follow plant →
controller → loop without the loop probing attributes.

=====================  ==============================================================
``Controller``         ``step(t, x̂, r) -> u`` once per control period; ``reset()``
                       before a run; ``describe()`` its design in lines;
                       ``mode_switches()`` the ``(t, from, to)`` changes it made;
                       ``affine()`` its ``u = c + k0·r − K·x̂`` when it is linear
                       state feedback, else None; ``sample_period()`` the period
                       it was designed for, or None
``Estimator``          ``step(y, u_prev) -> x̂`` from the measurement ``y = [x, θ]``
                       [m, rad] and the previous input; ``reset()``; ``describe()``;
                       ``fuse(controller)``: one step for itself followed by a
                       linear state feedback, or None; ``sample_period()``
``LinearPiece``        a piece whose per-sample work is linear algebra (state
                       feedback, integral tracking with anti-windup, the fused
                       observer + feedback, the filtered derivative): ``program()``
                       gives its matrices, for the compiled loop; None when it has none
``Sink``               where a running loop sends its samples: ``chunk_seconds``
                       [s of simulated time], ``send(trace, final=...)``,
                       ``event(t, kind, text)`` — the recorder (:mod:`invpend.record`)
=====================  ==============================================================

Units: t [s], x̂ the state estimate ``[x, θ, ẋ, θ̇(, i)]`` [m, rad, m/s,
rad/s, A], r the cart position reference [m], u the command [V, or the force
drive's unit] before the loop's clamp.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:  # for annotations only: the trace module imports nothing of these
    from invpend.trace import Trace

__all__ = ["Affine", "Controller", "Estimator", "FusedStep", "LinearPiece", "Sink"]

Affine = tuple[float, float, np.ndarray]
"""``(c, k0, K)`` of a linear state feedback ``u = c + k0·r − K·x̂`` [V, V/m, V per state unit]."""

FusedStep = Callable[[Sequence[float], float, float], tuple[np.ndarray, float]]
"""``step(y, u_prev, r) -> (x̂, u)``: an estimator and a linear feedback in one product per sample."""


class LinearPiece(Protocol):
    """A runtime piece that can hand its per-sample arithmetic to the compiled loop as matrices."""

    def program(self) -> Any | None:
        """Its per-sample arithmetic for the compiled loop, or None (the default) when it has none.

        Returns a frozen :class:`invpend.compiled.LinearProgram`: a ``kind``
        (``"constant"``, ``"feedback"`` or ``"integral"`` for a controller,
        ``"derivative"`` or ``"observer"`` for an estimator) and the small
        read-only arrays and numbers that kind's arithmetic uses (gains,
        operating point, period, anti-windup limit, observer matrices, first
        prediction; see that class), in the units of the piece. It holds no
        state: the compiled loop starts integrators, filters and estimates
        afresh, as ``reset()`` does. A piece returning None (the default:
        swing-up, the nonlinear observer, mode switching, user-written
        controllers) runs on the Python path, as does every piece of a loop
        that has one such piece. The same piece must compute the same thing
        on both paths: ``step`` and the program are two spellings of it.
        """
        return None


class Controller(LinearPiece, Protocol):
    """Computes the command once per control period; knows nothing of MuJoCo."""

    def reset(self) -> None:
        """Forget everything from an earlier run (integrators, modes)."""

    def step(self, t: float, x: Sequence[float], r: float) -> float:
        """The command u [V] at sample time t [s] for the estimate x and the reference r [m]."""
        ...

    def describe(self) -> list[str]:
        """Lines describing the design (gains, poles), for reports and recordings."""
        return []

    def mode_switches(self) -> list[tuple[float, str, str]]:
        """``(t, from, to)`` for every change of mode in the last run, in order."""
        return []

    def affine(self) -> Affine | None:
        """``(c, k0, K)`` when the controller is a linear state feedback, else None."""
        return None

    def sample_period(self) -> float | None:
        """The control period it was designed for [s] when its arithmetic depends on one (a digital gain, an
        integrator), else None (the default): a run at another period is refused."""
        return None


class Estimator(LinearPiece, Protocol):
    """Estimates the state from the sensors only, once per control period."""

    def reset(self) -> None:
        """Forget the estimate: the next step starts afresh."""

    def step(self, y: Sequence[float], u_prev: float) -> np.ndarray:
        """The estimate from ``y = [x, θ]`` [m, rad] and the input applied over the last period [V]."""
        ...

    def describe(self) -> list[str]:
        """Lines describing the design (poles, filter), for reports and recordings."""
        return []

    def fuse(self, controller: Controller) -> FusedStep | None:
        """One step for this estimator followed by ``controller``, or None when they cannot be fused."""
        return None

    def sample_period(self) -> float | None:
        """The sample period it was designed for [s] (an observer's, a filter's discretisation), or None."""
        return None


class Sink(Protocol):
    """Receives a running loop's samples (the recorder)."""

    chunk_seconds: float
    """Simulated time between sends while the loop runs [s]."""

    def send(self, trace: Trace, *, final: bool = True) -> None:
        """The samples of ``trace`` not sent yet; ``final`` on the last send (events go then)."""
        ...

    def event(self, t: float, kind: str, text: str) -> None:
        """One event at simulated time t [s] (kind: stop, error, mode, interrupted, ...)."""
        ...
