"""Estimators: plain objects with ``step(y, u_prev) -> x̂`` called once per control period.

They see only what the sensors give, ``y = [x_measured, θ_measured]``
[m, rad], and the input applied over the previous period ``u_prev`` [V];
never the true state. The returned estimate is ``[x, θ, ẋ, θ̇(, i)]``.
"""

from __future__ import annotations

import math

import numpy as np

from invpend.compiled import LinearProgram
from invpend.errors import InvpendError
from invpend.gains import EstimatorGain, poles_text
from invpend.inorder import dot, matvec
from invpend.interfaces import Affine, Controller, Estimator, FusedStep
from invpend.model import dynamics, wrap

__all__ = ["DirtyDerivative", "LinearObserver", "NonlinearObserver", "fold_feedback", "ramp_coefficients"]


def fold_feedback(M: np.ndarray, x0: np.ndarray, affine: Affine) -> tuple[float, float, np.ndarray, np.ndarray]:
    """A state feedback ``u = c + k0·r − K·x̂`` folded into an observer's product ``x̂ − x0 = M·z``.

    Returns ``(c_dev, k0, K, M_ext)``: K padded with zeros (or cut) to the
    observer's n states, ``c_dev = c − K·x0`` [V] so that ``u = c_dev + k0·r −
    K·(x̂ − x0)``, and ``M_ext = [M; K·M]``, whose last row gives K·(x̂ − x0)
    in the same product. Used by :meth:`LinearObserver.fuse` and by the
    compiled loop (:mod:`invpend.compiled`), so both fold the same numbers.
    """
    c, k0, K = affine
    n = M.shape[0]
    K = np.concatenate([np.ravel(K), np.zeros(max(0, n - np.size(K)))])[:n]
    return c - float(K @ x0), k0, K, np.vstack([M, K @ M])


def ramp_coefficients(tau: float, dt: float) -> tuple[float, float, float]:
    """``(a, b0, b1)`` of the ramp-invariant low-pass ``w[k] = a·w[k−1] + b0·y[k] + b1·y[k−1]`` of 1/(τs + 1).

    ``a = e^(−dt/τ)``, ``b0 = 1 − (τ/dt)·(1 − a)``, ``b1 = (τ/dt)·(1 − a) − a`` (``b0 + b1 = 1 − a``: unit DC
    gain). The compiled loop takes its numbers from here, so that both paths do the same arithmetic.
    """
    a = math.exp(-dt / tau)
    ratio = tau / dt * (1 - a)
    return a, 1 - ratio, ratio - a


class DirtyDerivative(Estimator):
    r"""Velocities by the filtered derivative :math:`s/(τ s + 1)` of each measurement (seed 000).

    :math:`s/(τs + 1) = (1 − 1/(τs + 1))/τ`: the derivative is
    :math:`(y[k] − w[k])/τ` with :math:`w` the low-pass of y, discretised
    *ramp-invariant* (a first-order hold: exact when y moves linearly over a
    period) rather than for a piecewise-constant input::

        w[k] = a·w[k−1] + b0·y[k] + b1·y[k−1],   a = e^(−dt/τ),
        b0 = 1 − (τ/dt)·(1 − a),   b1 = (τ/dt)·(1 − a) − a.

    Why: a sampled signal is a ramp between samples far more often than it is
    a staircase. The piecewise-constant (ZOH) form lags half a period, so a
    sampled ramp of slope c reads ``c·dt/(τ·(1 − e^(−dt/τ)))`` — ×1.017 at
    1 kHz with τ = 0.03 s, ×1.37 at 50 Hz, ×2.87 at 12.5 Hz — and at low
    rates that gain, not the sampling, decides whether the loop holds. The
    ramp-invariant form reads the slope exactly in steady state
    (``w = y − c·τ``, as the continuous filter), and its frequency response
    matches s/(τs + 1) at low frequency. Run as the state
    ``s[k] = a·w[k−1] + b1·y[k−1]``: ``v = ((1 − b0)·y − s)/τ``, then
    ``s ← a·(s + b0·y) + b1·y``. The filter starts at the first measurement
    (``s = (1 − b0)·y[0]``: no initial kick).

    Args:
        tau: filter time constant [s] (seed 000: 0.03).
        dt: sample period [s].
        n: length of the estimate (4, or 5 with a current that is reported as 0).
    """

    def __init__(self, tau: float, dt: float, n: int = 4):
        self.tau, self.dt = tau, dt
        self._a, self._b0, self._b1 = ramp_coefficients(tau, dt)
        self._out = np.zeros(n)
        self._s: list[float] | None = None

    def reset(self) -> None:
        self._s = None

    def describe(self) -> list[str]:
        return [f"velocities by s/({self.tau:g}·s + 1)"]

    def sample_period(self) -> float:
        return self.dt

    def program(self) -> LinearProgram:
        """``kind="derivative"``: tau, dt [s], ``decay = e^(−dt/τ)`` and the estimate's length n."""
        return LinearProgram("derivative", tau=self.tau, dt=self.dt, decay=self._a, n=self._out.size)

    def step(self, y, u_prev: float) -> np.ndarray:
        y0, y1 = y[0], y[1]
        a, b0, b1 = self._a, self._b0, self._b1
        s = self._s
        if s is None:
            s = self._s = [(1 - b0) * y0, (1 - b0) * y1]
        out = self._out
        out[0], out[1] = y0, y1
        out[2] = ((1 - b0) * y0 - s[0]) / self.tau
        out[3] = ((1 - b0) * y1 - s[1]) / self.tau
        s[0] = a * (s[0] + b0 * y0) + b1 * y0
        s[1] = a * (s[1] + b0 * y1) + b1 * y1
        return out


