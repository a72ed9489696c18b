r"""Controller and estimator design on python-control.

Every function takes the linear model ``(A, B)`` (and ``C``) of a plant,
continuous time, and returns a small frozen result carrying the gains, the
achieved poles, and the sign convention:

- state feedback: ``u = u0 − K·(x − x0)``;
- with integral action: ``u = u0 − K·(x − x0) + ki·ξ``, ``ξ̇ = r − C·x``
  (discrete: ``ξ[k+1] = ξ[k] + dt·(r − C·x[k])``), as in seed 002;
- estimators, in the *current* (filter) form used at run time:
  ``x̄ = Ad·x̂[k−1] + Bd·u[k−1]``, ``x̂[k] = x̄ + L·(y[k] − C·x̄)``; their
  error poles are ``eig((I − L·C)·Ad)``. Continuous designs give the
  ``x̂' = A·x̂ + B·u + L·(y − C·x̂)`` gain, for analysis only.

Give ``dt`` [s] for a digital design: the plant is discretised with a
zero-order hold (``control.c2d``), s-plane poles are mapped to
``z = exp(s·dt)``, and LQR uses ``control.dlqr`` (cost per sample).

The robust designs for the uncertain discrete model (:func:`robust_lqr`,
:func:`guaranteed_cost`, :func:`hinf`, :func:`robust_kalman`) live in
:mod:`invpend.robust` and are re-exported here.

Errors (:class:`DesignError`): an uncontrollable or unobservable pair, a
pole list of the wrong length or with an unpaired complex pole, or a design
whose achieved poles are not the ones asked for.

References:
    Franklin, Powell, Workman, *Digital Control of Dynamic Systems*,
    3rd ed., §8.2 (current estimator).
"""

from __future__ import annotations

import contextlib
import control
import numpy as np

from invpend.errors import DesignError
from invpend.gains import EstimatorGain, IntegralFeedback, StateFeedback
from invpend.pbh import controllability, observability
from invpend.robust import (RobustDesignError, RobustFeedback, guaranteed_cost, hinf, integrator_augmented,
                            robust_kalman, robust_lqr)

__all__ = [
    "DesignError",
    "EstimatorGain",
    "IntegralFeedback",
    "RobustDesignError",
    "RobustFeedback",
    "StateFeedback",
    "discretize",
    "guaranteed_cost",
    "hinf",
    "integral_lqr",
    "integral_place",
    "kalman",
    "lqr",
    "observer",
    "place",
    "robust_kalman",
    "robust_lqr",
]

POLE_TOLERANCE = 1e-6
"""Largest relative distance between a requested and an achieved pole."""


@contextlib.contextmanager
def solving(what: str):
    """python-control's numerical failures (no finite Riccati solution, a singular matrix, slycot's "may be
    inaccurate", which slycot raises) as one-line DesignErrors."""
    try:
        yield
    except Exception as exc:
        known = (np.linalg.LinAlgError, ValueError, ArithmeticError, control.ControlArgument)
        if not isinstance(exc, known) and not type(exc).__module__.startswith("slycot"):
            raise
        why = " ".join(str(exc).split()) or type(exc).__name__
        raise DesignError(f"{what}: python-control could not solve it for this plant: {why}") from None


