"""Controllers: plain objects with ``step(t, x, r) -> u`` called once per control period.

They know nothing of MuJoCo. ``t`` is the sample time [s], ``x`` the state
estimate ``[x, θ, ẋ, θ̇(, i)]``, ``r`` the cart position reference [m];
the return value is the commanded input [V] before the loop's clamp.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping

import numpy as np

from invpend.compiled import LinearProgram
from invpend.errors import InvpendError
from invpend.inorder import dot
from invpend.gains import IntegralFeedback, StateFeedback, poles_text
from invpend.interfaces import Affine, Controller

__all__ = ["IntegralTracking", "OpenLoop", "Playback", "StateFeedbackControl", "Switching", "describe_gain"]


def describe_gain(gain: StateFeedback | IntegralFeedback) -> list[str]:
    """A design's gains, sign convention and closed-loop poles, as report lines."""
    lines = ["K = [" + ", ".join(f"{k:.5g}" for k in np.ravel(gain.K)) + "]  (" + gain.convention + ")"]
    if isinstance(gain, IntegralFeedback):
        lines.append(f"ki = {np.ravel(gain.ki)[0]:.5g}")
    lines.append(f"closed-loop poles (s-plane): {poles_text(gain.poles, gain.dt)}")
    return lines + ([gain.note] if gain.note else [])


def _offsets(gain, n: int) -> np.ndarray:
    return np.zeros(n) if gain.x0 is None else np.asarray(gain.x0, float)[:n]


class OpenLoop(Controller):
    """No feedback: the input is held at ``u`` [V] whatever the state."""

    def __init__(self, u: float):
        self.u = float(u)

    def reset(self) -> None:
        """No internal state."""

    def program(self) -> LinearProgram:
        """``kind="constant"``: ``u = c`` [V]."""
        return LinearProgram("constant", c=self.u)

    def step(self, t: float, x, r: float) -> float:
        return self.u


class Playback(Controller):
    """No feedback: plays back a recorded input, ``values[k]`` at sample k [V]."""

    def __init__(self, values, period: float):
        self.values = [float(v) for v in values]
        self.period = period

    def reset(self) -> None:
        """No internal state."""

    def step(self, t: float, x, r: float) -> float:
        k = min(round(t / self.period), len(self.values) - 1)
        return self.values[k]


class StateFeedbackControl(Controller):
    """``u = u0 − K·(x − x0 − [r, 0, …])``: regulation, or tracking a cart reference r.

    Entries of x beyond the gain's length (e.g. a motor current the design
    neglected) are ignored.

    Args:
        gain: a :class:`~invpend.design.StateFeedback` (continuous or digital).
    """

    def __init__(self, gain: StateFeedback):
        self.gain = gain
        K = np.asarray(gain.K, float).ravel()
        self._n = K.size
        # u = (u0 + K·x0) + K[0]·r − K·x, folded once.
        self._c = float(gain.u0) + float(K @ _offsets(gain, K.size))
        self._k0 = float(K[0])
        self._K = K
        self.reset()

    def affine(self) -> Affine:
        """``(c, k0, K)`` with ``u = c + k0·r − K·x``: lets a linear estimator fuse the gain in."""
        return self._c, self._k0, self._K

    def describe(self) -> list[str]:
        return describe_gain(self.gain)

    def sample_period(self) -> float | None:
        return self.gain.dt  # None for a continuous gain: it runs at any period

    def program(self) -> LinearProgram:
        """``kind="feedback"``: ``u = c + k0·r − K·x`` (see :meth:`affine`)."""
        return LinearProgram("feedback", c=self._c, k0=self._k0, K=self._K)

    def reset(self) -> None:
        """No internal state; rebuilds the step function."""
        self.step = self._stepper()

    def _stepper(self):
        c, k0, K = self._c, self._k0, [self._K.tolist()]  # closure: see LinearObserver._stepper
        product = [dot(self._n)]

        def step(t: float, x, r: float) -> float:
            """The command [V] for estimate x and reference r at time t."""
            if len(x) != len(K[0]):  # a longer state than the design's: zero gain on the extras
                if len(x) < self._n:
                    raise InvpendError(f"state feedback: got an estimate of {len(x)} entries for a gain of "
                                       f"{self._n}")
                K[0] = self._K.tolist() + [0.0] * (len(x) - self._n)
                product[0] = dot(len(x))
            return c + k0 * r - product[0](K[0], x)

        return step