class LinearObserver(Estimator):
    """Discrete Luenberger observer or steady-state Kalman filter, current form.

    ``x̄ = Ad·x̂[k−1] + Bd·(u[k−1] − u0)``, ``x̂[k] = x̄ + L·(y[k] − C·x̄)``, in
    deviations from the operating point ``x0`` (and ``u0``); folded into one
    product per sample, ``x̂[k] = [(I − LC)Ad | (I − LC)Bd | L] · [x̂; u; y]``.

    Args:
        design: a discrete :class:`~invpend.gains.EstimatorGain` (``dt`` set).
        x0: operating point of the model [state units]; default 0.
        initial: first prediction x̄[0] (absolute); default the operating point.
        u0: input at the operating point.
    """

    def __init__(self, design: EstimatorGain, *, x0=None, initial=None, u0: float = 0.0):
        if design.dt is None:
            raise InvpendError("LinearObserver needs a discrete design (give dt to observer/kalman)")
        self.design = design
        n, p = design.Ad.shape[0], design.C.shape[0]
        if p != 2:
            raise InvpendError("LinearObserver reads the two measured outputs, x and θ")
        I_LC = np.eye(n) - design.L @ design.C
        self._M = np.hstack([I_LC @ design.Ad, I_LC @ design.Bd, design.L])
        self._x0 = np.zeros(n) if x0 is None else np.asarray(x0, float)
        self._offset = bool(np.any(self._x0))
        self._y0 = (design.C @ self._x0).tolist()
        self._u0 = u0
        self._initial = self._x0 if initial is None else np.asarray(initial, float)
        self._n = n
        self.reset()

    def reset(self) -> None:
        """Forget the estimate: the next step starts from ``initial``."""
        self.step = self._stepper()

    def describe(self) -> list[str]:
        return [f"estimator poles (s-plane): {poles_text(self.design.poles, self.design.dt)}"]

    def sample_period(self) -> float:
        return self.design.dt

    def program(self) -> LinearProgram:
        """``kind="observer"``: the folded ``M``, ``L``, ``C``, the operating point ``x0``, ``u0``,
        ``y0 = C·x0`` and the first prediction ``initial`` (see :class:`~invpend.compiled.LinearProgram`)."""
        return LinearProgram("observer", M=self._M, L=self.design.L, C=self.design.C, x0=self._x0, u0=self._u0,
                             y0=self._y0, initial=self._initial)

    def fuse(self, controller: Controller) -> FusedStep | None:
        """One step function for this estimator followed by ``controller``, when it is a linear state feedback.

        ``controller.affine() = (c, k0, K)`` describes ``u = c + k0·r − K·x̂``
        (see :meth:`invpend.controllers.StateFeedbackControl.affine`). The
        returned ``step(y, u_prev, r) -> (x̂, u)`` computes K·x̂ in the same
        matrix product as x̂ (one row more), which is what makes a 1 kHz loop
        cheap; it matches the separate steps to rounding (~1e-15). It has its
        own estimate, starting from ``initial``. None for any other controller.
        """
        affine = controller.affine()
        if affine is None:
            return None
        return self._stepper(feedback=fold_feedback(self._M, self._x0, affine))

    def _stepper(self, feedback=None):
        # A closure over locals and Python floats: this runs at 1 kHz, and attribute look-ups on self or
        # numpy's per-call cost would be as much as the arithmetic. Products in order (invpend.inorder),
        # as the compiled loop makes them.
        n = self._n
        M, x0 = self._M, self._x0
        if feedback is not None:
            c_dev, k0, K, M = feedback
            K = K.tolist()
        rows, L, C = M.ravel().tolist(), self.design.L.tolist(), self.design.C.tolist()
        x0l, u0, (y00, y01) = x0.tolist(), self._u0, self._y0
        bar = (self._initial - x0).tolist()
        offset = self._offset
        dot_2, dot_n, product = dot(2), dot(n), matvec(M.shape[0], n + 3)
        state = {"dev": None}  # x̂ − x0 (with feedback, K·(x̂ − x0) appended)

        def estimate(y, u_prev: float) -> list[float]:
            """x̂ − x0 from y = [x, θ] and the previous input."""
            dev = state["dev"]
            if dev is None:  # x̄ + L·(y − y0 − C·x̄)
                e = [(y[0] - y00) - dot_n(C[0], bar), (y[1] - y01) - dot_n(C[1], bar)]
                dev = [bar[i] + dot_2(L[i], e) for i in range(n)]
                if feedback is not None:
                    dev.append(dot_n(K, dev))
            else:  # M·[x̂ − x0; u_prev − u0; y − y0]
                z = dev[:n]
                z += (u_prev - u0, y[0] - y00, y[1] - y01)
                dev = product(rows, z)
            state["dev"] = dev
            return dev

        def absolute(dev) -> list[float]:
            return [dev[i] + x0l[i] for i in range(n)] if offset else dev[:n]

        if feedback is None:

            def step(y, u_prev: float) -> np.ndarray:
                """Estimate from the measurement y = [x, θ] and the previous input."""
                return np.array(absolute(estimate(y, u_prev)))

            return step

        def step_with_feedback(y, u_prev: float, r: float):
            dev = estimate(y, u_prev)
            return absolute(dev), c_dev + k0 * r - dev[n]

        return step_with_feedback