def discretize(A, B, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation ``(Ad, Bd)`` of ``(A, B)`` for a sample period ``dt`` [s]."""
    with solving("discretize"):
        sys = control.c2d(control.ss(A, B, np.eye(A.shape[0]), 0), dt, method="zoh")
    return np.asarray(sys.A), np.asarray(sys.B)


def _check_poles(poles, n: int, what: str) -> np.ndarray:
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.ndim != 1 or len(p) != n:
        raise DesignError(f"{what}: {len(p)} poles given for a system of order {n}")
    if not np.all(np.isfinite(p)):
        raise DesignError(f"{what}: pole {next(z for z in p if not np.isfinite(z))} is not a finite number")
    for z in p[np.abs(p.imag) > 1e-12 * np.maximum(1.0, np.abs(p))]:
        if np.min(np.abs(p - z.conjugate())) > 1e-9 * max(1.0, abs(z)):
            raise DesignError(f"{what}: complex pole {z:.6g} has no conjugate in the list")
    return p


def _text(poles) -> str:
    """Poles on one line, e.g. ``-2.5±1.65j, -10``."""
    out = []
    for z in np.sort_complex(np.asarray(poles, complex)):
        if abs(z.imag) <= 1e-12 * max(1.0, abs(z)):
            out.append(f"{z.real:.4g}")
        elif z.imag > 0:
            out.append(f"{z.real:.4g}±{z.imag:.4g}j")
    return ", ".join(out)


def _to_z(p: np.ndarray, dt: float | None) -> np.ndarray:
    return p if dt is None else np.exp(p * dt)


def _check_controllable(A, B, what: str) -> None:
    test = controllability(A, B)
    if not test.controllable:
        poles = ", ".join(f"{z:.4g}" for z, _ in test.uncontrollable)
        raise DesignError(f"{what}: u cannot move the mode(s) at λ = {poles} 1/s (PBH margin {test.margin:.1e})")


def _check_observable(A, C, what: str) -> None:
    test = observability(A, C)
    if not test.controllable:
        poles = ", ".join(f"{z:.4g}" for z, _ in test.uncontrollable)
        raise DesignError(f"{what}: the measurements do not show the mode(s) at λ = {poles} 1/s "
                          f"(PBH margin {test.margin:.1e})")


def _verify(achieved, requested, what: str) -> np.ndarray:
    achieved = np.sort_complex(np.asarray(achieved, dtype=complex))
    for z in requested:
        err = np.min(np.abs(achieved - z)) / max(1.0, abs(z))
        if err > POLE_TOLERANCE:
            raise DesignError(f"{what}: asked for pole {z:.6g}, achieved poles are {_text(achieved)} "
                              f"(place is numerically inaccurate for this model)")
    return achieved


def _placed(A, B, requested, what: str, dt: float | None) -> tuple[np.ndarray, np.ndarray]:
    """``(K, achieved poles)`` with eig(A − B·K) = requested: ``control.place``, or ``control.acker``.

    ``place`` cannot put a pole more often than rank(B) times; for a single
    input with a repeated pole, Ackermann's formula does it. A discrete
    model at a fast rate has ``A ≈ I``, which makes Ackermann's
    controllability matrix nearly singular, so it is applied to the delta
    form: ``A = I + dt·Â``, ``B = dt·B̂``, ``z = 1 + dt·δ``, for which
    ``eig(A − B·K) = 1 + dt·eig(Â − B̂·K)`` with the same K. The computed
    eigenvalues of a repeated pole scatter by about ε^(1/m) (a triple pole
    near z = 1 by ~1e-5), while the characteristic polynomial does not: the
    Ackermann design is checked by its characteristic polynomial (to 1e-9 of
    its largest coefficient, in the delta form) and reports the poles that
    polynomial certifies, the requested ones.
    """
    repeats = max(int(np.sum(np.abs(requested - z) <= 1e-9 * max(1.0, abs(z)))) for z in requested)
    if B.shape[1] == 1 and repeats > 1:
        Ad, Bd, poles = (A, B, requested) if dt is None else \
            ((A - np.eye(A.shape[0])) / dt, B / dt, (np.asarray(requested) - 1) / dt)
        with solving(what):
            K = np.atleast_2d(np.asarray(control.acker(Ad, Bd, poles), float))
        want = np.real(np.poly(poles))
        got = np.poly(Ad - Bd @ K)
        if np.abs(got - want).max() > 1e-9 * np.abs(want).max():
            raise DesignError(f"{what}: Ackermann's formula missed the requested poles {_text(requested)} "
                              f"(characteristic polynomial off by {np.abs(got - want).max():.2g})")
        return K, np.sort_complex(np.asarray(requested, complex))
    with solving(what):
        K = np.asarray(control.place(A, B, requested))
    return K, _verify(np.linalg.eigvals(A - B @ K), requested, what)


def _pair(A, B, dt):
    A, B = np.atleast_2d(np.asarray(A, float)), np.asarray(B, float).reshape(np.shape(A)[0], -1)
    _check_controllable(A, B, "the pair (A, B) is not controllable")
    return (A, B) if dt is None else discretize(A, B, dt)


def place(A, B, poles, *, dt: float | None = None, x0=None, u0: float = 0.0) -> StateFeedback:
    """Pole placement (``control.place``; ``control.acker`` for a repeated pole): eig(A − B·K) = ``poles`` (s-plane).

    Args:
        A, B: continuous-time model.
        poles: desired closed-loop poles [1/s]; complex ones in conjugate pairs.
        dt: sample period [s] for a digital design (poles mapped to exp(s·dt)).
        x0, u0: operating point the gain acts around.
    """
    Ap, Bp = _pair(A, B, dt)
    requested = _to_z(_check_poles(poles, Ap.shape[0], "place"), dt)
    K, achieved = _placed(Ap, Bp, requested, "place", dt)
    return StateFeedback(K=K, poles=achieved, requested=requested, dt=dt, x0=x0, u0=u0)


def lqr(A, B, Q, R, *, dt: float | None = None, x0=None, u0: float = 0.0, decay: float = 0.0) -> StateFeedback:
    """Linear-quadratic regulator (``control.lqr``, or ``control.dlqr`` with dt).

    Minimises ∫ (xᵀQx + uᵀRu) dt (or Σ per sample with dt); the optimal
    cost from x0 is ``x0ᵀ·P·x0``. With ``decay`` = α > 0 [1/s] (continuous
    time only) it minimises ∫ e^(2αt)(xᵀQx + uᵀRu) dt instead — the LQR of
    ``A + α·I`` — so every closed-loop pole lies left of −α (Anderson & Moore,
    *Optimal Control*, §3.5, "prescribed degree of stability"); P is then that
    problem's, and V = xᵀPx falls at least as fast as e^(−2αt).
    """
    if decay and dt is not None:
        raise DesignError("lqr: a prescribed decay is for the continuous design (no dt)")
    Ap, Bp = _pair(A, B, dt)
    Q, R = _lq_weights("lqr", Q, R, *Bp.shape)
    fn = control.lqr if dt is None else control.dlqr
    with solving("lqr"):
        K, P, E = fn(Ap + decay * np.eye(Ap.shape[0]), Bp, Q, R)
    K = np.asarray(K)
    achieved = np.sort_complex(np.asarray(E, dtype=complex) - decay)
    stable = np.all(np.abs(achieved) < 1) if dt else np.all(achieved.real < 0)
    if not stable:
        raise DesignError(f"lqr: closed loop not stable, poles {_text(achieved)}")
    return StateFeedback(K=K, poles=achieved, requested=None, dt=dt, P=np.asarray(P), x0=x0, u0=u0)


def _lq_weights(what: str, Q, R, n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Q (n×n, symmetric, ⪰ 0) and R (m×m, symmetric, ≻ 0) as arrays, or a DesignError saying which is not."""
    Q, R = np.atleast_2d(np.asarray(Q, float)), np.atleast_2d(np.asarray(R, float))
    for name, M, size, definite in (("Q", Q, n, False), ("R", R, m, True)):
        if M.shape != (size, size):
            raise DesignError(f"{what}: {name} must be {size}×{size}, got {M.shape[0]}×{M.shape[1]}")
        if not np.all(np.isfinite(M)) or not np.allclose(M, M.T):
            raise DesignError(f"{what}: {name} must be symmetric and finite")
        low = float(np.linalg.eigvalsh(M).min())
        if low <= 0 if definite else low < -1e-12 * max(1.0, float(np.abs(M).max())):
            need = "positive definite (R > 0)" if definite else "positive semidefinite (Q ⪰ 0)"
            raise DesignError(f"{what}: {name} must be {need}; its smallest eigenvalue is {low:.3g}")
    return Q, R


def _augment(A, B, C, dt):
    """Plant with ξ̇ = r − C·x appended (continuous), or ξ[k+1] = ξ + dt·(r − C·x)."""
    A = np.atleast_2d(np.asarray(A, float))
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n, -1)
    C = np.atleast_2d(np.asarray(C, float))
    p = C.shape[0]
    _check_controllable(A, B, "the pair (A, B) is not controllable")
    if dt is None:
        Aa = np.block([[A, np.zeros((n, p))], [-C, np.zeros((p, p))]])
        Ba = np.vstack([B, np.zeros((p, B.shape[1]))])
    else:
        Aa, Ba = integrator_augmented(*discretize(A, B, dt), C, dt)
    _check_controllable(Aa, Ba, "the plant augmented with the integrator is not controllable")
    return Aa, Ba, C, n