class IntegralTracking(Controller):
    """``u = u0 − K·(x − x0) + ki·ξ``, ``ξ[k+1] = ξ[k] + dt·(r − x)`` with anti-windup.

    Anti-windup by conditional integration: while the unclamped command is
    beyond ``limit`` and the error would drive it further out, ξ is held.

    Args:
        gain: an :class:`~invpend.design.IntegralFeedback` tracking the cart position.
        dt: sample period [s].
        limit: the loop's input limit [V]; None disables anti-windup.
    """

    def __init__(self, gain: IntegralFeedback, dt: float, limit: float | None):
        if gain.C.shape[0] != 1:
            raise InvpendError("IntegralTracking integrates one output (the cart position)")
        self.gain = gain
        self._K = np.asarray(gain.K, float).ravel()
        self._ki = float(np.ravel(gain.ki)[0])
        self._c = np.asarray(gain.C, float).ravel()
        self._x0 = _offsets(gain, self._K.size)
        self._Kl, self._cl, self._x0l = self._K.tolist(), self._c.tolist(), self._x0.tolist()  # for dot()
        self._product = dot(self._K.size)  # looked up once, not at every sample
        self._u0 = float(gain.u0)
        self._dt = dt
        self._limit = limit
        self.xi = 0.0

    def reset(self) -> None:
        self.xi = 0.0

    def describe(self) -> list[str]:
        return describe_gain(self.gain)

    def sample_period(self) -> float:
        return self._dt  # the integrator's step

    def program(self) -> LinearProgram:
        """``kind="integral"``: u0 (as ``c``), K, ki, the output row C, x0, dt [s] and the anti-windup limit [V]."""
        return LinearProgram("integral", c=self._u0, K=self._K, ki=self._ki, C=self._c, x0=self._x0, dt=self._dt,
                             limit=self._limit)

    def step(self, t: float, x, r: float) -> float:
        m, product = self._K.size, self._product
        u = self._u0 - product(self._Kl, [x[i] - self._x0l[i] for i in range(m)]) + self._ki * self.xi
        error = r - product(self._cl, x)
        growing = self._ki * error  # sign of the change the integrator would make in u
        if self._limit is None or abs(u) <= self._limit or growing * u < 0:
            self.xi += self._dt * error
        return u


class Switching(Controller):
    """Runs one of several controllers, chosen each sample by a rule.

    Args:
        modes: name -> controller.
        rule: ``rule(t, x, mode) -> mode`` (hysteresis belongs in the rule).
        initial: the starting mode.

    Attributes:
        mode: the current mode's name.
        switches: ``(t, from, to)`` for every change, in order.
    """

    def __init__(self, modes: Mapping[str, object], rule: Callable[[float, np.ndarray, str], str], initial: str):
        if initial not in modes:
            raise InvpendError(f"initial mode {initial!r} is not one of {list(modes)}")
        self.modes = dict(modes)
        self.rule = rule
        self.initial = initial
        self.mode = initial
        self.switches: list[tuple[float, str, str]] = []

    def reset(self) -> None:
        self.mode = self.initial
        self.switches.clear()
        for controller in self.modes.values():
            controller.reset()

    def mode_switches(self) -> list[tuple[float, str, str]]:
        return list(self.switches)

    def sample_period(self) -> float | None:
        return next((p for c in self.modes.values() if (p := c.sample_period()) is not None), None)

    def step(self, t: float, x, r: float) -> float:
        new = self.rule(t, x, self.mode)
        if new != self.mode:
            if new not in self.modes:
                raise InvpendError(f"switching rule returned unknown mode {new!r}")
            self.switches.append((t, self.mode, new))
            self.mode = new
        return self.modes[self.mode].step(t, x, r)
