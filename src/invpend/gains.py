"""Design results: gains, achieved poles and the sign convention, as small frozen records.

:mod:`invpend.design` computes them (on python-control); the runtime
pieces (:mod:`invpend.controllers`, :mod:`invpend.estimators`) and reports
read them. This module imports nothing heavy, so running a stored design
never imports python-control.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["EstimatorGain", "IntegralFeedback", "RobustFeedback", "StateFeedback", "poles_text"]


@dataclass(frozen=True)
class StateFeedback:
    """``u = u0 − K·(x − x0)``.

    Attributes:
        K: gain (1×n) [V per state unit].
        poles: achieved closed-loop poles, eig(A − B·K) (z-plane when dt is set).
        requested: poles asked for (same plane as ``poles``), or None for LQR.
        dt: sample period [s], or None for a continuous design.
        P: Riccati solution for LQR (cost ``x0ᵀ·P·x0`` from x0), else None.
        x0, u0: operating point.
        note: how the design came to be other than asked (a robust design's fallback, and why), or "".
    """

    K: np.ndarray
    poles: np.ndarray
    requested: np.ndarray | None
    dt: float | None
    P: np.ndarray | None = None
    x0: np.ndarray | None = None
    u0: float = 0.0
    convention: str = "u = u0 - K (x - x0)"
    note: str = ""


@dataclass(frozen=True)
class RobustFeedback(StateFeedback):
    """A robust state feedback (:mod:`invpend.robust`): a StateFeedback (nominal poles) and what the method adds.

    Attributes:
        method: "lqr", "robust_lqr", "guaranteed_cost" or "hinf".
        gamma: the H∞ level reached (hinf), else None.
        iterations: Riccati iterations to the stationary gain (robust_lqr), else 0.
    """

    method: str = ""
    gamma: float | None = None
    iterations: float = 0


@dataclass(frozen=True)
class IntegralFeedback:
    """``u = u0 − K·(x − x0) + ki·ξ``, ``ξ̇ = r − C·x``.

    Attributes:
        K: state gain (1×n).
        ki: integrator gain (1×p) [V per (unit·s)].
        C: the tracked output(s) (p×n).
        poles: achieved poles of the augmented loop (n + p).
        requested, dt, P, note: as for :class:`StateFeedback`.
    """

    K: np.ndarray
    ki: np.ndarray
    C: np.ndarray
    poles: np.ndarray
    requested: np.ndarray | None
    dt: float | None
    P: np.ndarray | None = None
    x0: np.ndarray | None = None
    u0: float = 0.0
    convention: str = "u = u0 - K (x - x0) + ki xi,  d(xi)/dt = r - C x"
    note: str = ""


@dataclass(frozen=True)
class EstimatorGain:
    """A linear estimator's gain in the current (filter) form (see module docstring).

    Attributes:
        L: gain (n×p).
        poles: achieved error poles (z-plane when dt is set).
        requested: poles asked for, or None for a Kalman filter.
        dt: sample period [s], or None for a continuous design.
        Ad, Bd, C: the discrete model the runtime estimator steps (None when continuous).
        P: steady-state predicted error covariance for a Kalman filter.
    """

    L: np.ndarray
    poles: np.ndarray
    requested: np.ndarray | None
    dt: float | None
    Ad: np.ndarray | None = None
    Bd: np.ndarray | None = None
    C: np.ndarray | None = None
    P: np.ndarray | None = None


def poles_text(poles, dt: float | None = None) -> str:
    """Poles as text, s-plane [1/s] (z-plane poles are mapped back with log(z)/dt)."""
    p = np.asarray(poles, complex)
    if dt:
        p = np.log(p) / dt
    return ", ".join(f"{z.real:.4g}" if abs(z.imag) < 1e-9 else f"{z.real:.4g}{z.imag:+.4g}j" for z in np.sort_complex(p))