def _split(Ka, n):
    # u = −Ka·[x; ξ] = −K·x + ki·ξ  ⇒  ki = −Ka[:, n:]
    return Ka[:, :n], -Ka[:, n:]


def integral_place(A, B, C, poles, *, dt: float | None = None, x0=None, u0: float = 0.0) -> IntegralFeedback:
    """Pole placement for tracking ``C·x → r`` with integral action (n + p poles)."""
    Aa, Ba, C, n = _augment(A, B, C, dt)
    requested = _to_z(_check_poles(poles, Aa.shape[0], "integral_place"), dt)
    Ka, achieved = _placed(Aa, Ba, requested, "integral_place", dt)
    K, ki = _split(Ka, n)
    return IntegralFeedback(K=K, ki=ki, C=C, poles=achieved, requested=requested, dt=dt, x0=x0, u0=u0)


def integral_lqr(A, B, C, Q, R, *, dt: float | None = None, x0=None, u0: float = 0.0) -> IntegralFeedback:
    """LQR for tracking ``C·x → r`` with integral action; Q is (n + p)×(n + p)."""
    Aa, Ba, C, n = _augment(A, B, C, dt)
    fn = control.lqr if dt is None else control.dlqr
    with solving("integral_lqr"):
        Ka, P, E = fn(Aa, Ba, *_lq_weights("integral_lqr", Q, R, *Ba.shape))
    K, ki = _split(np.asarray(Ka), n)
    poles = np.sort_complex(np.asarray(E, dtype=complex))
    return IntegralFeedback(K=K, ki=ki, C=C, poles=poles, requested=None, dt=dt, P=np.asarray(P), x0=x0, u0=u0)