class NonlinearObserver(Estimator):
    """Observer on the nonlinear model: valid at any angle, across swing-up and balance.

    Predicts with the analytic dynamics over one period (two Euler half
    steps, ``f`` of :func:`invpend.model.dynamics`), then corrects with a
    constant gain in the current form, the angle innovation wrapped to
    [−π, π) so a potentiometer's wrap or many turns do not upset it:
    ``x̄ = x̂ + ∫f``, ``x̂ = x̄ + L·(y − C·x̄)``.

    Args:
        plant: the model (four-state: inductance neglected).
        L: correction gain (4×2), e.g. :func:`invpend.design.observer` with dt.
        dt: sample period [s].
        initial: the first prediction (absolute state); default hanging at rest.
    """

    def __init__(self, plant, L: np.ndarray, dt: float, initial=None):
        self._f = dynamics
        self.plant = plant
        self.L = np.asarray(L, float)
        self.dt = dt
        self._initial = np.array([0.0, math.pi, 0.0, 0.0] if initial is None else initial, float)
        self.reset()

    def reset(self) -> None:
        self._x = None

    def sample_period(self) -> float:
        return self.dt

    def step(self, y, u_prev: float) -> np.ndarray:
        if self._x is None:
            bar = self._initial.copy()
        else:
            h = 0.5 * self.dt
            bar = self._x
            for _ in range(2):
                bar = bar + h * self._f(self.plant, bar, u_prev)
        innovation = np.array([y[0] - bar[0], wrap(y[1] - bar[1])])
        self._x = bar + self.L @ innovation
        return self._x