def _estimator_model(A, B, C, dt):
    A = np.atleast_2d(np.asarray(A, float))
    C = np.atleast_2d(np.asarray(C, float))
    n = A.shape[0]
    B = np.zeros((n, 1)) if B is None else np.asarray(B, float).reshape(n, -1)
    _check_observable(A, C, "the pair (A, C) is not observable")
    if dt is None:
        return A, B, C
    Ad, Bd = discretize(A, B, dt)
    return Ad, Bd, C


def observer(A, C, poles, *, B=None, dt: float | None = None) -> EstimatorGain:
    """Full-order (Luenberger) observer with error poles ``poles`` (s-plane).

    Continuous: eig(A − L·C) = poles. With dt: the current-form gain with
    eig((I − L·C)·Ad) = exp(poles·dt); ``B`` is needed to run it.
    """
    Ad, Bd, C = _estimator_model(A, B, C, dt)
    requested = _to_z(_check_poles(poles, Ad.shape[0], "observer"), dt)
    # Duality: eig(A − L·C) = eig(Aᵀ − Cᵀ·Lᵀ); current form uses C·Ad in place of C.
    Cx = C if dt is None else C @ Ad
    with solving("observer"):
        L = np.asarray(control.place(Ad.T, Cx.T, requested)).T
    error = Ad - L @ C if dt is None else (np.eye(Ad.shape[0]) - L @ C) @ Ad
    achieved = _verify(np.linalg.eigvals(error), requested, "observer")
    if dt is None:
        return EstimatorGain(L=L, poles=achieved, requested=requested, dt=None)
    return EstimatorGain(L=L, poles=achieved, requested=requested, dt=dt, Ad=Ad, Bd=Bd, C=C)


def kalman(A, G, C, Qn, Rn, *, B=None, dt: float | None = None) -> EstimatorGain:
    """Steady-state Kalman filter (``control.lqe``, or ``control.dlqe`` with dt).

    Args:
        A, C: model; G: how the process noise enters (n×q).
        Qn: process noise covariance (q×q) — per second (continuous) or per sample (dt).
        Rn: measurement noise covariance (p×p) [output units²].
        B: input matrix, needed to run the discrete filter.
        dt: sample period [s].

    With dt the gain is the current-form ``L = P·Cᵀ·(C·P·Cᵀ + Rn)⁻¹`` from
    dlqe's predicted covariance P; its error poles equal dlqe's.
    """
    Ad, Bd, C = _estimator_model(A, B, C, dt)
    G, Qn, Rn = (np.atleast_2d(np.asarray(v, float)) for v in (G, Qn, Rn))
    if dt is None:
        with solving("kalman"):
            L, P, E = control.lqe(Ad, G, C, Qn, Rn)
        return EstimatorGain(L=np.asarray(L), poles=np.sort_complex(np.asarray(E, complex)), requested=None, dt=None, P=np.asarray(P))
    with solving("kalman"):
        _, P, E = control.dlqe(Ad, G, C, Qn, Rn)
    P = np.asarray(P)
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + Rn)
    achieved = _verify(np.linalg.eigvals((np.eye(Ad.shape[0]) - L @ C) @ Ad), np.asarray(E, complex), "kalman")
    return EstimatorGain(L=L, poles=achieved, requested=None, dt=dt, Ad=Ad, Bd=Bd, C=C, P=P)
